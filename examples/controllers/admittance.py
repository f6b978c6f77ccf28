"""A velocity-level controller of vtfic's API, in plain Python: a force admittance that commands each foot's
velocity itself (the "velocity" level replaces the built-in impedance law; the safety stack still checks
the inputs, takes a failing leg to IC and keeps every command within the guard's limits).

    vtfic run single-slope --controller examples/controllers/admittance.py:Admittance \\
        --set control.options.damping=4000

(docs/controllers.md).
"""

import numpy as np

from vtfic.validation import Params, field


class Admittance:
    """Force admittance: Ẋ^c = (F^e − F^d) / b + k_i ∫(F^e − F^d) dt / b, per leg."""

    level = "velocity"

    class Params(Params):
        damping: float = field(3000.0, unit="N·s/m", gt=0, le=1e6, doc="virtual damping b")
        integral: float = field(5.0, unit="1/s", ge=0, le=1e3, doc="integral gain k_i of the force error")

    @staticmethod
    def init(params, plant, obs):
        return {"integral": np.zeros(plant.n_legs), "period": plant.period}

    @staticmethod
    def step(params, state, obs):
        # F^e above the target: the foot is pushed up (Z up); below it: pushed down to regain contact
        error = obs.force - obs.target_force
        state["integral"] = state["integral"] + error * state["period"]
        velocity = (error + params.integral * state["integral"]) / params.damping
        return state, velocity, {"force_error": error}
