"""Stewart-leg kinematics (numpy only: runs without the MuJoCo extra)."""


import numpy as np
import pytest

from vtfic.kinematics import (KinematicsError, StewartGeometry, StewartKinematics, WorkspaceError,
                              rotation_from_vector)

KIN = StewartKinematics()
GEO = KIN.geometry


def _random_poses(rng, n):
    w = rng.uniform(-0.08, 0.08, (n, 3))
    p = np.column_stack([rng.uniform(-0.03, 0.03, (n, 2)), -rng.uniform(0.58, 0.85, n)])
    return rotation_from_vector(w), p


# -- kinematics (numpy only) --------------------------------------------------------------
def test_rotation_from_vector_matches_scipy():
    from scipy.spatial.transform import Rotation
    w = np.random.default_rng(0).normal(size=(20, 3))
    np.testing.assert_allclose(rotation_from_vector(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rotation_from_vector(np.zeros(3)), np.eye(3))


def test_forward_inverts_inverse_from_a_cold_start():
    R, p = _random_poses(np.random.default_rng(1), 50)
    lengths = KIN.inverse(R, p)
    R0, p0 = GEO.level_pose(np.full(50, GEO.nominal_depth))
    Rf, pf, it, _ = KIN.forward(lengths, R0, p0, tol=1e-12)
    np.testing.assert_allclose(pf, p, atol=1e-10)
    np.testing.assert_allclose(Rf, R, atol=1e-9)
    assert it <= 8
    np.testing.assert_allclose(Rf @ np.swapaxes(Rf, -1, -2), np.broadcast_to(np.eye(3), Rf.shape), atol=1e-12)


def test_warm_started_forward_takes_one_iteration():
    R, p = GEO.level_pose(0.7)
    lengths = KIN.inverse(R, p + [0.0, 0.0, 0.001])      # 1 mm move in a 1 ms period at 1 m/s
    _, pf, it, _ = KIN.forward(lengths, R, p)
    assert it <= 2 and pf[2] == pytest.approx(-0.699, abs=1e-7)


def test_forward_fails_clearly_when_it_cannot_converge():
    R, p = GEO.level_pose(0.7)
    with pytest.raises(KinematicsError, match="did not converge in 1 iterations"):
        KIN.forward(KIN.inverse(R, p) + 0.05, R, p, tol=1e-12, max_iter=1)


def test_jacobian_matches_finite_differences():
    R, p = _random_poses(np.random.default_rng(2), 1)
    R, p = R[0], p[0]
    J = KIN.jacobian(R, p)
    h = 1e-7
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        Rp, pp = rotation_from_vector(d[3:]) @ R, p + d[:3]
        Rm, pm = rotation_from_vector(-d[3:]) @ R, p - d[:3]
        fd = (KIN.inverse(Rp, pp) - KIN.inverse(Rm, pm)) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, atol=1e-7)


def test_stroke_limits_reject_a_pose_with_the_strut_length_and_range():
    lo, hi = GEO.level_depth_range()
    R, p = GEO.level_pose(np.array([0.7, hi + 0.01]))
    with pytest.raises(WorkspaceError, match=r"leg RM strut 0: commanded length = 0\.9\d+ m is outside the stroke "
                                             r"\[0\.52, 0\.94\] m"):
        KIN.check_workspace(R, p, legs=("LF", "RM"))
    ok = KIN.check_workspace(*GEO.level_pose(np.array([lo + 1e-6, hi - 1e-6])))
    assert ok.min() >= GEO.stroke[0] and ok.max() <= GEO.stroke[1]


def test_geometry_rejects_a_stroke_the_anchors_cannot_reach():
    from vtfic.validation import ConfigError
    with pytest.raises(ConfigError, match="shorter than the anchors' horizontal offset"):
        StewartGeometry(stroke=(0.1, 0.9)).level_depth_range()
