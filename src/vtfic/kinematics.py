"""Kinematics of one inverted Stewart-platform leg (numpy only; no simulator import).

Frames (Drake-style names: ``p_AB_C`` is the position of B relative to A, expressed
in C; ``R_AB`` rotates B-frame vectors into A; ``X_AB`` is the pose (R_AB, p_AB_A)):

- ``B``: the robot body (trunk), x forward, y left, z up;
- ``L``: one leg's base frame, at the centre of its base plate on the body's
  underside (the hip), axes parallel to ``B``;
- ``P``: the lower plate, at its centre, z along the plate's normal (up).

Strut j runs from base anchor ``a_j`` (``p_LA_L``, a universal joint on the body)
to plate anchor ``b_j`` (``p_PB_P``, a ball on the plate).  Its length is
``ℓ_j = |p_LP_L + R_LP·b_j − a_j|`` (inverse kinematics).  The forward
kinematics inverts this by Newton's method; the Jacobian maps the plate's
twist (linear velocity v, angular velocity ω, both in L) to strut rates:
``ℓ̇_j = n_jᵀ·v + (R_LP·b_j × n_j)ᵀ·ω`` with ``n_j`` the strut's unit vector.

The paper's Table 1 (leg geometry) is lost; `StewartGeometry` holds the
one set of numbers every module uses, with the reasoning in its docstring and
in ``docs/mujoco.md``.  Arrays broadcast over leading axes (``(..., 6)`` for
six struts; six legs at once is ``(6, 6)``).
"""

from __future__ import annotations

import math

import numpy as np

from .validation import ConfigError, Params, field


class KinematicsError(RuntimeError):
    """Forward kinematics did not converge (or the struts' lengths admit no pose)."""


class WorkspaceError(ConfigError):
    """A commanded plate pose needs a strut length outside the stroke."""


