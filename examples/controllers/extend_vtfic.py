"""A controller of vtfic's API that extends a built-in: VTFIC's target chain (FDFE and FCAC) with a term of
its own, a pitch-rate damping of the targets.

    vtfic run multi-slope --controller examples/controllers/extend_vtfic.py:VTFICPlusPitchDamping \\
        --set control.options.pitch_damping=300

(docs/controllers.md).
"""

import numpy as np

from vtfic.control.api import BuiltinTargets
from vtfic.validation import Params, field


class VTFICPlusPitchDamping:
    """VTFIC's targets F^di, plus −d·β̇·x_i/Σx² on each leg: the front legs push less while the nose rises."""

    level = "target"

    class Params(Params):
        pitch_damping: float = field(200.0, unit="N·m·s/rad", ge=0, le=1e4, doc="pitch-rate damping d")
        base: str = field("vtfic", doc="the built-in preset whose targets are extended")

    @staticmethod
    def init(params, plant, obs):
        share = plant.leg_x / max(float(np.sum(plant.leg_x ** 2)), 1e-9)   # [1/m]
        return {"chain": BuiltinTargets(params.base, plant), "share": share}

    @staticmethod
    def step(params, state, obs):
        targets = state["chain"].targets(obs)
        rate = obs.pitch_rate if obs.pitch_rate is not None else 0.0
        term = -params.pitch_damping * rate * state["share"]
        return state, targets + term, {"builtin_target": targets, "damping_term": term}
