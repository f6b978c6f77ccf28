"""vtfic.gym: the environments follow Gymnasium's API, run what `vtfic run` runs, and keep the safety layer
between the action and the legs."""

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.vector import SyncVectorEnv  # noqa: E402

import vtfic.gym  # noqa: E402  (registers the environments)
from vtfic.sim.api import run_scenario  # noqa: E402
from vtfic.sim.scenario import scenario  # noqa: E402
from vtfic.validation import ConfigError  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")   # Gymnasium's advice on unbounded boxes
SHORT = {"run.x_end": 0.25}
ROOT = Path(__file__).resolve().parents[1]   # 0.25 s episodes at 1 m/s: autoresets within a few hundred steps


def _episode(env, action, seed=0):
    obs, info = env.reset(seed=seed)
    while True:
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return obs, info, terminated


@pytest.mark.parametrize("env_id,options", [
    ("vtfic/Hexapod-v0", {}),
    ("vtfic/Hexapod-v0", {"action": "impedance"}),
    ("vtfic/Hexapod-v0", {"action": "velocity", "diagnostics": True}),
    ("vtfic/Hexapod-v0", {"privileged": True, "periods_per_step": 5}),
    ("vtfic/Leg-v0", {}),
])
def test_check_env_passes(env_id, options):
    env = gymnasium.make(env_id, **options).unwrapped
    check_env(env, skip_render_check=True)
    assert env.observation_space.contains(env.reset(seed=1)[0])


@pytest.mark.parametrize("plant,name", [("hexapod", "single-slope"), ("leg", "single-slope"),
                                        ("hexapod", "force-step")])
def test_zero_residual_over_recommended_reproduces_vtfic_run_exactly(plant, name):
    env = gymnasium.make("vtfic/Hexapod-v0" if plant == "hexapod" else "vtfic/Leg-v0", record=True,
                         scenario=name).unwrapped
    _, info, terminated = _episode(env, np.zeros(env.action_space.shape, np.float32), seed=3)
    assert not terminated
    run = run_scenario(env.built.scenario)
    assert info["metrics"] == run.metrics
    assert env.built.scenario.control.preset == "recommended"


def test_a_residual_changes_the_run():
    """The equality above is not vacuous: a constant offset on one leg changes the metrics."""
    env = gymnasium.make("vtfic/Hexapod-v0", record=True).unwrapped
    _, info, _ = _episode(env, np.array([0, 0, 0, 0, 50, 0], np.float32), seed=3)
    run = run_scenario(env.built.scenario)
    assert info["metrics"].dev_f != run.metrics.dev_f


def test_n_single_envs_equal_the_vector_env():
    options = dict(set=SHORT, randomize={"speed": [0.6, 1.4], "plant.k_e": [3000.0, 8000.0],
                                         "scenario": ["single-slope", "flat"]})
    n = 3
    vec = gymnasium.make_vec("vtfic/Hexapod-v0", num_envs=n, vectorization_mode="vector_entry_point", **options)
    sync = SyncVectorEnv([lambda: gymnasium.make("vtfic/Hexapod-v0", **options) for _ in range(n)])
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    o1, _ = vec.reset(seed=7)
    o2, _ = sync.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    ends = np.zeros(n, int)
    for _ in range(700):
        a = rng.uniform(-100, 100, (n, 6)).astype(np.float32)
        s1, s2 = vec.step(a), sync.step(a)
        for x, y in zip(s1[:4], s2[:4]):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(s1[4]["modes"], s2[4]["modes"])
        ends += s1[3]
    assert np.all(ends >= 1)   # every robot's episode ended and restarted at least once


