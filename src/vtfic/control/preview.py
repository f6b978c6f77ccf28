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
the window does not fit in the buffer's past (d − w < 1 or d + w ≥ L).  Both backends follow this module:
the numpy controller calls :func:`take`, the compiled one transcribes it sample by sample.
"""

from __future__ import annotations

import math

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


def delay(dx: float, speed: float, p: ControllerParams, length: int) -> int:
    """The age in periods of the window's centre, or 0 where the leg must keep its own estimate."""
    pv, T = p.fdfe.preview, p.period
    if dx <= 0.0 or not speed >= pv.min_speed:
        return 0
    d = int(np.floor((dx / speed - pv.lead) / T + 0.5))   # half up, as the compiled kernel rounds
    w = half_window(p)
    return d if d - w >= 1 and d + w < length else 0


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


def fit(buf: np.ndarray, ok: np.ndarray, centre: int, w: int, T: float) -> tuple[float, float, bool]:
    """(v̂ [m/s], â [m/s²], valid) of the quadratic least-squares fit to buf[centre − w … centre + w]
    (ring indices), in the order of operations the compiled kernel uses."""
    length = buf.shape[-1]
    s2, mean, s4 = fit_sums(w)
    slope, curve, valid = 0.0, 0.0, True
    for i in range(-w, w + 1):
        slot = (centre + i) % length
        valid = valid and bool(ok[slot])
        slope += i * buf[slot]
        curve += (i * i - mean) * buf[slot]
    return slope / s2 / T, 2.0 * curve / s4 / (T * T), valid


def take(p: ControllerParams, dis: np.ndarray, terrain: np.ndarray, valid: np.ndarray, buf: np.ndarray,
         buf_ok: np.ndarray, at: int, speed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F^dis per leg with the preview, the new terrain and validity buffers).  ``at`` is the slot written this
    period; ``dis``/``terrain``/``valid`` are shaped (..., 6), the buffers (..., 6, L); ``speed`` a scalar
    or (..., 1)."""
    from .fdfe import dob_force
    ahead, dx = legs_ahead(p.geometry.spacing, dis.shape[-1])
    length, w, T = buf.shape[-1], half_window(p), p.period
    out = dis.copy()
    speeds = np.broadcast_to(np.asarray(speed, float), dis.shape[:-1] + (1,))
    for j in np.flatnonzero(ahead >= 0):
        for idx in np.ndindex(dis.shape[:-1]):
            d = delay(float(dx[j]), float(speeds[idx][0]), p, length)
            if d:
                v, a, ok = fit(buf[idx + (ahead[j],)], buf_ok[idx + (ahead[j],)], at - d, w, T)
                if ok and math.isfinite(v) and math.isfinite(a):
                    out[idx + (j,)] = dob_force(p.fdfe.dob, p.impedance.K_d, p.impedance.B_d, v, a)
    buf, buf_ok = buf.copy(), buf_ok.copy()
    buf[..., at], buf_ok[..., at] = terrain, valid
    return out, buf, buf_ok
