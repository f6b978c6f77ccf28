"""The messages that cross the controller/plant boundary, and the robot's leg layout.

A leaf module: numpy only.  `vtfic.control` and every plant (the reduced
plants, MuJoCo, later hardware) meet here, so neither imports the other
(layer table in ``shared/spec/architecture.md``, enforced by ``tests/test_layers.py``).

Leg order everywhere: ``[LF, LM, LH, RH, RM, RF]``; x forward, y left.  A regular
hexagon whose front–hind spacing is l has ``x_i = (l/2)·Q^β_i`` and
``y_i = (√3·l/6)·Q^α_i`` with Q^β = [1, 0, −1, −1, 0, 1] and the geometry-consistent
Q^α = [1, 2, 1, −1, −2, −1] (docs/equations.md §2 (4)–(7), §3).  The paper prints 3 for
the middle legs, which contradicts its own distances RF–RH = l and lateral
LM–RH = √3·l/2; that reading stays available as ``q_alpha = 'printed'`` in the slope
model only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY = 9.80665  # [m/s²], standard gravity

LEGS = ("LF", "LM", "LH", "RH", "RM", "RF")
Q_BETA = np.array([1.0, 0.0, -1.0, -1.0, 0.0, 1.0])
Q_ALPHA = {
    "geometric": np.array([1.0, 2.0, 1.0, -1.0, -2.0, -1.0]),
    "printed": np.array([1.0, 3.0, 1.0, -1.0, -3.0, -1.0]),
}
DEFAULT_SPACING = 1.2  # [m], front–hind spacing l (not given in the paper; ≈ 2 m long robot)

#: supervisor modes, in order of severity (a leg array of these is the ``mode`` diagnostic).  ESTIMATED:
#: the leg's force reading is judged wrong and replaced by the body equations' estimate; the leg stays in
#: force control (IC's law) rather than holding its position (`vtfic.control.redundancy`)
VTFIC, IC, ESTIMATED, HOLD, STOP = 0, 1, 2, 3, 4
MODE_NAMES = ("vtfic", "ic", "estimated", "hold", "stop")


def leg_positions(spacing: float = DEFAULT_SPACING, q_alpha: str = "geometric") -> tuple[np.ndarray, np.ndarray]:
    """(x_i, y_i) [m] of the six legs in the body frame."""
    return 0.5 * spacing * Q_BETA, math.sqrt(3.0) * spacing / 6.0 * Q_ALPHA[q_alpha]


def track_y(leg: str, spacing: float = DEFAULT_SPACING) -> float:
    """Lateral position [m] of one leg's track."""
    return float(leg_positions(spacing)[1][LEGS.index(leg)])


@dataclass(frozen=True)
class Measurement:
    """What a plant reports each control period (SI; leg arrays ``(..., n_legs)``).

    ``foot_height`` is the foot's height relative to the body (the hip plane, Z up)
    where the body moves; on the single-leg plant, whose body does not move, it is
    the world height.  With ``body_height``, ``pitch`` and ``roll`` given (six legs),
    the foot's world height is ``z + x_i·sinβ + y_i·sinα + foot_height`` (eq. 7).
    ``specific_force`` is what an accelerometer on the body reads, in body axes
    (x forward, y left, z up): a − g, ≈ (0, 0, g) at rest — the contact forces'
    sum divided by the mass.  ``time`` must advance with every fresh sample: a repeated time marks a lost or
    delayed packet.  ``terrain_slope`` (dh/dx under the foot) is read only by the
    'oracle' slope source; a real robot leaves it None.  ``scans`` are the forward terrain sensor's
    (`vtfic.sensors.preview`), empty without one or between its scans.
    """

    force: np.ndarray  # F^e [N], compressive > 0
    foot_height: np.ndarray  # X^a [m], Z up
    foot_velocity: np.ndarray  # Ẋ^a [m/s]
    speed: np.ndarray | float  # v0 [m/s], forward speed (batch-broadcastable)
    time: float = 0.0  # [s]
    terrain_slope: np.ndarray | None = None  # dh/dx [-] (analysis only)
    body_height: np.ndarray | float | None = None  # z [m], six-leg plants (batch-broadcastable)
    pitch: np.ndarray | float | None = None  # β [rad], nose up
    roll: np.ndarray | float | None = None  # α [rad], left side up
    pitch_rate: np.ndarray | float | None = None  # [rad/s]
    roll_rate: np.ndarray | float | None = None  # [rad/s]
    specific_force: np.ndarray | None = None  # (f_x, f_y, f_z) [m/s²], batch axes first; None: not
    #                                   measured (the body monitor then has no equations to check)
    scans: tuple = ()  # the forward terrain sensor's scans delivered this period (vtfic.sensors.preview.Scan)


@dataclass(frozen=True)
class Command:
    """Commanded foot motion for one period (Z up)."""

    velocity: np.ndarray  # Ẋ^c [m/s], |·| ≤ velocity limit
    position: np.ndarray  # X^c [m]
    acceleration: np.ndarray  # Ẍ^c [m/s²]
    stop: bool = False  # controlled stop of the robot requested

    @classmethod
    def of_velocity(cls, velocity: np.ndarray) -> Command:
        """A command of foot velocities [m/s] alone, position and acceleration zero: what a plant steps on (it
        reads only the velocity and the stop flag)."""
        return cls(velocity=velocity, position=np.zeros_like(velocity), acceleration=np.zeros_like(velocity))
