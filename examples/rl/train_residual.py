"""Train a residual policy on top of `recommended` with stable-baselines3's PPO, on vtfic's native vector
environment, export it as ONNX and compare it with `recommended` (docs/gym.md).

    pip install -e '.[rl]'            # stable-baselines3 and PyTorch (large); the environments need only [gym]
    python examples/rl/train_residual.py --out runs/rl
    vtfic leaderboard --fast --controller runs/rl/policy.onnx --out runs/rl/leaderboard

The policy acts every 10 control periods (100 Hz) on per-leg target offsets, scaled from [-1, 1] to the
environment's offset box (±60 N); episodes are the paper's single slope and a class-C road at speeds drawn from
0.5–2 m/s.  It writes ``policy.onnx`` (stamped with the environment's options, so
``--controller runs/rl/policy.onnx`` rebuilds the same observation) and ``result.json``: the mean dev_f of
the policy and of `recommended` on each training scenario at 1 and 2 m/s, run as controllers by vtfic.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv

from vtfic.gym import VtficVectorEnv
from vtfic.gym.policy import export_mlp
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import scenario

SCENARIOS = ["single-slope", "iso8608-road"]   # (the multi-slope's F^d differs: a batch shares one controller)
OPTIONS = {"base": "recommended", "periods_per_step": 10, "max_offset": 60.0,
           "randomize": {"scenario": SCENARIOS, "speed": [0.5, 2.0]}}


class NativeVec(VecEnv):
    """vtfic's vector environment as a stable-baselines3 VecEnv (its SAME_STEP autoreset), with actions in
    [-1, 1] scaled to the offset box."""

    def __init__(self, env: VtficVectorEnv):
        self.env = env
        box = env.single_action_space
        self.scale = float(box.high[0])
        super().__init__(env.num_envs, env.single_observation_space, spaces.Box(-1.0, 1.0, box.shape, np.float32))
        self._seed = 0
        self._actions = np.zeros((env.num_envs,) + box.shape, np.float32)

    def reset(self):
        obs, _ = self.env.reset(seed=self._seed)
        return obs

    def step_async(self, actions):
        self._actions = np.clip(actions, -1.0, 1.0) * self.scale

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        done = terminated | truncated
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), done, infos

    def close(self):
        self.env.close()

    def seed(self, seed=None):
        self._seed = int(seed or 0)
        return [self._seed + i for i in range(self.num_envs)]

    def get_attr(self, name, indices=None):
        return [getattr(self.env, name)] * len(self._indices(indices))

    def set_attr(self, name, value, indices=None):
        setattr(self.env, name, value)

    def env_method(self, name, *args, indices=None, **kwargs):
        return [getattr(self.env, name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        return range(self.num_envs) if indices is None else ([indices] if isinstance(indices, int) else indices)


def export(model: PPO, scale: float, env: VtficVectorEnv, path: Path) -> None:
    """The deterministic action (policy_net, then action_net) as an ONNX multilayer perceptron."""
    linears = [m for m in model.policy.mlp_extractor.policy_net if hasattr(m, "weight")]
    linears.append(model.policy.action_net)
    layers = [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in linears]
    export_mlp(path, layers, env.cfg, activation="tanh", scale=scale)


def compare(policy: Path) -> dict:
    """Mean dev_f [N] of the policy and of recommended on each training scenario at 1 and 2 m/s."""
    out = {}
    for name in SCENARIOS:
        for speed in (1.0, 2.0):
            sc = scenario(name).replace({"speed": speed, "control.preset": "recommended"})
            mine = run_scenario(sc.replace({"control.preset": str(policy)})).metrics.summary.dev_f_mean_N
            base = run_scenario(sc).metrics.summary.dev_f_mean_N
            out[f"{name}@{speed:g}"] = {"policy": mine, "recommended": base, "ratio": mine / base}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--timesteps", type=int, default=2_000_000)
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    env = VtficVectorEnv(args.envs, autoreset_mode="SameStep", **OPTIONS)
    vec = NativeVec(env)
    vec.seed(args.seed)
    # a small residual (±60 N) explored narrowly at first: recommended is already good
    model = PPO("MlpPolicy", vec, n_steps=256, batch_size=2048, learning_rate=3e-4, gamma=0.98, seed=args.seed,
                policy_kwargs={"log_std_init": -1.0}, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    train_s = time.perf_counter() - t0
    policy = args.out / "policy.onnx"
    export(model, vec.scale, env, policy)
    result = {"timesteps": args.timesteps, "envs": args.envs, "train_s": train_s, "options": OPTIONS,
              "dev_f_mean_N": compare(policy)}
    ratios = [v["ratio"] for v in result["dev_f_mean_N"].values()]
    result["beats_recommended_everywhere"] = all(r < 1.0 for r in ratios)
    (args.out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