def test_seeding_is_reproducible_and_draws_differ():
    env = gymnasium.make("vtfic/Hexapod-v0", randomize={"speed": [0.5, 2.0]}).unwrapped
    env.reset(seed=11)
    first = env.built.scenario.speed
    obs_a = [env.step(np.full(6, 20.0, np.float32))[0] for _ in range(50)]
    env.reset(seed=11)
    assert env.built.scenario.speed == first
    obs_b = [env.step(np.full(6, 20.0, np.float32))[0] for _ in range(50)]
    np.testing.assert_array_equal(obs_a, obs_b)
    speeds = {(env.reset(seed=s), env.built.scenario.speed)[1] for s in range(5)}
    assert len(speeds) == 5 and all(0.5 <= v <= 2.0 for v in speeds)
    env.reset(seed=1, options={"set": {"speed": 1.25}})
    assert env.built.scenario.speed == 1.25


def test_a_nan_action_hands_its_leg_to_ic_and_never_reaches_the_legs():
    env = gymnasium.make("vtfic/Hexapod-v0").unwrapped
    env.reset(seed=0)
    action = np.zeros(6, np.float32)
    action[4] = np.nan
    obs, reward, terminated, truncated, info = env.step(action)
    assert info["modes"][4] == 1 and np.all(info["modes"][[0, 1, 2, 3, 5]] == 0)
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    assert np.all(np.isfinite(env.engine.out[0]))


def test_velocity_actions_stay_within_the_guards_limits():
    env = gymnasium.make("vtfic/Hexapod-v0", action="velocity").unwrapped
    env.reset(seed=0)
    limit = env.built.resolved.params.impedance.velocity_limit
    accel = env.built.resolved.params.safety.acceleration_limit
    period = env.built.resolved.params.period
    assert env.action_space.high[0] == np.float32(limit)
    previous = np.zeros(6)
    info = {}
    for k in range(40):   # a policy that slams between the box's ends (and beyond it)
        _, _, terminated, _, info = env.step(np.full(6, 50.0 if k % 2 else -50.0, np.float32))
        v = env.engine.out[0][0].copy()
        assert np.all(np.abs(v) <= limit + 1e-12)
        assert np.all(np.abs(v - previous) <= accel * period * (1 + 1e-9))
        previous = v
        if terminated:
            break
    assert info["guard_trips"][2] > 0   # the acceleration limit acted, and info says so


def test_the_body_tipping_past_its_limit_terminates():
    env = gymnasium.make("vtfic/Hexapod-v0", action="velocity", tip_limit_deg=0.2).unwrapped
    env.reset(seed=0)
    push = np.array([0.2, 0.2, 0.2, -0.2, -0.2, -0.2], np.float32)   # left legs extend, right retract: roll
    for _ in range(2000):
        obs, reward, terminated, truncated, info = env.step(push)
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert abs(env.engine.body[0, 2]) > np.radians(0.2) and np.all(info["modes"] < 4)   # tipped, not stopped


@pytest.mark.parametrize("options,message", [
    ({"action": "torque"}, "action = 'torque'"),
    ({"base": "nope"}, "base = 'nope'"),
    ({"periods_per_step": 0}, "periods_per_step = 0"),
    ({"max_offset": -1.0}, "max_offset = -1.0"),
    ({"set": {"speed": -3}}, "speed"),
    ({"randomize": {"speed": [2.0, 1.0]}}, "randomize.speed"),
    ({"colour": "red"}, "colour"),
])
def test_bad_options_are_one_line_naming_the_field(options, message):
    with pytest.raises(ConfigError) as exc:
        gymnasium.make("vtfic/Hexapod-v0", **options).unwrapped.reset(seed=0)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_the_vector_env_refuses_what_it_cannot_batch():
    with pytest.raises(ConfigError, match="SyncVectorEnv"):
        vtfic.gym.VtficVectorEnv(2, plant="hexapod", set={"faults": [{"kind": "force-dropout", "leg": "RM",
                                                                      "start": 0.1, "end": 0.2}]})


