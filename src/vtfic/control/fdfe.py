"""Foot-end disturbance force estimator (FDFE), §3.2: the models' constants.

The impact model's coefficient (9)–(11) and the terrain observer's discrete filter, computed once per
parameter set; the per-period arithmetic (slope, predictor, F^dis, trigger) is the compiled step's
(`vtfic.control.compiled`), and `vtfic.analysis.stability` reads the same constants.
Equation numbers refer to the paper; the corrections are derived in ``docs/controller.md``.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from .impedance import expm as _expm
from .params import ContactModelParams


def impact_coefficient(contact: ContactModelParams, horizon: float) -> float:
    """y(ΔT)/v_hit0 [N·s/m] of the impact model (9)–(11), closed form.

    ``m·d̈ + b·ḋ + k·d = 0``, d(0) = 0, ḋ(0) = v_hit0, ``y = k·d + b·ḋ = −m·d̈``.  With
    roots λ1,2 = (−b ± √(b² − 4mk))/(2m):
    ``y(ΔT) = m·v_hit0·(λ2²·e^{λ2ΔT} − λ1²·e^{λ1ΔT})/(λ1 − λ2)``; y(0+) = b·v_hit0.
    The printed A-matrix has +b/m (an unstable sign error); this is the stable model.
    With m = 0 the response is an instantaneous spike: y(ΔT > 0) = 0.
    """
    m, b, k = contact.m_e, contact.b_e, contact.k_e
    if m == 0.0:
        return 0.0
    disc = b * b - 4.0 * m * k
    if abs(disc) <= 1e-12 * b * b:  # critically damped: h(t) = t·e^{λt}
        lam = -b / (2.0 * m)
        return -m * (2.0 * lam + lam * lam * horizon) * math.exp(lam * horizon)
    root = cmath.sqrt(disc)
    l1, l2 = (-b + root) / (2.0 * m), (-b - root) / (2.0 * m)
    y = m * (l2 * l2 * cmath.exp(l2 * horizon) - l1 * l1 * cmath.exp(l1 * horizon)) / (l1 - l2)
    return float(y.real)


class TerrainObserver:
    """Deflection δ̂ = X̂^e − X^a from the measured force, by inverting the contact model (2).

    In contact ``m·δ̈ + b·δ̇ + k·δ = F^e`` (P1; m = 0 gives the P2 model
    ``b·δ̇ + k·δ = F^e``) holds whatever the terrain does, so δ is the output of
    a stable filter driven by F^e.  The filter is discretised exactly (zero-order
    hold on the mean of the two force samples of the period).  Across a flight
    phase (``slope.observer_flight``) the filter either coasts on with F = 0
    (default) or restarts at touchdown from δ = 0, δ̇ = F/b; a leg in contact at
    reset starts from the static deflection F/k.
    """

    def __init__(self, contact: ContactModelParams, model: str, period: float):
        m, b, k = (contact.m_e if model == "P1" else 0.0), contact.b_e, contact.k_e
        self.k, self.b = k, b
        if m > 0:
            a = np.array([[0.0, 1.0, 0.0], [-k / m, -b / m, 1.0 / m], [0.0, 0.0, 0.0]])
        else:  # first order: δ̇ = (F − kδ)/b; the velocity row is carried as a derived value
            a = np.array([[-k / b, 0.0, 1.0 / b], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        e = _expm(a * period)
        self.phi, self.gamma = e[:2, :2], e[:2, 2]
        self.first_order = m == 0
