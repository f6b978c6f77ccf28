"""A minimal controller of vtfic's API, in plain Python: a PD on the body's attitude that shifts each leg's
target force (the "target" level: the built-in impedance law tracks the targets it returns).

Run it with ``vtfic run hex-slope --controller examples/controllers/force_pd.py:ForcePD`` and set its gains
with ``--set control.options.k_pitch=…`` (docs/controllers.md).
"""

import numpy as np

from vtfic.validation import Params, field


class ForcePD:
    """Attitude PD on the target forces: legs on the low side of the body push harder."""

    level = "target"

    class Params(Params):
        k_pitch: float = field(2000.0, unit="N·m/rad", ge=0, le=1e5, doc="pitch stiffness of the force shift")
        d_pitch: float = field(200.0, unit="N·m·s/rad", ge=0, le=1e4, doc="pitch damping of the force shift")
        k_roll: float = field(1000.0, unit="N·m/rad", ge=0, le=1e5, doc="roll stiffness of the force shift")
        d_roll: float = field(100.0, unit="N·m·s/rad", ge=0, le=1e4, doc="roll damping of the force shift")

    @staticmethod
    def init(params, plant, obs):
        # each leg's share of a body moment: x_i / Σx² (pitch) and y_i / Σy² (roll) [1/m]
        share_x = plant.leg_x / max(float(np.sum(plant.leg_x ** 2)), 1e-9)
        share_y = plant.leg_y / max(float(np.sum(plant.leg_y ** 2)), 1e-9)
        return {"share_x": share_x, "share_y": share_y}

    @staticmethod
    def step(params, state, obs):
        pitch = obs.pitch if obs.pitch is not None else 0.0
        roll = obs.roll if obs.roll is not None else 0.0
        pitch_rate = obs.pitch_rate if obs.pitch_rate is not None else 0.0
        roll_rate = obs.roll_rate if obs.roll_rate is not None else 0.0
        # nose up (β > 0): the front legs (x > 0) push less, so the moment M = -(k β + d β̇) [N·m]
        pitch_moment = -(params.k_pitch * pitch + params.d_pitch * pitch_rate)
        roll_moment = -(params.k_roll * roll + params.d_roll * roll_rate)
        shift = pitch_moment * state["share_x"] + roll_moment * state["share_y"]
        return state, obs.target_force + shift, {"shift": shift}
