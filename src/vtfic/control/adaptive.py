"""Adaptive force tracking (baseline ``ic-adaptive``): the form of Jung, Hsia & Bonitz (2004).

S. Jung, T. C. Hsia, R. G. Bonitz, "Force tracking impedance control of robot manipulators under
unknown environment", IEEE Trans. Control Systems Technology 12(3), 2004, adapt the impedance's
damping term online, ``m·ë + b·(ė + Φ(t)) = Δf`` with ``Φ(t) = Φ(t−λ) + η·Δf(t−λ)/b``, so that the
force error is integrated out whatever the environment's stiffness and position.  Our law (17) is a
level higher (it commands the foot's velocity), so the same term enters at the acceleration level:

    M^d·X⃛ + B^d·(Ẍ − Φ) + K^d·Ẋ = F^e − F^di,    B^d·Φ_t = B^d·Φ_{t−1} + η·(F^e_t − F^d)

with Φ_F = B^d·Φ [N] carried as the state and F^di = F^df − Φ_F.  On the six-leg robot F^d here is the
leg's target as the attitude moment shifted it (F^d + ΔF^att, docs/controller.md): measured against the
bare F^d the integral would cancel the moment that holds the body level.  The current sample enters at once
(the target is computed from the current sample throughout, docs/controller.md).  Φ_F is bounded by
``limit`` (anti-windup), held while the wheel is off the ground (there is no force error to learn
from in flight), and cleared while the leg runs a degraded mode's plain IC.

Duan, Gan, Chen & Dai's variable-damping law (Robotics and Autonomous Systems 102, 2018) reaches the
same integral by a time-varying damping Δb(t) = b·Φ(t)/(ė + ε); it divides by the velocity error,
singular at ė = −ε (ε only moves the singularity), which is why the additive form above is used.
"""

from __future__ import annotations

import numpy as np

from .params import AdaptiveParams


def update(p: AdaptiveParams, phi_force: np.ndarray, force_error: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Φ_F⁺ [N] from Φ_F [N] and the force error F^e − F^d [N]; held where ``contact`` is false."""
    grown = np.clip(phi_force + p.eta * force_error, -p.limit, p.limit)
    return np.where(contact, grown, phi_force)