def test_privileged_view_is_the_true_terrain_ahead():
    env = gymnasium.make("vtfic/Hexapod-v0", privileged=True, ahead=(0.0, 0.3, 0.9)).unwrapped
    obs, _ = env.reset(seed=0)
    terrain = env.built.resolved.terrain
    rm = 4
    from vtfic.interfaces import track_y
    y = track_y("RM")
    at_reset = obs["privileged"][:18].reshape(6, 3)
    expected = (terrain.height(np.array([0.9]), y)[0] - terrain.height(np.array([0.0]), y)[0]) / 0.1
    assert at_reset[rm, 2] == pytest.approx(expected, abs=1e-5) and at_reset[rm, 2] > 0.2   # seen from the start
    for _ in range(450):
        obs, *_ = env.step(np.zeros(6, np.float32))
    view = obs["privileged"][:18].reshape(6, 3)
    assert view[rm, 0] == pytest.approx(0.0, abs=1e-6)
    foot_x = env.engine.sc[0, 2] + env.engine.px[rm]
    expected = (terrain.height(np.array([foot_x + 0.3]), y)[0] - terrain.height(np.array([foot_x]), y)[0]) / 0.1
    assert view[rm, 1] == pytest.approx(expected, abs=1e-5)
    assert view[rm, 1] > 0.1   # 0.3 m ahead of RM lies the slope: the view sees it coming


@pytest.mark.mujoco
@pytest.mark.slow
def test_mujoco_env_passes_check_env_and_reproduces_vtfic_run():
    pytest.importorskip("mujoco")
    env = gymnasium.make("vtfic/Hexapod-v0", plant="mujoco", record=True, set={"run.x_end": 0.6}).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    _, info, _ = _episode(env, np.zeros(6, np.float32), seed=2)
    assert info["metrics"] == run_scenario(env.built.scenario).metrics


# -- a policy as a controller ---------------------------------------------------------------------------------------
def _linear_policy(path, env, seed=0, gain=2000.0):
    """A random linear policy of the env's observation (small enough to keep the robot upright)."""
    from vtfic.gym.policy import export_linear
    rng = np.random.default_rng(seed)
    size = env.observation_space.shape[0]
    n = env.action_space.shape[0]
    export_linear(path, rng.normal(0, gain / size, (n, size)), rng.normal(0, 5.0, n), env.cfg)
    import onnxruntime
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return lambda obs: session.run(None, {"obs": obs.reshape(1, -1)})[0][0]


@pytest.mark.parametrize("action,every", [("target", 1), ("velocity", 1), ("target", 7)])
def test_an_onnx_policy_runs_as_a_controller_exactly_as_in_its_env(tmp_path, action, every):
    """Also when the policy acts every 7 control periods: the controller holds its action between."""
    env = gymnasium.make("vtfic/Hexapod-v0", action=action, record=True, periods_per_step=every).unwrapped
    policy = _linear_policy(tmp_path / "policy.onnx", env, gain=2000.0 if action == "target" else 2.0)
    obs, _ = env.reset(seed=4)
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    assert not terminated
    run = run_scenario(env.built.scenario.replace({"control.preset": str(tmp_path / "policy.onnx")}))
    assert info["metrics"] == run.metrics
    base = run_scenario(env.built.scenario)
    assert run.metrics.dev_f != base.metrics.dev_f   # the policy acted


def test_a_policy_file_is_refused_with_one_line_when_it_cannot_run(tmp_path):
    from vtfic.control import api
    from vtfic.gym.policy import export_linear
    env = gymnasium.make("vtfic/Hexapod-v0", privileged=True).unwrapped
    size = env.observation_space["policy"].shape[0]
    export_linear(tmp_path / "teacher.onnx", np.zeros((6, size)), np.zeros(6), env.cfg)
    with pytest.raises(ConfigError, match="privileged view") as exc:
        api.find(str(tmp_path / "teacher.onnx"))
    assert "\n" not in str(exc.value)
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ConfigError, match="not an ONNX model"):
        api.find(str(tmp_path / "junk.onnx"))
    with pytest.raises(ConfigError, match="no such file"):
        api.find(str(tmp_path / "absent.onnx"))


