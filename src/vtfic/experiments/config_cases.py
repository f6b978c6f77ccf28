"""The config rejection catalogue: bad scenario overrides and what the error message must name.

Used by the tests and by the faults experiment (which reports the share rejected).
"""

from __future__ import annotations

from ..analysis.tables.faults import ConfigRejection, RejectionFailure
from ..sim.scenario import load_scenario
from ..validation import ConfigError

# (override, substrings the message must contain: key path, value/range, unit)
CASES = [
    # faults section
    ("faults=[{kind: force-nan, leg: RM, start: 99, end: 100}]", ["faults.0.start", "inside the run", "[s]"]),
    ("faults=[{kind: force-nan, leg: XX, start: 0.1, end: 0.2}]", ["faults.0", "leg", "'XX'"]),
    ("faults=[{kind: force-bias, leg: RM, start: 0.5, end: 0.2}]", ["faults.0", "end", "start", "[s]"]),
    ("faults=[{kind: packet-loss, start: 0.1, end: 0.5, rate: 1.5}]", ["faults.0.rate", "<= 1"]),
    ("faults=[{kind: teleport, start: 0.1, end: 0.5}]", ["faults.0", "teleport", "force-nan"]),
    ("faults=[{kind: jitter, start: 0.1, end: 0.5, max_steps: 5}]", ["faults.0.max_steps", "plant steps"]),
    ("plant.mass=400", ["control.target_force", "m·g", "[N]"]),
    ("speed=-1", ["speed", "-1", ">= 0", "m/s"]),
    ("speed=fast", ["speed", "'fast'", "m/s"]),
    ("seed=-3", ["seed", "-3", ">= 0"]),
    ("foo=1", ["unknown key foo"]),
    ("terrain.heigth=0.1", ["unknown key terrain.heigth", "height"]),
    ("terrain.height=-0.1", ["terrain.height", "-0.1", "> 0", "[m]"]),
    ("terrain.height=2", ["terrain.height", "<= 0.5", "[m]"]),
    ("terrain.kind=bogus", ["terrain", "bogus", "single-slope"]),
    ("terrain.leave_x=1.0", ["leave_x", "length", "[m]"]),
    ("plant.contact_model=P3", ["plant.contact_model", "'P3'", "'P1', 'P2'"]),
    ("plant.step_ms=0.3", ["whole multiple", "0.3 ms", "[ms]"]),
    ("plant.step_ms=0", ["plant.step_ms", "> 0", "ms"]),
    ("plant.k_e=-5", ["plant.k_e", "> 0", "N/m"]),
    ("plant.actuator.kind=hydraulic", ["plant.actuator.kind", "'ideal', 'servo'"]),
    ("plant.actuator.stroke_mm=[900, 400]", ["stroke_mm", "min < max", "mm"]),
    ("plant.actuator.bandwidth_hz=0", ["plant.actuator.bandwidth_hz", "> 0", "Hz"]),
    ("control.period_ms=0", ["control.period_ms", "> 0", "ms"]),
    ("control.period_ms=1.1", ["whole multiple", "1.1 ms"]),
    ("control.target_force=0", ["control.target_force", "> 0", "[N]"]),
    ("control.preset=pid", ["preset", "'pid'", "vtfic-ff"]),
    ("control.options.fcac.K=-1", ["fcac.K", "-1", ">= 0"]),
    ("control.options.fcac.form=exp", ["fcac.form", "'exp'", "'power'"]),
    ("control.options.fdfe.trigger.delta_f_max=0", ["fdfe.trigger.delta_f_max", "> 0", "[N]"]),
    ("control.options.fdfe.predictor.ar_order=20", ["ar_order", "<= 8"]),
    ("control.options.fdfe.slope.source=gps", ["fdfe.slope.source", "'gps'", "terrain-observer"]),
    ("control.options.impedance.velocity_limit=0", ["impedance.velocity_limit", "> 0", "m/s"]),
    ("control.options.bogus=1", ["unknown key bogus"]),
    ("run.x_end=null", ["exactly one of x_end", "duration"]),
    ("run.x_end=-1", ["run.x_end", "x_start", "[m]"]),
    ("run.initial_contact=floating", ["run.initial_contact", "'settled', 'touching'"]),
    ("target_steps=[{time: 100, delta: 5}]", ["target_steps.0.time", "100", "duration", "[s]"]),
    ("target_steps=[{time: 0.1, delta: -900}]", ["target_steps.0.delta", "> 0", "[N]"]),
    ("target_steps=[{time: 0.1, delat: 5}]", ["unknown key target_steps.0.delat"]),
]


def run_catalogue() -> ConfigRejection:
    """Try every case; returns counts and the cases whose message missed a needle (or were accepted)."""
    failures = []
    for override, needles in CASES:
        try:
            load_scenario("single-slope", [override])
            failures.append(RejectionFailure(override=override, problem="accepted"))
        except ConfigError as exc:
            missing = [n for n in needles if n not in str(exc)]
            if missing:
                failures.append(RejectionFailure(override=override, problem=f"message lacks {missing}: {exc}"))
    return ConfigRejection(cases=len(CASES), rejected_with_key=len(CASES) - len(failures), failures=failures)
