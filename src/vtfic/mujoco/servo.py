"""Linear ADRC for the electric cylinders (numpy; one instance drives all 36 struts).

Plant model per strut: ``ℓ̈ = b0·u + f`` with f the total disturbance (load,
gravity, coupling through the plate).  The extended state observer estimates
z = (ℓ, ℓ̇, f)::

    ż = A·z + B·u + L·(ℓ − z1),  A = [[0,1,0],[0,0,1],[0,0,0]], B = [0, b0, 0],
    L = (3ω_o, 3ω_o², ω_o³)   (all observer poles at −ω_o)

discretised exactly (zero-order hold over the control period h, so the observer
stays stable for any ω_o·h), and the control law is a PD on the estimate with
the disturbance cancelled::

    u = (ω_c²·(ℓ_ref − z1) + 2ω_c·(ℓ̇_ref − z2) − z3) / b0,   |u| ≤ u_max.

(Gao 2003's bandwidth parameterisation: closed-loop poles at −ω_c.)
"""

from __future__ import annotations

import math

import numpy as np

from .params import ServoParams


class ADRC:
    """Linear ADRC of ``n`` struts (module docstring), discretised for the control ``period`` [s]: b0 =
    1/``effective_mass`` [1/kg], ω_c = 2π·``bandwidth_hz`` [rad/s], ω_o = ``observer_ratio``·ω_c, force limit
    ``u_max`` = ``force_limit`` [N]; ``z`` ``(n, 3)`` holds the estimates (ℓ [m], ℓ̇ [m/s], f [m/s²]) and ``u``
    ``(n,)`` the last force command [N]."""

    def __init__(self, p: ServoParams, period: float, n: int):
        from scipy.linalg import expm

        self.b0 = 1.0 / p.effective_mass
        self.wc = 2 * math.pi * p.bandwidth_hz
        wo = p.observer_ratio * self.wc
        self.u_max = p.force_limit
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
        L = np.array([3 * wo, 3 * wo**2, wo**3])
        Ao = A - np.outer(L, [1.0, 0.0, 0.0])
        Bo = np.column_stack([[0.0, self.b0, 0.0], L])  # inputs (u, ℓ)
        # ZOH: [Φ Γ; 0 I] = expm([[Ao, Bo], [0, 0]]·h)
        M = np.zeros((5, 5))
        M[:3, :3], M[:3, 3:] = Ao, Bo
        E = expm(M * period)
        self.phi, self.gamma = E[:3, :3], E[:3, 3:]
        self.z = np.zeros((n, 3))
        self.u = np.zeros(n)

    def reset(self, length: np.ndarray, load: np.ndarray) -> None:
        """Start at rest at ``length`` [m], with the static force ``load`` [N] already estimated."""
        self.u = np.asarray(load, float).copy()
        self.z = np.column_stack([length, np.zeros_like(length), -self.b0 * self.u])

    def update(self, length: np.ndarray, ref: np.ndarray, ref_rate: np.ndarray) -> np.ndarray:
        """Force command [N] for this period from the estimate, then the observer's prediction
        for the next sample with this sample's length [m] (predictor form)."""
        z, wc = self.z, self.wc
        u = (wc * wc * (ref - z[:, 0]) + 2 * wc * (ref_rate - z[:, 1]) - z[:, 2]) / self.b0
        self.u = np.clip(u, -self.u_max, self.u_max)
        self.z = z @ self.phi.T + np.column_stack([self.u, length]) @ self.gamma.T
        return self.u
