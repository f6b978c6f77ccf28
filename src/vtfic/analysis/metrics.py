"""Metrics of a run (public names, stable; see ``docs/metrics.md``).

* ``dev_f`` → {leg → {phase → N}}: eq. (23) ``sqrt(mean((F^e − F^d)²))`` over the
  control-rate samples (1 kHz by default) of the **true** contact force, always
  against the constant nominal F^d (never F^df/F^di).  Phases are time windows
  chosen by the foot x of the reference leg RM (the paper's phases are RM's), the
  same windows for every leg; ``all`` is the whole run;
* ``dev_roll_deg``, ``dev_pitch_deg`` → {phase → deg}: eq. (24) against 0 (six legs);
  ``max_abs_roll_deg``, ``max_abs_pitch_deg`` [deg];
* ``target_swing_N`` → {leg → N}: max − min of the variable target F^df;
* ``suspension_s`` → {leg → {phase → s}}: time with F^e = 0 (foot off the ground);
* ``max_pos_err_m`` → {leg → m}: max |X^a − (X^e − F^d/k^e)|, the foot's distance
  from the path that holds the static target deflection on the true terrain;
* ``settling_s``, ``overshoot_pct``: for a run whose target changes (a step at
  t_s, or a start from zero contact force): the last time |F^e − F_final| exceeds
  10 % of the step size, measured from t_s; overshoot beyond F_final in % of the
  step size.  ``null`` where the run has no step or never settles;
* ``non_finite_commands`` (int), ``max_abs_cmd_velocity`` [m/s].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..trajectory import Result
from .tables import Table


def dev(x: np.ndarray, ref: float) -> float:
    """Root-mean-square deviation from ``ref``; NaN for an empty window."""
    return float(np.sqrt(np.mean((x - ref) ** 2))) if x.size else float("nan")


def step_response(
    time: np.ndarray, force: np.ndarray, t_step: float, f_before: float, f_after: float, band: float = 0.1
) -> tuple[float | None, float]:
    """(settling time [s] to the ``band``·|step| band around f_after, overshoot [% of step])."""
    sel = time >= t_step - 1e-12
    t, f = time[sel] - t_step, force[sel]
    step = f_after - f_before
    if step == 0 or t.size == 0:
        return None, 0.0
    outside = np.abs(f - f_after) > band * abs(step)
    if outside[-1]:
        settling = None
    elif not outside.any():
        settling = 0.0
    else:
        settling = float(t[np.nonzero(outside)[0][-1] + 1])
    over = max(0.0, float(np.max(np.sign(step) * (f - f_after))))
    return settling, 100.0 * over / abs(step)


REFERENCE_LEG = "RM"


def compute(
    result: Result,
    terrain,
    x_range: tuple[float, float],
    target_force: float,
    k_e: float,
    step: tuple[float, float, float] | None = None,
    velocity_limit: float = np.inf,
    stroke: tuple[float, float] | None = None,
) -> RunMetrics:
    """All metrics of one run (`RunMetrics`, with the fields this run has).  ``step`` = (t_step,
    F_before, F_after) for step scenarios.

    ``commands_beyond_limits`` counts logged commands with |Ẋ^c| above ``velocity_limit`` [m/s]
    or X^c outside ``stroke`` [m] (the output guard should make it 0).
    """
    period = float(result.time[1] - result.time[0]) if result.time.size > 1 else 0.0
    ref = result.leg_names.index(REFERENCE_LEG) if REFERENCE_LEG in result.leg_names else 0
    x_ref = result.signals["foot_x"][:, ref]
    windows = {}
    for ph in terrain.phases(*x_range):
        sel = (x_ref >= ph.x_start) & (x_ref < ph.x_end)
        if ph.x_end == x_range[1] and ph.x_start < ph.x_end:
            sel |= x_ref >= ph.x_end  # the last sample belongs to the last phase (if the run reaches it)
        windows[ph.name] = sel
    windows["all"] = np.ones(x_ref.shape, dtype=bool)
    out: dict = {"dev_f": {}, "suspension_s": {}, "max_pos_err_m": {}, "target_swing_N": {}}
    for i, leg in enumerate(result.leg_names):
        f = result.signals["F_e"][:, i]
        out["dev_f"][leg] = {name: dev(f[sel], target_force) for name, sel in windows.items()}
        out["suspension_s"][leg] = {
            name: float(np.count_nonzero(f[sel] <= 0.0) * period) for name, sel in windows.items()
        }
        ideal = result.signals["terrain_height"][:, i] - target_force / k_e
        out["max_pos_err_m"][leg] = float(np.max(np.abs(result.signals["foot_height"][:, i] - ideal)))
        f_df = result.signals["F_df"][:, i]
        out["target_swing_N"][leg] = float(np.max(f_df) - np.min(f_df))
    if "roll" in result.body:
        for name in ("roll", "pitch"):
            deg = np.degrees(result.body[name])
            out[f"dev_{name}_deg"] = {ph: dev(deg[sel], 0.0) for ph, sel in windows.items()}
            out[f"max_abs_{name}_deg"] = float(np.max(np.abs(deg)))
    if step is not None:
        t_s, before, after = step
        f0 = result.signals["F_e"][:, ref]
        settling, over = step_response(result.time, f0, t_s, before, after)
        out["settling_s"], out["overshoot_pct"] = settling, over
    else:
        out["settling_s"], out["overshoot_pct"] = None, None
    c = result.counters
    out["non_finite_commands"] = int(c.get("non_finite_commands", 0))
    out["max_abs_cmd_velocity"] = float(np.max(np.abs(result.signals["cmd_velocity"])))
    out["mode_changes"] = list(c.get("mode_changes", []))
    trips = dict(c.get("guard_trips", {}))
    out["guard_trips"] = int(sum(trips.values()))
    out["guard_trips_by_kind"] = trips
    out["guard_trip_log"] = list(c.get("guard_log", []))
    out["faults_injected"] = int(c.get("faults_injected", 0))
    out["rejected_samples"] = int(c.get("rejected_samples", 0))
    if "monitor" in c:  # the body monitor: alarms, envelope activations, legs named, peak residuals
        out["monitor"] = c["monitor"]
    v, x = result.signals["cmd_velocity"], result.signals["cmd_position"]
    beyond = np.abs(v) > velocity_limit * (1 + 1e-9)
    if stroke is not None:
        beyond |= (x < stroke[0] - 1e-9) | (x > stroke[1] + 1e-9)
    out["commands_beyond_limits"] = int(np.count_nonzero(beyond))
    out["summary"] = summary(result, out, period, stroke)
    return RunMetrics.model_validate(_finite_or_none(out))


FRONT, HIND = ("LF", "RF"), ("LH", "RH")


def summary(result: Result, out: dict, period: float, stroke: tuple[float, float] | None) -> dict:
    """The leaderboard's figures of one run (docs/leaderboard.md), from the trajectory and ``out``:

    * ``dev_f_mean_N``: the mean over legs of dev_f (whole run); ``dev_f_front_N``/``dev_f_hind_N``: over
      LF, RF and over LH, RH (six legs only);
    * ``peak_attitude_deg``: max(|roll|, |pitch|); ``rms_heave_acc``: RMS of the body height's second
      difference [m/s²] (six legs);
    * ``liftoff_s``: the longest total time a leg's force was ≤ 0 [s];
    * ``stroke_max_m``: the largest |X^c − X^c(0)| [m]; ``stroke_end_s``: time any leg's command spent within
      1 mm of a stroke end [s];
    * ``rms_cmd_acc``: RMS of the commanded acceleration ΔẊ^c/T [m/s²]; ``power_abs_J``: Σ ∫|F^e·Ẋ^a| dt over
      the legs [J], the work the actuators exchange with the ground;
    * ``mode_changes``: how many mode changes the supervisor logged.
    """
    legs = result.leg_names
    dev = {leg: out["dev_f"][leg]["all"] for leg in legs}
    valid = [v for v in dev.values() if v is not None]
    res: dict = {"dev_f_mean_N": float(np.mean(valid)) if valid else None}
    if set(FRONT + HIND) <= set(legs):
        res["dev_f_front_N"] = float(np.mean([dev[leg] for leg in FRONT]))
        res["dev_f_hind_N"] = float(np.mean([dev[leg] for leg in HIND]))
    if "roll" in result.body:
        res["peak_attitude_deg"] = max(out["max_abs_roll_deg"], out["max_abs_pitch_deg"])
        z = result.body.get("body_height")
        if z is not None and len(z) > 2 and period > 0:
            res["rms_heave_acc"] = float(np.sqrt(np.mean((np.diff(z, 2) / period**2) ** 2)))
    res["liftoff_s"] = max(out["suspension_s"][leg]["all"] for leg in legs)
    res["mode_changes"] = len(out.get("mode_changes", []))
    x = result.signals["cmd_position"]
    res["stroke_max_m"] = float(np.max(np.abs(x - x[0]))) if len(x) else 0.0
    if stroke is not None and len(x):
        near = (x <= stroke[0] + 1e-3) | (x >= stroke[1] - 1e-3)
        res["stroke_end_s"] = float(np.count_nonzero(near.any(axis=1)) * period)
    v = result.signals["cmd_velocity"]
    if len(v) > 1 and period > 0:
        res["rms_cmd_acc"] = float(np.sqrt(np.mean((np.diff(v, axis=0) / period) ** 2)))
        foot_v = np.diff(result.signals["foot_height"], axis=0) / period
        res["power_abs_J"] = float(np.sum(np.abs(result.signals["F_e"][1:] * foot_v)) * period)
    return res


def _finite_or_none(obj):
    """JSON has no NaN: an empty window is reported as null."""
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def ratio(num: float | None, den: float | None, floor: float = 1e-6) -> float | None:
    """num/den, or None where the denominator is missing or below ``floor`` (e.g. IC's 0 N on a quiet phase)."""
    if num is None or den is None or abs(den) < floor:
        return None
    return num / den


def largest(values) -> float | None:
    """The largest of ``values``, or None where any is missing (a figure of a diverged run, stored as null)."""
    values = list(values)
    return None if any(v is None for v in values) else max(values)


def mean(values) -> float | None:
    """The mean of ``values``, or None where any is missing."""
    values = list(values)
    return None if not values or any(v is None for v in values) else float(np.mean(values))


def rounded(x: float | None, digits: int = 3) -> float | None:
    """``x`` rounded to ``digits`` decimals; None stays None."""
    return None if x is None else round(x, digits)


#: the layout version of ``metrics.json`` (`RunMetrics`); files without one are version 1
METRICS_SCHEMA_VERSION = 1

#: phase → value (a phase's name, or ``all`` for the whole run); None for an empty window
PhaseValues = dict[str, float | None]


class SummaryFigures(Table):
    """The leaderboard's figures of one run (`summary`).  The six-leg figures are absent on one leg.

    ``dev_f_mean_N``, ``dev_f_front_N``, ``dev_f_hind_N`` [N]; ``peak_attitude_deg`` [deg];
    ``rms_heave_acc`` [m/s²]; ``liftoff_s`` [s]; ``mode_changes`` (count); ``stroke_max_m`` [m];
    ``stroke_end_s`` [s]; ``rms_cmd_acc`` [m/s²]; ``power_abs_J`` [J]."""

    dev_f_mean_N: float | None = None
    dev_f_front_N: float | None = None
    dev_f_hind_N: float | None = None
    peak_attitude_deg: float | None = None
    rms_heave_acc: float | None = None
    liftoff_s: float | None = None
    mode_changes: int = 0
    stroke_max_m: float | None = None
    stroke_end_s: float | None = None
    rms_cmd_acc: float | None = None
    power_abs_J: float | None = None


class MonitorCounts(Table):
    """The body monitor's counters over one run (`vtfic.control.redundancy.summary`)."""

    #: alarms
    detections: int
    #: attitude-envelope activations
    envelope: int
    #: alarms that named a sensor
    isolated: int
    #: residual (`vtfic.control.redundancy.RESIDUALS`) → its peak [noise levels]
    peak_residuals: dict[str, float]


class RunMetrics(Table):
    """The metrics of one run (``metrics.json``; the module docstring defines each, with its unit).

    A run whose controller failed holds only ``controller_failure``, ``periods_run`` and
    ``non_finite_commands``; the plant's own blocks (``loop_closure_m`` on MuJoCo, ``link``/``timing`` behind
    the wire protocol, ``can``/``timing`` on CANopen) and ``stopped``/``stopped_at_s`` are present only where
    they apply.  `to_json` writes exactly the fields a run has, and ``schema_version``."""

    schema_version: int = METRICS_SCHEMA_VERSION
    dev_f: dict[str, PhaseValues] = {}
    suspension_s: dict[str, PhaseValues] = {}
    max_pos_err_m: dict[str, float | None] = {}
    target_swing_N: dict[str, float | None] = {}
    #: six legs only (empty on one leg)
    dev_roll_deg: PhaseValues = {}
    dev_pitch_deg: PhaseValues = {}
    max_abs_roll_deg: float | None = None
    max_abs_pitch_deg: float | None = None
    settling_s: float | None = None
    overshoot_pct: float | None = None
    non_finite_commands: int = 0
    max_abs_cmd_velocity: float | None = None
    mode_changes: list[dict[str, Any]] = []
    guard_trips: int = 0
    guard_trips_by_kind: dict[str, int] = {}
    guard_trip_log: list[dict[str, Any]] = []
    faults_injected: int = 0
    rejected_samples: int = 0
    #: the body monitor's counters and peak residuals (six legs; None on one leg)
    monitor: MonitorCounts | None = None
    commands_beyond_limits: int = 0
    summary: SummaryFigures | None = None
    #: MuJoCo's closed-chain legs: the loop-closure residual's mean and max [m]
    loop_closure_m: dict[str, float] | None = None
    #: behind the wire protocol: the link's counters, missed measurements and stale answers
    link: dict[str, Any] | None = None
    #: on hardware: the real-time loop's timing (``realtime: false`` when not in real time)
    timing: dict[str, Any] | None = None
    #: on CANopen: the bus's counters, the first malformed frame, each leg's EMCY code and CiA 402 state
    can: dict[str, Any] | None = None
    #: a run that ended early (a lost link): why and when; the metrics cover the periods before it
    stopped: dict[str, Any] | None = None
    #: on hardware: when the first leg reached STOP [s], None when none did
    stopped_at_s: float | None = None
    #: a controller of the API that failed: its message and period (no other metric then)
    controller_failure: dict[str, Any] | None = None
    periods_run: int | None = None

    def to_json(self) -> dict:
        """The JSON of ``metrics.json``: ``schema_version`` and the fields this run has."""
        # exclude_unset reaches into the summary too: the figures a plant does not give stay absent there
        return {
            "schema_version": self.schema_version,
            **self.model_dump(exclude_unset=True, exclude={"schema_version"}),
        }
