"""Stability of the in-contact force loop: continuous poles, Popov/circle check, sampled loop.

Permanent contact on flat ground, constant F^df, no velocity saturation
(reconstruction.md §2 (19)–(22)).  With x = (Ẋ^a, Ẍ^a, F^e − F^df) the loop is

    ẋ1 = x2,  ẋ2 = (−K^d·x1 − B^d·x2 + x3 + φ(x3))/M^d,
    ẋ3 = −m^e·ẋ2 − b^e·x2 − k^e·x1            (P1; P2 drops m^e),

with the FCAC nonlinearity φ(x3) = K·x3³ (m = 3) in the sector [0, ∞).  The paper's
Lyapunov argument (22) is invalid (V̇ is indefinite); the conclusion holds in
continuous time — every frozen gain g = 1 + 3K·x3² gives a Hurwitz matrix and
the Popov criterion holds — and the real limit is the sampling: the discrete
loop ``s⁺ = (Φ + g·γ·c)·s`` with the impedance discretisation (Φ, γ) of
:mod:`vtfic.control.impedance` and F^e = c·s, c = [−k^e, −b^e, −m^e] on the
state s = (X, Ẋ, Ẍ) (deviations from equilibrium).
"""

from __future__ import annotations

import numpy as np

from ..control.impedance import discrete_matrices
from ..control.params import ContactModelParams, ImpedanceParams


def _mass(contact: ContactModelParams, model: str) -> float:
    if model not in ("P1", "P2"):
        raise ValueError(f"contact model = {model!r}: must be 'P1' or 'P2'")
    return contact.m_e if model == "P1" else 0.0


def continuous_matrix(imp: ImpedanceParams, contact: ContactModelParams, gain: float = 1.0,
                      model: str = "P1") -> np.ndarray:
    """A of the linearised loop (19)–(21) at frozen gain ``gain`` = d(F^e − F^di)/dF^e."""
    M, B, K = imp.M_d, imp.B_d, imp.K_d
    m, b, k = _mass(contact, model), contact.b_e, contact.k_e
    row2 = np.array([-K / M, -B / M, gain / M])
    row3 = -m * row2 + np.array([-k, -b, 0.0])
    return np.vstack([[0.0, 1.0, 0.0], row2, row3])


def continuous_poles(imp, contact, gain: float = 1.0, model: str = "P1") -> np.ndarray:
    """Poles [1/s] sorted by real part (most negative first)."""
    ev = np.linalg.eigvals(continuous_matrix(imp, contact, gain, model))
    return ev[np.argsort(ev.real)]


def popov(imp, contact, model: str = "P1", q_grid=None, w_grid=None) -> dict:
    """Popov criterion for the feed-forward φ in the sector [0, ∞).

    Standard form ẋ = A·x − b·u, u = φ(y), y = x3: holds if A is Hurwitz and, for some
    q ≥ 0, Re[(1 + jωq)·G(jω)] ≥ 0 for all ω, G(s) = c(sI − A)⁻¹b.  q = 0 is the
    circle criterion.  Checked on a log frequency grid (1e-3 … 1e5 rad/s).
    """
    a = continuous_matrix(imp, contact, 1.0, model)
    m = _mass(contact, model)
    b_in = -np.array([0.0, 1.0 / imp.M_d, -m / imp.M_d])  # φ enters as +b·φ, written as −b_in·φ
    c = np.array([0.0, 0.0, 1.0])
    w = np.logspace(-3, 5, 4000) if w_grid is None else np.asarray(w_grid)
    qs = np.concatenate([[0.0], np.logspace(-4, 2, 61)]) if q_grid is None else np.asarray(q_grid)
    eye = np.eye(3)
    G = np.array([c @ np.linalg.solve(1j * wi * eye - a, b_in) for wi in w])
    hurwitz = bool(np.all(np.linalg.eigvals(a).real < 0))
    best = None
    for q in qs:
        margin = float(np.min(((1 + 1j * w * q) * G).real))
        if best is None or margin > best[1]:
            best = (float(q), margin)
        if margin >= -1e-12 and hurwitz:
            return {"holds": True, "hurwitz": hurwitz, "q": float(q), "min_real": margin,
                    "circle_holds": bool(hurwitz and float(np.min(G.real)) >= -1e-12)}
    return {"holds": False, "hurwitz": hurwitz, "q": best[0], "min_real": best[1],
            "circle_holds": bool(hurwitz and float(np.min(G.real)) >= -1e-12)}


