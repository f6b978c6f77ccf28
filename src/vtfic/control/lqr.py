"""Full-body LQR with integral action for the force-level body terms (``attitude.lqr``, the ``lqr-preview`` preset).

The body's three modes q ∈ {z − z_ref, β, α} are driven by the wrench u ∈ {F_z, M_β, M_α} that the six
target shifts give (``AttitudeParams``: ΔF_i = −M_β·x_i/Σx² − M_α·y_i/Σy² − F_z/n), through
I·q̈ = −u + k_tip·q (u acts against q: a positive F_z is taken off the targets).  The force loops are taken
as ideal.  With state x = [q, q̇, ∫q] sampled at T (zero-order hold on u; ∫q summed as the controller
sums it, ∫⁺ = ∫ + T·q), the law u = K·x with K from the discrete algebraic Riccati equation minimises
Σ xᵀQx + uᵀRu, Q and R from Bryson's rule (`BodyLQRParams`).

With R = r·I on the six leg forces the six-input problem separates: the optimal ΔF is the minimum-norm
allocation of the modal wrench, which is the least-squares allocation the controller already applies,
so these three single-input problems are the full-body LQR.
"""

from __future__ import annotations

import numpy as np

from ..interfaces import GRAVITY
from .params import AttitudeParams, BodyLQRParams


def mode_model(inertia: float, tip_stiffness: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (A, B) of one mode, state [q, q̇, ∫q], input u (the wrench that opposes q) [N or N·m]."""
    cont = np.array([[0.0, 1.0], [tip_stiffness / inertia, 0.0]])
    aug = np.zeros((3, 3))
    aug[:2, :2] = cont
    aug[1, 2] = -1.0 / inertia
    # scipy.linalg lazily: 0.13 s of every run's start, where only lqr-preview needs it
    from scipy.linalg import expm

    zoh = expm(aug * period)
    A = np.zeros((3, 3))
    A[:2, :2] = zoh[:2, :2]
    A[2] = (period, 0.0, 1.0)
    B = np.array([zoh[0, 2], zoh[1, 2], 0.0])[:, None]
    return A, B


def mode_weights(p: BodyLQRParams, mode: int) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's (Q, R) of mode 0 (heave), 1 (pitch) or 2 (roll)."""
    if mode == 0:
        scales, u_max = (p.max_height, p.max_heave_rate, p.max_height_integral), p.max_force
    else:
        scales, u_max = (p.max_angle, p.max_angle_rate, p.max_angle_integral), p.max_moment
    return np.diag(1.0 / np.square(scales)), np.array([[1.0 / u_max**2]])


def mode_models(p: BodyLQRParams, period: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The discrete (A, B) of heave, pitch and roll (`mode_model`) at the period [s]: heave on the body
    mass [kg] with no tipping stiffness, pitch and roll on their inertias [kg·m²], each with the tipping
    stiffness m·g·h [N·m/rad] of the centre of mass at ``com_height`` [m] above the contacts."""
    tip = p.mass * GRAVITY * p.com_height
    return [
        mode_model(p.mass, 0.0, period),
        mode_model(p.pitch_inertia, tip, period),
        mode_model(p.roll_inertia, tip, period),
    ]


def lqr_gains(p: BodyLQRParams, period: float) -> np.ndarray:
    """(3, 3) LQR gains G, rows heave / pitch / roll, columns [q, q̇, ∫q]: the wrench u = G·x (the standard
    form's u = −K·x with G = −K, since u enters the model with a minus sign)."""
    rows = []
    for mode, (A, B) in enumerate(mode_models(p, period)):
        Q, R = mode_weights(p, mode)
        from scipy.linalg import solve_discrete_are

        P = solve_discrete_are(A, B, Q, R)
        rows.append(-np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)[0])
    return np.array(rows)


def closed_loop_radius(p: BodyLQRParams, period: float) -> float:
    """The largest |eigenvalue| of A + B·G over the three modes (< 1: the nominal body loop is stable)."""
    G = lqr_gains(p, period)
    return max(
        float(np.max(np.abs(np.linalg.eigvals(A + B @ G[m : m + 1]))))
        for m, (A, B) in enumerate(mode_models(p, period))
    )


def body_gains(attitude: AttitudeParams, period: float) -> np.ndarray:
    """(3, 3) gains of the force-level body terms, rows heave / pitch / roll, columns stiffness, damping,
    integral [N/m, N·s/m, N/(m·s); N·m/rad, N·m·s/rad, N·m/(rad·s)]: the LQR's when ``lqr.enabled``,
    else the moment_* gains for both angles and the heave_* gains."""
    if attitude.lqr.enabled:
        return lqr_gains(attitude.lqr, period)
    moment = (attitude.moment_stiffness, attitude.moment_damping, attitude.moment_integral)
    return np.array([(attitude.heave_stiffness, attitude.heave_damping, attitude.heave_integral), moment, moment])
