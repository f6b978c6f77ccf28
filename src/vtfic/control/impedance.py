"""Velocity-level impedance law, eq. (1)/(17), in two discretisations.

State per leg: commanded foot position X^c [m], velocity Ẋ^c [m/s] and
acceleration Ẍ^c [m/s²] (Z up).  Input ``u = F^e − F^di`` [N], held over a
period.  The continuous law ``M·X⃛ + B·Ẍ + K·Ẋ = u`` (eq. 1) gives the chain

    d/dt [X, Ẋ, Ẍ] = A·[X, Ẋ, Ẍ] + b·u,   A = [[0,1,0],[0,0,1],[0,−K/M,−B/M]],  b = [0,0,1/M].

Both discretisations are written ``s⁺ = Φ·s + γ·u``:

* ``euler`` — eq. (17) as printed: Ẍ⁺ = Ẍ + T·(u − B·Ẍ − K·Ẋ)/M, Ẋ⁺ = Ẋ + T·Ẍ⁺, X⁺ = X + T·Ẋ⁺;
* ``zoh``   — exact: Φ = e^{AT}, γ = ∫₀ᵀ e^{Aτ}dτ·b.

The velocity limit is applied after the update with anti-windup: the clipped
velocity replaces Ẋ⁺, and an acceleration that pushes further into the limit is
zeroed (conditional integration), so the state never winds up.
"""

from __future__ import annotations

import numpy as np

from .params import ImpedanceParams


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small square matrix (scaling and squaring, Taylor order 18).

    numpy-only so that `vtfic.control` needs no SciPy; checked against
    ``scipy.linalg.expm`` in the tests.
    """
    a = np.asarray(a, dtype=float)
    norm = np.linalg.norm(a, 1)
    squarings = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    scaled = a / 2.0**squarings
    term = np.eye(a.shape[0])
    out = term.copy()
    for k in range(1, 19):
        term = term @ scaled / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


def continuous_matrices(p: ImpedanceParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of the impedance chain in state [X, Ẋ, Ẍ] with input u [N]."""
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -p.K_d / p.M_d, -p.B_d / p.M_d]])
    b = np.array([0.0, 0.0, 1.0 / p.M_d])
    return a, b


def discrete_matrices(
    p: ImpedanceParams, period: float, discretisation: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, γ) of ``s⁺ = Φ·s + γ·u`` for the chosen discretisation, period T [s]."""
    kind = discretisation or p.discretisation
    T = period
    if kind == "euler":
        # rows written exactly as eq. (17): acceleration first, then velocity, then position
        acc = np.array([0.0, -T * p.K_d / p.M_d, 1.0 - T * p.B_d / p.M_d])
        vel = np.array([0.0, 1.0, 0.0]) + T * acc
        pos = np.array([1.0, 0.0, 0.0]) + T * vel
        phi = np.vstack([pos, vel, acc])
        g_acc = T / p.M_d
        gamma = np.array([T * T * g_acc, T * g_acc, g_acc])
        return phi, gamma
    if kind == "zoh":
        a, b = continuous_matrices(p)
        aug = np.zeros((4, 4))
        aug[:3, :3] = a
        aug[:3, 3] = b
        e = expm(aug * T)
        return e[:3, :3].copy(), e[:3, 3].copy()
    raise ValueError(f"impedance.discretisation = {kind!r}: must be one of 'euler', 'zoh'")
