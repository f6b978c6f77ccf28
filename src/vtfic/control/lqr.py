"""Full-body LQR with integral action for the force-level body terms (``attitude.lqr``, the ``lqr-preview`` preset).

The body's three modes q ∈ {z − z_ref, β, α} are driven by the wrench u ∈ {F_z, M_β, M_α} that the six
target shifts give (``AttitudeParams``: ΔF_i = −M_β·x_i/Σx² − M_α·y_i/Σy² − F_z/n), through
I·q̈ = −u_a + k_tip·q (u acts against q: a positive F_z is taken off the targets).  With state
x = [q, q̇, ∫q] sampled at T (zero-order hold on u; ∫q summed as the controller sums it, ∫⁺ = ∫ + T·q),
the law u = G·x with G from the discrete algebraic Riccati equation minimises Σ xᵀQx + uᵀRu, Q and R from
Bryson's rule (`BodyLQRParams`).

**The force loops** (``force_loop``).  The wrench is not applied at once: each leg's impedance law tracks
its target through the contact, F/F^d = (k^e + b^e·s)/(M^d·s³ + B^d·s² + (K^d + b^e)·s + k^e) on a still
body (eq. 1 and 2), whose −3 dB bandwidth is 9.5 rad/s (1.5 Hz) at the defaults (`force_loop_bandwidth`).
The 'lag' model (the default) puts a first-order lag at that bandwidth between the commanded wrench u and
the applied one u_a, u̇_a = ω_c·(u − u_a), so the state is [q, q̇, ∫q, u_a] and the law feeds u_a back
too; the controller runs the same lag on the clipped shifts' wrench to know u_a.  The 'ideal' model's
gains ask for pitch and roll poles near 47 and 85 rad/s, which the 1.5 Hz loops cannot give: on the lag
model those gains are unstable (eigenvalues at +0.6 ± 23j and +1.0 ± 30j rad/s), the lag design's poles
are all in the left half-plane (tests/test_lqr_preview.py).

With R = r·I on the six leg forces the six-input problem separates: the optimal ΔF is the minimum-norm
allocation of the modal wrench, which is the least-squares allocation the controller already applies,
so these three single-input problems are the full-body LQR.
"""

from __future__ import annotations

import numpy as np

from ..interfaces import GRAVITY
from .params import BodyLQRParams, ContactModelParams, ControllerParams, ImpedanceParams


def force_loop_bandwidth(impedance: ImpedanceParams, contact: ContactModelParams) -> float:
    """The −3 dB frequency [rad/s] of one leg's force loop on a still body: the impedance law (eq. 1,
    M^d·X⃛ + B^d·Ẍ + K^d·Ẋ = F^e − F^d) on the contact F^e = k^e·δ + b^e·δ̇ (eq. 2), so
    F^e/F^d = (k^e + b^e·s)/(M^d·s³ + B^d·s² + (K^d + b^e)·s + k^e), unity at rest.  The first frequency
    where |F^e/F^d| falls to 1/√2, found on a log grid and refined by bisection."""
    m, b, k = impedance.M_d, impedance.B_d, impedance.K_d
    ke, be = contact.k_e, contact.b_e

    def gain(w: np.ndarray) -> np.ndarray:
        s = 1j * w
        return np.abs((ke + be * s) / (m * s**3 + b * s**2 + (k + be) * s + ke))

    grid = np.logspace(-4, 6, 2001)
    below = np.flatnonzero(gain(grid) < 1 / np.sqrt(2))
    i = int(below[0])  # the loop is strictly proper, so its gain falls below 1/√2 within the grid
    lo, hi = float(grid[max(i - 1, 0)]), float(grid[i])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gain(np.array([mid]))[0] >= 1 / np.sqrt(2) else (lo, mid)
    return 0.5 * (lo + hi)


def loop_bandwidth(p: ControllerParams) -> float | None:
    """The force loops' bandwidth ω_c [rad/s] in the LQR's model (``attitude.lqr.force_loop``): None for
    'ideal'; 2π·``force_loop_bandwidth`` where given, else `force_loop_bandwidth` of the impedance law on
    the controller's contact model."""
    lq = p.attitude.lqr
    if lq.force_loop == "ideal":
        return None
    if lq.force_loop_bandwidth is not None:
        return 2.0 * np.pi * lq.force_loop_bandwidth
    return force_loop_bandwidth(p.impedance, p.fdfe.contact)


