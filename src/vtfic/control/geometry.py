"""Six-leg geometry: a regular hexagon whose front–hind spacing is l (reconstruction.md §2 (4)–(7), §3).

Leg order everywhere: ``[LF, LM, LH, RH, RM, RF]``; x forward, y left.
``x_i = (l/2)·Q^β_i``, ``y_i = (√3·l/6)·Q^α_i`` with Q^β = [1, 0, −1, −1, 0, 1] and the
geometry-consistent Q^α = [1, 2, 1, −1, −2, −1] (the paper prints 3 for the middle
legs, which contradicts its own distances RF–RH = l and lateral LM–RH = √3·l/2;
available as ``q_alpha = 'printed'`` in the slope model only).  The one source of
these numbers for the controller and the plants.
"""

from __future__ import annotations

import math

import numpy as np

LEGS = ("LF", "LM", "LH", "RH", "RM", "RF")
Q_BETA = np.array([1.0, 0.0, -1.0, -1.0, 0.0, 1.0])
Q_ALPHA = {"geometric": np.array([1.0, 2.0, 1.0, -1.0, -2.0, -1.0]),
           "printed": np.array([1.0, 3.0, 1.0, -1.0, -3.0, -1.0])}
DEFAULT_SPACING = 1.2  # [m], front–hind spacing l (not given in the paper; ≈ 2 m long robot)


def leg_positions(spacing: float = DEFAULT_SPACING, q_alpha: str = "geometric") -> tuple[np.ndarray, np.ndarray]:
    """(x_i, y_i) [m] of the six legs in the body frame."""
    return 0.5 * spacing * Q_BETA, math.sqrt(3.0) * spacing / 6.0 * Q_ALPHA[q_alpha]
