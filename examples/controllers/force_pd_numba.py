"""`force_pd.py`'s attitude PD as a compiled step: the same law in numba-compatible numpy, so that it runs
inside vtfic's compiled loop (one run, or a batch of them in a sweep or the leaderboard) instead of the
runner's Python loop.

    vtfic run multi-slope --controller examples/controllers/force_pd_numba.py:ForcePDNumba \\
        --set control.options.k_pitch=20000

(docs/controllers.md, "A compiled step").
"""

import numpy as np

from vtfic.control.api import compiled_step, param_slots
from vtfic.validation import Params, field


class ForcePDParams(Params):
    k_pitch: float = field(2000.0, unit="N·m/rad", ge=0, le=1e5, doc="pitch stiffness of the force shift")
    d_pitch: float = field(200.0, unit="N·m·s/rad", ge=0, le=1e4, doc="pitch damping of the force shift")
    k_roll: float = field(1000.0, unit="N·m/rad", ge=0, le=1e5, doc="roll stiffness of the force shift")
    d_roll: float = field(100.0, unit="N·m·s/rad", ge=0, le=1e4, doc="roll damping of the force shift")


P = param_slots(ForcePDParams)  # p[P.k_pitch], …: the fields' slots in the packed parameters


class ForcePDNumba:
    """Attitude PD on the target forces (force_pd.py's), compiled: legs on the low side push harder."""

    level = "target"
    Params = ForcePDParams
    diagnostics = ("shift",)  # the rows of diag, logged as diag.shift_<leg>

    @staticmethod
    def init(params, plant, obs):
        # the state, a 1-D float array: each leg's share of a body moment, x_i / Σx² then y_i / Σy² [1/m]
        share_x = plant.leg_x / max(float(np.sum(plant.leg_x**2)), 1e-9)
        share_y = plant.leg_y / max(float(np.sum(plant.leg_y**2)), 1e-9)
        return np.concatenate((share_x, share_y))

    @compiled_step
    def step(p, state, force, height, velocity, body, info, modes, out, diag):
        n = out.shape[0]
        # body: z, pitch, roll, pitch rate, roll rate, specific force (zeros on the single leg)
        pitch_moment = -(p[P.k_pitch] * body[1] + p[P.d_pitch] * body[3])
        roll_moment = -(p[P.k_roll] * body[2] + p[P.d_roll] * body[4])
        for j in range(n):
            shift = pitch_moment * state[j] + roll_moment * state[n + j]
            out[j] = info[2] + shift  # info: speed [m/s], time [s], nominal target F^d [N]
            diag[0, j] = shift
