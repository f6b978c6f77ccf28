"""The environments' costs, for ``vtfic bench`` (key ``gym``; the goals in ``docs/gym.md``).

Every figure is a median over ``repeats`` measurements in one process, side by side with its reference
where it has one; the actions are fresh arrays from Python at every step, as a policy's are.
"""

from __future__ import annotations

import importlib.util
import statistics
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..sim.api import run_scenario
from .env import VtficEnv, VtficVectorEnv
from .policy import export_linear


def _median(fn, repeats: int) -> float:
    fn()  # untimed: compiles or loads what it needs
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def single_step_us(repeats: int, steps: int = 2000, plant: str = "hexapod") -> float:
    """One `VtficEnv` step from Python [µs] (the reduced robot, a residual over recommended)."""
    env = VtficEnv(plant=plant)
    # the action space is a Box (Layout.action_space): its shape is a tuple
    actions = [np.zeros(cast(tuple[int, ...], env.action_space.shape), np.float32) for _ in range(steps)]
    walls = []
    for _ in range(repeats + 1):  # the first: compiles or loads the kernels
        env.reset(seed=0)
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        walls.append(time.perf_counter() - t0)
    env.close()
    return statistics.median(walls[1:]) / steps * 1e6


def vector_steps_per_s(robots: int, repeats: int, steps: int = 100, threads: int | None = None) -> dict:
    """Env-steps/s of `VtficVectorEnv` over ``robots`` reduced six-leg robots (no episode ends inside
    the timed steps), and the cost of starting a robot's episode (its scenario built, plant and controller
    reset) [ms]."""
    env = VtficVectorEnv(robots, threads=threads)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-50, 50, (robots, 6)).astype(np.float32) for _ in range(steps)]
    env.reset(seed=1)  # untimed: compiles or loads the kernels
    t0 = time.perf_counter()
    env.reset(seed=0)
    reset_ms = (time.perf_counter() - t0) / robots * 1e3

    def run():
        for a in actions:
            env.step(a)

    wall = _median(run, repeats)  # 2.42 s episodes: 100·(repeats + 1) steps end none of them
    env.close()
    return {
        "robots": robots,
        "threads": env.threads,
        "env_steps_per_s": robots * steps / wall,
        "reset_ms_per_robot": reset_ms,
    }


def mujoco_step_ratio(repeats: int) -> dict | None:
    """The MuJoCo env's time per step against a plain MuJoCo closed-loop run's time per period (the same
    scenario and preset), both in this process."""
    if importlib.util.find_spec("mujoco") is None:
        return None
    env = VtficEnv(plant="mujoco", set={"run.x_end": 0.5})
    env.reset(seed=0)
    assert env.built is not None  # reset just above built it
    sc = env.built.scenario
    periods = env.total
    zero = np.zeros(6, np.float32)

    def episode():
        env.reset(seed=0)
        for _ in range(periods):
            env.step(zero)

    env_s = _median(episode, repeats)
    run_s = _median(lambda: run_scenario(sc), repeats)
    return {
        "periods": periods,
        "env_step_us": env_s / periods * 1e6,
        "run_period_us": run_s / periods * 1e6,
        "ratio": env_s / run_s,
    }


def onnx_policy_cost(repeats: int) -> dict:
    """A linear residual policy exported as ONNX and run as a controller: onnxruntime's inference per period
    [µs] and the whole controller's cost per period against ``recommended``'s, on the reduced robot."""
    import onnxruntime

    env = VtficEnv()
    # the default options' observation space is a Box (not privileged): its shape is a tuple
    size = cast(tuple[int, ...], env.observation_space.shape)[0]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "policy.onnx"
        export_linear(path, np.zeros((6, size)), np.zeros(6), env.cfg)
        session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        x = np.zeros((1, size), np.float32)
        inference = _median(lambda: [session.run(None, {"obs": x}) for _ in range(1000)], repeats) / 1000 * 1e6
        env.reset(seed=0)
        assert env.built is not None  # reset just above built it
        sc = env.built.scenario
        periods = env.total
        policy = _median(lambda: run_scenario(sc.replace({"control.preset": str(path)})), repeats)
        preset = _median(lambda: run_scenario(sc), repeats)
    return {
        "inference_us": inference,
        "controller_period_us": policy / periods * 1e6,
        "recommended_period_us": preset / periods * 1e6,
    }


def figures(repeats: int, quick: bool) -> dict:
    """Every figure of the ``gym`` bench key: one env step from Python per plant [µs], the vector env's env-steps/s
    over 256 robots (and 1024, and 1024 on one thread, unless ``quick``), the ONNX policy's cost and the MuJoCo ratio
    (None without MuJoCo); Gymnasium's warnings silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Gymnasium's advice on unbounded boxes
        out: dict[str, Any] = {
            "single_step_us": {"hexapod": single_step_us(repeats), "leg": single_step_us(repeats, plant="leg")},
            "vector": [vector_steps_per_s(n, repeats) for n in ((256,) if quick else (256, 1024))],
            "onnx_policy": onnx_policy_cost(max(1, min(repeats, 3))),
        }
        if not quick:
            out["vector_one_thread"] = vector_steps_per_s(1024, repeats, threads=1)
        out["mujoco"] = mujoco_step_ratio(max(1, min(repeats, 3)))
    return out


def table(g: dict) -> list[str]:
    """The figures of `figures` as lines of the bench's text report."""
    lines = [
        "",
        "Gymnasium environments (vtfic.gym)",
        "  one env step from Python: " + ", ".join(f"{k} {v:.1f} µs" for k, v in g["single_step_us"].items()),
    ]
    for v in g["vector"] + ([g["vector_one_thread"]] if "vector_one_thread" in g else []):
        lines.append(
            f"  vector env, {v['robots']} reduced six-leg robots, {v['threads']} threads: "
            f"{v['env_steps_per_s']:.3g} env-steps/s; a robot's episode start "
            f"{v['reset_ms_per_robot']:.2f} ms"
        )
    o = g["onnx_policy"]
    lines.append(
        f"  ONNX policy as a controller: inference {o['inference_us']:.1f} µs a period; whole controller "
        f"{o['controller_period_us']:.1f} µs a period against recommended's "
        f"{o['recommended_period_us']:.1f} µs"
    )
    m = g.get("mujoco")
    if m:
        lines.append(
            f"  MuJoCo env step {m['env_step_us']:.0f} µs against a plain closed-loop run's "
            f"{m['run_period_us']:.0f} µs a period ({m['ratio']:.2f}×)"
        )
    return lines