def test_vtfic_run_and_list_take_a_policy_file(tmp_path):
    from click.testing import CliRunner

    from vtfic.cli import main
    env = gymnasium.make("vtfic/Hexapod-v0").unwrapped
    _linear_policy(tmp_path / "mine.onnx", env)
    r = CliRunner().invoke(main, ["run", "flat", "--set", "run.duration=0.2", "--set", "run.x_end=null",
                                  "--controller", str(tmp_path / "mine.onnx"), "--out", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["list"])
    assert "onnx-residual" in r.output and "onnx-velocity" in r.output
    # under python -OO (no docstrings) too: the policy's class was once built from its base's docstring.  Its
    # kernels run uncompiled there (NUMBA_DISABLE_JIT): numba keys its cache by the bytecode, which -OO changes,
    # so a compiling -OO process compiled 32 kernels afresh, about 70 s of a fresh clone's quick suite
    cmd = [sys.executable, "-OO", "-m", "vtfic.cli", "run", "flat", "--set", "run.duration=0.2", "--set",
           "run.x_end=null", "--controller", str(tmp_path / "mine.onnx"), "--out", str(tmp_path / "oo"), "--quiet"]
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "NUMBA_DISABLE_JIT": "1"})
    assert done.returncode == 0, done.stderr[-2000:]


