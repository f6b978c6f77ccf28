"""A simulated (or recorded) trajectory: the type every metric, report and run directory reads.

A leaf module (numpy only), so analysis and reports do not depend on the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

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
    "mode": ("supervisor mode: 0 vtfic, 1 ic, 2 estimated, 3 hold, 4 stop", "-"),
    "rejected": ("a sample of this leg was rejected this cycle", "-"),
}


#: body signals (six-leg plants), each (N,)
BODY_SIGNALS = {"body_height": ("body height z", "m"), "pitch": ("pitch β, nose up", "rad"),
                "roll": ("roll α, left side up", "rad")}


@dataclass
class Result:
    """A simulated trajectory: ``time`` (N,), each leg signal (N, n_legs), body signals (N,).

    ``diagnostics``: a controller of the API's own named diagnostics, each (N, n_legs) (units its own);
    ``failure``: None, or what stopped the run early (the controller, the period, the time [s], the
    message), the trajectory then holding the periods before it; ``stopped``: None, or why the plant ended
    the run early (a lost link: the reason and the time of the stop [s])."""

    time: np.ndarray
    leg_names: tuple[str, ...]
    signals: dict[str, np.ndarray]
    counters: dict[str, int] = field(default_factory=dict)
    body: dict[str, np.ndarray] = field(default_factory=dict)
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    failure: Optional[dict] = None
    stopped: Optional[dict] = None

    def leg(self, name: str, leg: str) -> np.ndarray:
        return self.signals[name][:, self.leg_names.index(leg)]
