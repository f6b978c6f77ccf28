"""The MuJoCo plant's compiled arithmetic equals its numpy path: forward kinematics and twist (no MuJoCo
needed), the quaternion, whole measurements, and a closed-loop run."""

import importlib.util

import numpy as np
import pytest

from vtfic.kinematics import StewartKinematics, rotation_from_vector
from vtfic.mujoco import compiled as mc

KIN = StewartKinematics()
HAS_MUJOCO = importlib.util.find_spec("mujoco") is not None
only_with_mujoco = pytest.mark.skipif(not HAS_MUJOCO, reason="MuJoCo is not installed (pip install 'vtfic[mujoco]')")


def _compiled_forward(lengths, rates, R0, p0):
    R, p, J, tz = R0.copy(), p0.copy(), np.empty((6, 6, 6)), np.empty(6)
    it = mc.forward_legs(lengths, rates, R, p, KIN.p_LA_L, KIN.p_PB_P, 1e-7, 20, J, tz)
    return R, p, it, J, tz


@pytest.mark.parametrize("tilt", [0.002, 0.02, 0.1])   # 0.1 rad takes the Rodrigues branch
def test_forward_kinematics_and_twist_equal_the_numpy_path(tilt):
    rng = np.random.default_rng(int(tilt * 1000))
    R0, p0 = KIN.geometry.level_pose(np.full(6, 0.7))
    R_true = rotation_from_vector(rng.normal(scale=tilt, size=(6, 3))) @ R0
    p_true = p0 + rng.normal(scale=0.01, size=(6, 3))
    lengths = KIN.inverse(R_true, p_true)
    rates = rng.normal(scale=0.1, size=(6, 6))
    R, p, it, J = KIN.forward(lengths, R0, p0)
    Rc, pc, itc, Jc, tz = _compiled_forward(lengths, rates, R0, p0)
    assert itc == it >= 1
    np.testing.assert_allclose(Rc, R, rtol=0, atol=1e-13)
    np.testing.assert_allclose(pc, p, rtol=0, atol=1e-13)
    np.testing.assert_allclose(Jc, J, rtol=0, atol=1e-13)
    np.testing.assert_allclose(tz, KIN.twist(J, rates)[:, 2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pc, p_true, atol=1e-6)   # and it found the pose


def test_unreachable_lengths_are_reported_not_returned():
    R0, p0 = KIN.geometry.level_pose(np.full(6, 0.7))
    lengths = np.full((6, 6), 0.7)
    lengths[2, 3] = 5.0   # no pose has one strut 5 m long beside five of 0.7 m
    assert _compiled_forward(lengths, np.zeros((6, 6)), R0, p0)[2] < 0
    lengths[2, 3] = np.nan
    assert _compiled_forward(lengths, np.zeros((6, 6)), R0, p0)[2] == mc.NOT_CONVERGED


@pytest.mark.parametrize("q", [[1.0, 0.0, 0.0, 0.0], [0.9, 0.1, -0.3, 0.2], [0.0, 0.0, 0.0, 1.0]])
@pytest.mark.mujoco
@only_with_mujoco
def test_quaternion_to_matrix_is_mujocos(q):
    from vtfic.mujoco.engine import mujoco
    q = np.asarray(q) / np.linalg.norm(q)
    ref = np.zeros(9)
    mujoco.mju_quat2Mat(ref, q)
    out = np.empty((3, 3))
    mc.quat_to_matrix(q, out)
    np.testing.assert_allclose(out.ravel(), ref, rtol=0, atol=1e-15)


def _plant_pair(legs):
    from vtfic.sim.scenario import PLANTS, resolve, scenario
    sc = scenario("single-slope").replace({"plant.kind": "mujoco", "plant.mujoco.legs": legs})
    fast, ref = (PLANTS["mujoco"](resolve(sc, backend)) for backend in ("numba", "numpy"))
    assert fast.compiled and not ref.compiled
    return fast, ref


def _assert_measurements_close(a, b):
    for name in ("force", "foot_height", "foot_velocity", "terrain_slope"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-9, err_msg=name)
    for name in ("speed", "time", "body_height", "pitch", "roll", "pitch_rate", "roll_rate"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-9, abs=1e-12), name


@pytest.mark.parametrize("legs", ["closed", "tendon"])
@pytest.mark.mujoco
@only_with_mujoco
def test_compiled_measurements_equal_the_numpy_plants(legs):
    from vtfic.control import Command
    fast, ref = _plant_pair(legs)
    _assert_measurements_close(fast.reset(), ref.reset())
    rng = np.random.default_rng(3)
    for k in range(150):   # the same commands to both: MuJoCo's state is the same, only the arithmetic differs
        v = rng.normal(scale=0.05, size=6)
        cmd = Command(velocity=v, position=np.zeros(6), acceleration=np.zeros(6))
        _assert_measurements_close(fast.step(cmd, 1e-3), ref.step(cmd, 1e-3))
    for key in ("terrain_height", "foot_x", "foot_height"):
        np.testing.assert_allclose(fast.signals()[key], ref.signals()[key], rtol=1e-9, atol=1e-9)