def sampled_matrix(imp, contact, period: float, gain: float = 1.0, model: str = "P1",
                   discretisation: str = "euler") -> np.ndarray:
    phi, gamma = discrete_matrices(imp, period, discretisation)
    c = np.array([-contact.k_e, -contact.b_e, -_mass(contact, model)])
    return phi + gain * np.outer(gamma, c)


def spectral_radius(imp, contact, period: float, gain: float = 1.0, model: str = "P1",
                    discretisation: str = "euler") -> float:
    """Spectral radius of the sampled loop (< 1: stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(sampled_matrix(imp, contact, period, gain, model,
                                                                 discretisation)))))


def max_stable_gain(imp, contact, period: float, model: str = "P1", discretisation: str = "euler",
                    g_hi: float = 1e7) -> float:
    """Largest frozen gain g ≥ 1 with spectral radius < 1 (bisection in log g); 0 if g = 1 is unstable."""
    def stable(g):
        return spectral_radius(imp, contact, period, g, model, discretisation) < 1.0
    if not stable(1.0):
        return 0.0
    if stable(g_hi):
        return float("inf")
    lo, hi = 0.0, np.log(g_hi)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if stable(np.exp(mid)):
            lo = mid
        else:
            hi = mid
    return float(np.exp(lo))


def k_max(imp, contact, period: float, error: float, power: float = 3.0, model: str = "P1",
          discretisation: str = "euler") -> float:
    """Largest FCAC gain K for which the frozen loop at |e| = ``error`` [N] stays stable.

    g = 1 + m·K·|e|^{m−1}  ⇒  K_max = (g_max − 1)/(m·|e|^{m−1}).
    """
    g = max_stable_gain(imp, contact, period, model, discretisation)
    if g <= 1.0:
        return 0.0
    if power == 0:
        return float("inf")
    return (g - 1.0) / (power * error ** (power - 1.0))


def ic_loop(imp: ImpedanceParams, k_e: float, b_e: float, period: float,
            discretisation: str = "euler") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the sampled IC loop as the single-leg simulation runs it: flat ground in permanent
    contact, Kelvin–Voigt contact (P2), the ideal actuator (the foot velocity ramps over each period to
    the command, so the foot moves by T·(Ẋ^a + Ẋ^c)/2), no limit reached.

    State (X^c, Ẋ^c, Ẍ^c, X^a, Ẋ^a) [m, m/s, m/s², m, m/s]; inputs (F^d [N], ground height h [m]);
    output F^e = k^e·(h − X^a) − b^e·Ẋ^a [N] at the sample.  The oracle of ``tests/test_oracles.py``
    (python-control's ``forced_response`` against the simulation) and of the bench's peer."""
    phi, gamma = discrete_matrices(imp, period, discretisation)
    c_force = np.array([0.0, 0.0, 0.0, -k_e, -b_e])     # F^e from the state
    d_force = np.array([0.0, k_e])                        # … and from the inputs (h)
    A = np.zeros((5, 5))
    B = np.zeros((5, 2))
    # impedance chain s⁺ = Φ·s + γ·(F^e − F^d)
    A[:3, :3] = phi
    A[:3] += np.outer(gamma, c_force)
    B[:3] += np.outer(gamma, d_force - np.array([1.0, 0.0]))
    # the foot: Ẋ^a⁺ = Ẋ^c⁺, X^a⁺ = X^a + T·(Ẋ^a + Ẋ^c⁺)/2
    A[4], B[4] = A[1], B[1]
    A[3] = 0.5 * period * (A[1] + np.eye(5)[4]) + np.eye(5)[3]
    B[3] = 0.5 * period * B[1]
    return A, B, c_force[None, :], d_force[None, :]


def analysis_table(imp, contact, periods, gains, error: float, power: float) -> dict:
    """Everything the ``vtfic stability`` command prints, as a dict (JSON-ready)."""
    out: dict = {"continuous": {}, "popov": {}, "sampled": []}
    for model in ("P1", "P2"):
        out["continuous"][model] = [complex(p).real if abs(complex(p).imag) < 1e-9 else str(p)
                                    for p in continuous_poles(imp, contact, 1.0, model)]
        out["popov"][model] = popov(imp, contact, model)
    for model in ("P1", "P2"):
        for disc in ("euler", "zoh"):
            for T in periods:
                row = {"model": model, "discretisation": disc, "period_s": T,
                       "rho": {str(g): spectral_radius(imp, contact, T, g, model, disc) for g in gains},
                       "g_max": max_stable_gain(imp, contact, T, model, disc),
                       "K_max": k_max(imp, contact, T, error, power, model, disc)}
                out["sampled"].append(row)
    return out
