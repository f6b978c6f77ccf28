"""One runner for every plant: ``simulate(plant, controller, duration, target)``.

Each control period k: the plant's measurement at t_k goes to the controller,
whose command is applied over (t_k, t_k + T].  Row k of the result holds the
measurement at t_k and what the controller computed from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ..control import VTFICController
from ..plants.base import Plant, substeps

#: signals logged per leg: name → (description, unit)
SIGNALS = {
    "F_e": ("contact force F^e (true, at the sample)", "N"),
    "F_d": ("nominal target force F^d", "N"),
    "F_df": ("1st updated target F^df (FDFE output)", "N"),
    "F_di": ("2nd updated target F^di (FCAC output, impedance input)", "N"),
    "F_dis": ("disturbance force estimate F^dis (before Γ)", "N"),
    "theta": ("slope estimate θ_t", "rad"),
    "theta_hat": ("predicted slope θ̂_{t+1}", "rad"),
    "gamma": ("event trigger Γ", "-"),
    "contact": ("contact flag q^f", "-"),
    "foot_height": ("foot height X^a (world; wheel's lowest point on the six-leg plant)", "m"),
    "terrain_height": ("terrain height X^e under the foot", "m"),
    "foot_x": ("foot x along the track", "m"),
    "cmd_velocity": ("commanded foot velocity Ẋ^c", "m/s"),
    "cmd_position": ("commanded foot position X^c (the leg's frame)", "m"),
    "F_sensor": ("force reading the controller saw (after injected faults)", "N"),
    "mode": ("supervisor mode: 0 vtfic, 1 ic, 2 hold, 3 stop", "-"),
    "rejected": ("a sample of this leg was rejected this cycle", "-"),
}


#: body signals (six-leg plants), each (N,)
BODY_SIGNALS = {"body_height": ("body height z", "m"), "pitch": ("pitch β, nose up", "rad"),
                "roll": ("roll α, left side up", "rad")}


@dataclass
class Result:
    """A simulated trajectory: ``time`` (N,), each leg signal (N, n_legs), body signals (N,)."""

    time: np.ndarray
    leg_names: tuple[str, ...]
    signals: dict[str, np.ndarray]
    counters: dict[str, int] = field(default_factory=dict)
    body: dict[str, np.ndarray] = field(default_factory=dict)

    def leg(self, name: str, leg: str) -> np.ndarray:
        return self.signals[name][:, self.leg_names.index(leg)]


def simulate(plant: Plant, controller: VTFICController, duration: float,
             target: Optional[Callable[[float], float]] = None,
             progress: Optional[Callable[[float], None]] = None, faults=None) -> Result:
    """Run ``duration`` [s] of closed loop; ``target(t)`` gives F^d [N] (default: the params' F^d).

    ``faults`` (a :class:`vtfic.sim.faults.FaultInjector`) sits between plant and controller.
    """
    period = controller.params.period
    substeps(period, plant.dt)  # fails early on a period that is not a whole multiple
    n = int(round(duration / period)) + 1
    legs = len(plant.leg_names)
    log = {name: np.empty((n, legs)) for name in SIGNALS}
    time = np.empty(n)
    meas = plant.reset()
    body_names = [b for b in BODY_SIGNALS if b in plant.signals()]
    body = {b: np.empty(n) for b in body_names}
    controller.reset(meas)
    f_d0 = controller.params.target_force
    for k in range(n):
        t = meas.time
        f_d = f_d0 if target is None else target(t)
        if faults is not None:
            faults.apply_plant(t, plant)
            seen = faults.measure(meas)
        else:
            seen = meas
        cmd = controller.step(seen, f_d)
        diag = controller.diagnostics
        time[k] = t
        log["F_e"][k] = meas.force
        log["F_d"][k] = f_d
        log["cmd_velocity"][k] = cmd.velocity
        log["cmd_position"][k] = cmd.position
        log["F_sensor"][k] = seen.force
        for name in ("F_df", "F_di", "F_dis", "theta", "theta_hat", "gamma", "contact", "mode", "rejected"):
            log[name][k] = diag[name]
        sig = plant.signals()
        log["terrain_height"][k] = sig["terrain_height"]
        log["foot_x"][k] = sig["foot_x"]
        log["foot_height"][k] = sig["foot_height"]
        for b in body_names:
            body[b][k] = sig[b]
        if progress is not None and k % 500 == 0:
            progress(k / n)
        if k < n - 1:
            meas = plant.step(cmd, period if faults is None else faults.period_for(t))
    if hasattr(plant, "close"):   # a plant's end-of-run checks and outputs (MuJoCo: warnings, video)
        plant.close()
    counters = {"non_finite_commands": controller.non_finite_commands,
                "rejected_samples": controller.rejected_samples,
                "stroke_hits": int(getattr(plant, "stroke_hits", 0)),
                "mode_changes": controller.mode_changes,
                "guard_trips": controller.guard_trips,
                "guard_log": controller.guard_log,
                "faults_injected": 0 if faults is None else faults.injected}
    return Result(time=time, leg_names=tuple(plant.leg_names), signals=log, counters=counters, body=body)