def test_same_step_autoreset_equals_sync_vector_envs_same_step():
    from gymnasium.vector import AutoresetMode
    options = dict(set=SHORT, randomize={"speed": [0.8, 1.6]})
    vec = vtfic.gym.VtficVectorEnv(3, autoreset_mode="SameStep", **options)
    sync = SyncVectorEnv([lambda: gymnasium.make("vtfic/Hexapod-v0", **options) for _ in range(3)],
                         autoreset_mode=AutoresetMode.SAME_STEP)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    np.testing.assert_array_equal(vec.reset(seed=3)[0], sync.reset(seed=3)[0])
    rng = np.random.default_rng(2)
    ended = 0
    for _ in range(500):
        a = rng.uniform(-60, 60, (3, 6)).astype(np.float32)
        (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = vec.step(a), sync.step(a)
        for x, y in ((o1, o2), (r1, r2), (te1, te2), (tr1, tr2)):
            np.testing.assert_array_equal(x, y)
        if (te1 | tr1).any():
            ended += 1
            rows = te1 | tr1
            np.testing.assert_array_equal(i1["final_obs"][rows], np.stack(i2["final_obs"][rows]))
            np.testing.assert_array_equal(i1["time"][rows], 0.0)   # the info is the new episode's
    assert ended >= 1


def test_a_policy_drives_the_fake_hardware_through_the_same_safety_layer(tmp_path):
    import threading

    from vtfic.hw.lockstep import FakeHardware, run_on_host
    from vtfic.hw.transport import Link, UdpTransport
    env = gymnasium.make("vtfic/Hexapod-v0").unwrapped
    _linear_policy(tmp_path / "policy.onnx", env)
    sc = scenario("single-slope").replace({"plant.kind": "hexapod", "run.x_end": 0.4})
    fake_end = UdpTransport()
    host_end = UdpTransport(peer=fake_end.address)
    assert fake_end.address[0] == "127.0.0.1"
    fake = FakeHardware(sc, Link(fake_end))
    why = []
    server = threading.Thread(target=lambda: why.append(fake.serve(10.0)))
    server.start()
    try:
        run = run_on_host(sc.replace({"control.preset": str(tmp_path / "policy.onnx")}), Link(host_end))
    finally:
        server.join(20)
        fake_end.close()
        host_end.close()
    assert why == ["goodbye"]
    assert run.metrics.controller_failure is None and run.metrics.link["missed_measurements"] == 0
    assert np.all(np.abs(run.result.signals["cmd_velocity"]) <= run.resolved.params.impedance.velocity_limit)


@pytest.mark.parametrize("plant", ["hexapod", "leg"])
def test_threads_share_the_batch_without_changing_it(plant):
    options = dict(set=SHORT, randomize={"speed": [0.6, 1.4]}, plant=plant, diagnostics=True, privileged=True)
    one = vtfic.gym.VtficVectorEnv(5, threads=1, **options)
    two = vtfic.gym.VtficVectorEnv(5, threads=2, **options)
    assert two.threads == 2
    n = 6 if plant == "hexapod" else 1
    for key in ("policy", "privileged"):
        np.testing.assert_array_equal(one.reset(seed=2)[0][key], two.reset(seed=2)[0][key])
    rng = np.random.default_rng(1)
    for _ in range(300):
        a = rng.uniform(-80, 80, (5, n)).astype(np.float32)
        s1, s2 = one.step(a), two.step(a)
        for key in ("policy", "privileged"):
            np.testing.assert_array_equal(s1[0][key], s2[0][key])
        for x, y in zip(s1[1:4], s2[1:4]):
            np.testing.assert_array_equal(x, y)


def test_the_base_presets_impedance_as_action_runs_the_preset_exactly():
    env = gymnasium.make("vtfic/Hexapod-v0", action="impedance", record=True).unwrapped
    nominal = env.layout.nominal
    env.reset(seed=3)
    law = env.built.resolved.params.impedance
    assert nominal.shape == (18,) and nominal[0] == law.M_d and nominal[6] == law.B_d and nominal[12] == law.K_d
    _, info, terminated = _episode(env, nominal, seed=3)
    assert not terminated
    assert info["metrics"] == run_scenario(env.built.scenario).metrics
    softer = nominal.copy()
    softer[6:12] *= 0.5   # half B^d on every leg
    _, info_soft, _ = _episode(env, softer, seed=3)
    assert info_soft["metrics"].dev_f != info["metrics"].dev_f


def test_an_impedance_that_is_none_hands_its_leg_to_ic():
    env = gymnasium.make("vtfic/Hexapod-v0", action="impedance").unwrapped
    env.reset(seed=0)
    action = env.layout.nominal.copy()
    action[4] = np.nan   # RM's M^d
    _, _, _, _, info = env.step(action)
    assert info["modes"][4] == 1 and np.all(info["modes"][[0, 1, 2, 3, 5]] == 0)
    low = env.action_space.low
    assert np.all(low[:6] > 0) and np.all(low[6:12] > 0) and np.all(low[12:] >= 0)


def test_the_shipped_example_policy_runs_as_a_controller(tmp_path):
    from vtfic.gym.policy import load_config
    policy = ROOT / "examples" / "rl" / "policy.onnx"
    assert load_config(policy).periods_per_step == 10
    run = run_scenario(scenario("single-slope").replace({"control.preset": str(policy), "run.x_end": 0.3}))
    assert run.metrics.controller_failure is None and np.isfinite(run.metrics.summary.dev_f_mean_N)


def test_a_faulty_episode_runs_through_the_fault_injector_as_vtfic_run_does():
    faults = [{"kind": "force-noise", "leg": "RM", "start": 0.1, "end": 0.6, "std": 20.0},
              {"kind": "packet-delay", "start": 0.3, "end": 0.4, "delay_ms": 3.0}]
    env = gymnasium.make("vtfic/Hexapod-v0", record=True, set={"faults": faults, "run.x_end": 0.8}).unwrapped
    _, info, _ = _episode(env, np.zeros(6, np.float32), seed=5)
    assert type(env.engine).__name__ == "PlantLoop"
    run = run_scenario(env.built.scenario)
    assert info["metrics"] == run.metrics
    assert run.result.counters["faults_injected"] > 0