def mode_model(
    inertia: float, tip_stiffness: float, period: float, bandwidth: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (A, B) of one mode, input u (the wrench that opposes q) [N or N·m]: state [q, q̇, ∫q] with
    ideal force loops (``bandwidth`` None), [q, q̇, ∫q, u_a] with the lag u̇_a = ω_c·(u − u_a) at
    ``bandwidth`` = ω_c [rad/s]."""
    # scipy.linalg lazily: 0.13 s of every run's start, where only lqr-preview needs it
    from scipy.linalg import expm

    if bandwidth is None:
        aug = np.zeros((3, 3))
        aug[:2, :2] = [[0.0, 1.0], [tip_stiffness / inertia, 0.0]]
        aug[1, 2] = -1.0 / inertia
        zoh = expm(aug * period)
        A = np.zeros((3, 3))
        A[:2, :2] = zoh[:2, :2]
        A[2] = (period, 0.0, 1.0)
        return A, np.array([zoh[0, 2], zoh[1, 2], 0.0])[:, None]
    # continuous [q, q̇, u_a] with the input u appended as a held state: exp gives the zero-order hold
    aug = np.zeros((4, 4))
    aug[:3, :3] = [[0.0, 1.0, 0.0], [tip_stiffness / inertia, 0.0, -1.0 / inertia], [0.0, 0.0, -bandwidth]]
    aug[2, 3] = bandwidth
    zoh = expm(aug * period)
    A = np.zeros((4, 4))
    A[np.ix_([0, 1, 3], [0, 1, 3])] = zoh[:3, :3]
    A[2] = (period, 0.0, 1.0, 0.0)
    B = np.zeros((4, 1))
    B[[0, 1, 3], 0] = zoh[:3, 3]
    return A, B


def mode_weights(p: BodyLQRParams, mode: int, lagged: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's (Q, R) of mode 0 (heave), 1 (pitch) or 2 (roll); with ``lagged`` the applied wrench u_a
    is a state of weight 0 (only what it does to the body counts)."""
    if mode == 0:
        scales, u_max = (p.max_height, p.max_heave_rate, p.max_height_integral), p.max_force
    else:
        scales, u_max = (p.max_angle, p.max_angle_rate, p.max_angle_integral), p.max_moment
    weights = 1.0 / np.square(scales)
    return np.diag(np.append(weights, 0.0) if lagged else weights), np.array([[1.0 / u_max**2]])


def mode_models(p: BodyLQRParams, period: float, bandwidth: float | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """The discrete (A, B) of heave, pitch and roll (`mode_model`) at the period [s]: heave on the body
    mass [kg] with no tipping stiffness, pitch and roll on their inertias [kg·m²], each with the tipping
    stiffness m·g·h [N·m/rad] of the centre of mass at ``com_height`` [m] above the contacts; the force
    loops at ``bandwidth`` [rad/s] (None: ideal)."""
    tip = p.mass * GRAVITY * p.com_height
    return [
        mode_model(p.mass, 0.0, period, bandwidth),
        mode_model(p.pitch_inertia, tip, period, bandwidth),
        mode_model(p.roll_inertia, tip, period, bandwidth),
    ]


def lqr_gains(p: BodyLQRParams, period: float, bandwidth: float | None = None) -> np.ndarray:
    """LQR gains G, rows heave / pitch / roll, columns [q, q̇, ∫q] (3, 3) or, with the force loops' lag at
    ``bandwidth`` [rad/s], [q, q̇, ∫q, u_a] (3, 4): the wrench u = G·x (the standard form's u = −K·x with
    G = −K, since u enters the model with a minus sign)."""
    from scipy.linalg import solve_discrete_are

    rows = []
    for mode, (A, B) in enumerate(mode_models(p, period, bandwidth)):
        Q, R = mode_weights(p, mode, bandwidth is not None)
        P = solve_discrete_are(A, B, Q, R)
        rows.append(-np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)[0])
    return np.array(rows)


def closed_loop_radius(p: BodyLQRParams, period: float, bandwidth: float | None = None) -> float:
    """The largest |eigenvalue| of A + B·G over the three modes (< 1: the nominal body loop is stable)."""
    G = lqr_gains(p, period, bandwidth)
    return max(
        float(np.max(np.abs(np.linalg.eigvals(A + B @ G[m : m + 1]))))
        for m, (A, B) in enumerate(mode_models(p, period, bandwidth))
    )


def body_gains(p: ControllerParams) -> np.ndarray:
    """(3, 4) gains of the force-level body terms, rows heave / pitch / roll, columns stiffness, damping,
    integral, applied wrench [N/m, N·s/m, N/(m·s), 1; N·m/rad, N·m·s/rad, N·m/(rad·s), 1]: the LQR's when
    ``attitude.lqr.enabled`` (the last column 0 for ideal force loops), else the moment_* gains for both
    angles and the heave_* gains with no wrench feedback."""
    attitude = p.attitude
    gains = np.zeros((3, 4))
    if attitude.lqr.enabled:
        g = lqr_gains(attitude.lqr, p.period, loop_bandwidth(p))
        gains[:, : g.shape[1]] = g
        return gains
    moment = (attitude.moment_stiffness, attitude.moment_damping, attitude.moment_integral)
    gains[:, :3] = [(attitude.heave_stiffness, attitude.heave_damping, attitude.heave_integral), moment, moment]
    return gains


def wrench_bandwidth(p: ControllerParams) -> float | None:
    """ω_c [rad/s] of the applied wrench the controller models and feeds back, or None where it feeds none
    back: the LQR off, or its force loops ideal."""
    return loop_bandwidth(p) if p.attitude.lqr.enabled else None


def wrench_lag(p: ControllerParams) -> float:
    """The applied wrench's decay per period, e^{−ω_c·T} (`mode_model`'s zero-order hold of the lag): the
    controller's u_a⁺ = e^{−ω_c·T}·u_a + (1 − e^{−ω_c·T})·u; 1 where `wrench_bandwidth` is None."""
    w = wrench_bandwidth(p)
    return 1.0 if w is None else float(np.exp(-w * p.period))
