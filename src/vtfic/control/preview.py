"""Wheelbase preview (``fdfe.preview``, the ``lqr-preview`` preset): the leg behind on a track takes the
terrain the leg ahead's observer has seen, delayed by their x offset at the measured speed, less a lead.

Every leg's terrain estimate X̂^e (the terrain observer's, world frame) and whether it was valid — the leg
in contact, its estimate finite, the leg in VTFIC mode — go into a ring buffer of ``horizon/T`` periods.
The leg behind centres a window of 2w + 1 samples on the one d = round((Δx/v0 − lead)/T) periods old and
fits a quadratic to them by least squares (Savitzky–Golay): the fit's slope and curvature at the centre
give the terrain's velocity v̂ = b/T and acceleration â = 2c/T² at the leg's arrival, less the lead.
F^dis = K^d·(v̂ + τ·â) + B^d·â as in the ``'dob'`` form, saturated alike.

Because the window lies in the past, the fit is zero-phase: the smoothing costs no delay, which is what
the leg's own causal Q filter cannot do.  On MuJoCo the force signal carries each wheel's own bounce
(front and hind legs' F^dis correlate at 0.5 sample by sample, 0.9 over 40 ms); the window removes that.

The leg keeps its own F^dis when a sample of its window was not valid, when v0 < ``min_speed``, or when
the window does not fit in the buffer's past (d − w < 1 or d + w ≥ L).  This module gives the layout
(legs ahead, buffer length, window, the fit's sums); the compiled step does the per-period work
(`vtfic.control.compiled._preview_force`).
"""

from __future__ import annotations

import numpy as np

from ..interfaces import leg_positions
from .params import ControllerParams


def legs_ahead(spacing: float, n_legs: int) -> tuple[np.ndarray, np.ndarray]:
    """(ahead, Δx) for six slots: the index of the nearest leg ahead on the same track (−1: none) and the x
    offset to it [m].  Only a six-leg robot has tracks shared by two legs (RF→RH, LF→LH)."""
    ahead, dx = np.full(6, -1, dtype=np.int64), np.zeros(6)
    if n_legs != 6:
        return ahead, dx
    x, y = leg_positions(spacing)
    for j in range(6):
        front = [k for k in range(6) if abs(y[k] - y[j]) < 1e-9 and x[k] > x[j] + 1e-9]
        if front:
            k = min(front, key=lambda k: x[k])
            ahead[j], dx[j] = k, x[k] - x[j]
    return ahead, dx


def preview_length(p: ControllerParams) -> int:
    """Periods the ring buffer holds (1 when preview is off, so the state stays small)."""
    pv = p.fdfe.preview
    return max(1, int(round(pv.horizon / p.period))) if pv.enabled else 1


def half_window(p: ControllerParams) -> int:
    """w: the fit's half-width in periods (at least 1: a quadratic needs three samples)."""
    return max(1, int(round(p.fdfe.preview.smoothing / p.period)))


def fit_sums(w: int) -> tuple[float, float, float]:
    """(Σi², mean of i², Σ(i² − mean)²) over i = −w … w: the fit's constants (packed once for the kernel)."""
    s2 = 0.0
    for i in range(-w, w + 1):
        s2 += i * i
    mean = s2 / (2 * w + 1)
    s4 = 0.0
    for i in range(-w, w + 1):
        s4 += (i * i - mean) * (i * i - mean)
    return s2, mean, s4