class StewartGeometry(Params):
    """The leg's geometry (Table 1 of the paper is lost; these are our choices).

    Reasoning: the reduced plant's leg is 0.8 m from hip to wheel hub with a
    0.2 m wheel, and adjacent legs on the 1.2 m hexagon are 0.69 m apart, so a
    base plate of radius 0.25 m leaves room between legs.  Anchors sit in pairs
    (the usual 6-6 layout): base pairs centred at 0°, 120°, 240° ± 10°, plate
    pairs at 60°, 180°, 300° ± 10°, and strut j joins base anchor at
    ``120°·k + s·10°`` to the plate anchor at ``120°·k + s·50°`` (s = ±1): each
    strut leans 40° around the axis, so the leg resists sideways and twisting
    loads (a 0.15 m plate; the struts tilt ≈ 13° from vertical at the
    nominal height).  The fork puts the hub 0.1 m below the plate, so the
    nominal plate depth is 0.7 m.  The electric cylinders run from 0.52 m to
    0.94 m (a 0.42 m stroke, retracted-to-extended ratio 1.8, usual for
    electric cylinders), which gives a level plate 0.51–0.92 m below the hip.
    """

    base_radius: float = field(0.25, unit="m", gt=0, le=2, doc="radius of the base anchors on the body")
    plate_radius: float = field(0.15, unit="m", gt=0, le=2, doc="radius of the ball anchors on the lower plate")
    base_half_angle_deg: float = field(10.0, unit="deg", ge=0, lt=60, doc="half the angle between a base pair")
    strut_twist_deg: float = field(
        40.0, unit="deg", ge=0, lt=90, doc="angle between a strut's base and plate anchors around the axis"
    )
    nominal_depth: float = field(0.7, unit="m", gt=0, le=5, doc="plate depth below the hip at the nominal leg length")
    fork_length: float = field(0.1, unit="m", ge=0, le=2, doc="plate centre to wheel hub")
    stroke: tuple[float, float] = field((0.52, 0.94), unit="m", doc="strut (cylinder) length range")

    # -- anchors -------------------------------------------------------------------
    def _angles(self) -> tuple[np.ndarray, np.ndarray]:
        k = np.repeat(np.arange(3), 2) * 2 * math.pi / 3
        s = np.tile([-1.0, 1.0], 3)
        beta = math.radians(self.base_half_angle_deg)
        return k + s * beta, k + s * (beta + math.radians(self.strut_twist_deg))

    def base_anchors(self) -> np.ndarray:
        """p_LA_L [m], (6, 3): the universal joints on the body, in the leg frame."""
        ang, _ = self._angles()
        return np.stack([self.base_radius * np.cos(ang), self.base_radius * np.sin(ang), np.zeros(6)], axis=-1)

    def plate_anchors(self) -> np.ndarray:
        """p_PB_P [m], (6, 3): the balls on the lower plate, in the plate frame."""
        _, ang = self._angles()
        return np.stack([self.plate_radius * np.cos(ang), self.plate_radius * np.sin(ang), np.zeros(6)], axis=-1)

    def level_pose(self, depth: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R_LP, p_LP_L) of a level plate ``depth`` [m] below the hip (broadcasts)."""
        depth = np.asarray(depth, float)
        p = np.zeros(depth.shape + (3,))
        p[..., 2] = -depth
        return np.zeros(depth.shape + (3, 3)) + np.eye(3), p

    def level_depth_range(self) -> tuple[float, float]:
        """(min, max) depth [m] of a level plate with every strut inside the stroke."""
        r2 = float(np.sum((self.plate_anchors() - self.base_anchors())[0, :2] ** 2))
        lo, hi = self.stroke
        if r2 >= lo * lo:
            raise ConfigError(
                f"stroke = {list(self.stroke)}: the minimum length {lo} m is shorter than the "
                f"anchors' horizontal offset {math.sqrt(r2):.3f} m [m]"
            )
        return math.sqrt(lo * lo - r2), math.sqrt(hi * hi - r2)


# -- rotations -------------------------------------------------------------------------
def rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """exp([w]×) [-], (..., 3, 3), Rodrigues' formula for a rotation vector w [rad]."""
    w = np.asarray(w, float)
    th2 = np.sum(w * w, axis=-1)[..., None, None]
    th = np.sqrt(th2)
    tiny = th2 < 1e-16  # series limits: sinθ/θ → 1, (1 − cosθ)/θ² → 1/2
    a = np.where(tiny, 1.0, np.sin(th) / np.where(tiny, 1.0, th))
    b = np.where(tiny, 0.5, (1.0 - np.cos(th)) / np.where(tiny, 1.0, th2))
    wx = np.zeros(w.shape[:-1] + (3, 3))
    wx[..., 0, 1], wx[..., 0, 2], wx[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    wx[..., 1, 0], wx[..., 2, 0], wx[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return np.eye(3) + a * wx + b * (wx @ wx)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (np.cross is slow on small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _rotate_small(w: np.ndarray, R: np.ndarray) -> np.ndarray:
    """exp([w]×)·R for a small Newton update w [rad]: first order, then one Newton–Schulz step
    back onto the rotations (error O(|w|³), far below the FK tolerance for |w| ≲ 0.1 rad)."""
    if float(np.max(np.abs(w))) > 0.05:
        return rotation_from_vector(w) @ R
    wx = np.zeros(w.shape[:-1] + (3, 3))
    wx[..., 0, 1], wx[..., 0, 2], wx[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    wx[..., 1, 0], wx[..., 2, 0], wx[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    R = R + (wx + 0.5 * wx @ wx) @ R
    return 1.5 * R - 0.5 * R @ np.swapaxes(R, -1, -2) @ R


class StewartKinematics:
    """IK, Jacobian, workspace check and FK of a leg (or of legs batched over leading axes)."""

    def __init__(self, geometry: StewartGeometry | None = None):
        self.geometry = geometry or StewartGeometry()
        self.p_LA_L = self.geometry.base_anchors()  # (6, 3)
        self.p_PB_P = self.geometry.plate_anchors()  # (6, 3)
        self.stroke = self.geometry.stroke
        self.offset2 = np.sum((self.p_PB_P - self.p_LA_L)[:, :2] ** 2, axis=-1)  # (6,) [m²]

    # -- inverse kinematics, Jacobian ---------------------------------------------------
    def _plate_anchors_L(self, R_LP: np.ndarray) -> np.ndarray:
        return np.matmul(R_LP[..., None, :, :], self.p_PB_P[..., None])[..., 0]  # (..., 6, 3)

    def strut_vectors(self, R_LP: np.ndarray, p_LP_L: np.ndarray) -> np.ndarray:
        """a_j → b_j [m] in L, (..., 6, 3)."""
        return np.asarray(p_LP_L)[..., None, :] + self._plate_anchors_L(R_LP) - self.p_LA_L

    def inverse(self, R_LP: np.ndarray, p_LP_L: np.ndarray) -> np.ndarray:
        """Strut lengths ℓ [m], (..., 6), for the plate pose X_LP."""
        s = self.strut_vectors(R_LP, p_LP_L)
        return np.sqrt(np.sum(s * s, axis=-1))

    def _lengths_and_jacobian(self, R_LP, p_LP_L):
        b_L = self._plate_anchors_L(R_LP)
        s = np.asarray(p_LP_L)[..., None, :] + b_L - self.p_LA_L
        ell = np.sqrt(np.sum(s * s, axis=-1))
        J = np.empty(ell.shape + (6,))
        n = J[..., :3]
        np.divide(s, ell[..., None], out=n)
        J[..., 3:] = _cross(b_L, n)
        return ell, J

    def jacobian(self, R_LP: np.ndarray, p_LP_L: np.ndarray) -> np.ndarray:
        """J [m/m, m/rad], (..., 6, 6): ℓ̇ = J·[v; ω], the plate's twist in L."""
        return self._lengths_and_jacobian(R_LP, p_LP_L)[1]

    def level_lengths(self, depth: np.ndarray) -> np.ndarray:
        """Strut lengths [m], (..., 6), of a level plate ``depth`` [m] below the hip: √(r_j² + depth²)
        with r_j the horizontal anchor offset (the inverse kinematics' level-plate case, no matrices)."""
        return np.sqrt(self.offset2 + np.asarray(depth, float)[..., None] ** 2)

    def check_workspace(self, R_LP: np.ndarray, p_LP_L: np.ndarray, legs: tuple[str, ...] | None = None) -> np.ndarray:
        """Strut lengths of a commanded pose, or `WorkspaceError` naming the strut outside the stroke."""
        lengths = self.inverse(R_LP, p_LP_L)
        lo, hi = self.stroke
        bad = np.argwhere((lengths < lo) | (lengths > hi))
        if bad.size:
            idx = tuple(int(i) for i in bad[0])
            where = (f"leg {legs[idx[0]]} " if legs is not None and len(idx) == 2 else "") + f"strut {idx[-1]}"
            raise WorkspaceError(
                f"{where}: commanded length = {lengths[idx]:.4f} m is outside the stroke "
                f"[{lo}, {hi}] m (plate at p_LP_L = "
                f"{np.round(np.asarray(p_LP_L)[idx[:-1]], 4).tolist()} m) [m]"
            )
        return lengths

    # -- forward kinematics ---------------------------------------------------------------
    def forward(
        self, lengths: np.ndarray, R_LP: np.ndarray, p_LP_L: np.ndarray, tol: float = 1e-7, max_iter: int = 20
    ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
        """Plate pose from strut lengths [m] by Newton's method from a guess (warm start).

        Each iteration solves J·Δ = ℓ − ℓ(X) and updates p += Δv, R = exp([Δω]×)·R.
        It stops when max|ℓ − ℓ(X)| ≤ ``tol`` [m], or after a step with max|Δ| ≤ ``tol``
        (Newton's error after such a step is O(|Δ|²), far below tol: warm-started at
        1 kHz this is the usual single iteration).  Returns (R_LP, p_LP_L, iterations,
        J) with J the Jacobian of the last iteration; raises `KinematicsError`
        after ``max_iter`` iterations, or at a singular Jacobian.
        """
        lengths = np.asarray(lengths, float)
        R, p = np.array(R_LP, float), np.array(p_LP_L, float)
        err = math.inf
        for it in range(max_iter + 1):
            ell, J = self._lengths_and_jacobian(R, p)
            resid = lengths - ell
            err = float(np.max(np.abs(resid)))
            if err <= tol:
                return R, p, it, J
            if it == max_iter or not math.isfinite(err):
                break
            try:
                step = np.linalg.solve(J, resid[..., None])[..., 0]
            except np.linalg.LinAlgError:
                raise KinematicsError(
                    f"forward kinematics: singular Jacobian at strut lengths {np.round(lengths, 4).tolist()} m"
                ) from None
            p = p + step[..., :3]
            R = _rotate_small(step[..., 3:], R)
            if float(np.max(np.abs(step))) <= tol:
                return R, p, it + 1, J
        raise KinematicsError(
            f"forward kinematics did not converge in {max_iter} iterations: residual "
            f"{err:.3g} m > tol {tol:g} m at strut lengths {np.round(lengths, 4).tolist()} m"
        )

    def twist(self, J: np.ndarray, rates: np.ndarray) -> np.ndarray:
        """The plate's twist (v; ω) [m/s, rad/s], (..., 6), from strut rates ℓ̇ [m/s] and the Jacobian J."""
        return np.linalg.solve(J, np.asarray(rates, float)[..., None])[..., 0]
