"""vtfic's Gymnasium environments: `VtficEnv` (one robot) and `VtficVectorEnv` (N reduced robots
in one compiled call per step), over the same plants, scenarios and safety layer as ``vtfic run``.

Registered as ``vtfic/Hexapod-v0`` (six legs: ``plant="hexapod"`` or ``"mujoco"``) and ``vtfic/Leg-v0``
(the single leg); the options are `vtfic.gym.config.EnvConfig`'s, the spaces, observation and reward
its module's (``docs/gym.md``).
"""

from __future__ import annotations

import os
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..sim.api import measure_run
from ..sim.runner import period_count
from ..sim.scenario import Built, build
from ..validation import ConfigError, validated
from .config import EnvConfig, Layout, draw_scenario
from .robots import PlantLoop, ReducedBatch, engine_for


def _config(options: dict[str, Any]) -> EnvConfig:
    try:
        return validated(EnvConfig, options)
    except ConfigError as exc:  # one line naming the option, the value and what is allowed
        raise ConfigError(f"vtfic environment: {exc}") from None


class _Common:
    """What the single and the vector environment share: the options, the layout, building an episode."""

    cfg: EnvConfig
    layout: Layout

    def _setup(self, options: dict[str, Any]) -> Built:
        self.cfg = _config(options)
        probe = self._build(np.random.default_rng(0), None)
        r = probe.resolved
        self.layout = Layout(
            self.cfg,
            len(probe.plant.leg_names),
            r.params.target_force,
            r.params.impedance.velocity_limit,
            r.params.impedance,
        )
        return probe

    def _build(self, rng: np.random.Generator, fixed: dict | None) -> Built:
        sc = draw_scenario(self.cfg, rng, fixed)
        return build(sc, backend=self.cfg.backend)

    @staticmethod
    def _fixed(options: dict | None) -> dict | None:
        options = dict(options or {})
        fixed = options.pop("set", None)
        if options:
            raise ConfigError(
                f"reset options: {sorted(options)[0]!r} is not an option (allowed: 'set', a dict of "
                "dotted scenario keys)"
            )
        return fixed


class VtficEnv(_Common, gym.Env):
    """One robot (module docstring).  Reduced fault-free robots step compiled; MuJoCo, faults and the numpy
    backend step through the plant in Python (`vtfic.gym.robots.PlantLoop`).

    ``info`` each step: ``time`` [s], ``modes`` (per leg, `vtfic.interfaces.MODE_NAMES`), the guard's
    trips by kind (``guard_trips``: non-finite, velocity, acceleration, stroke), ``mode_changes``,
    ``non_finite_commands`` and ``rejected_samples`` (counts since reset); with ``record=True``, the last
    step's ``metrics`` are ``vtfic run``'s for the episode (its last step then runs only the scenario's
    remaining periods, so that the log is the run's rows)."""

    metadata = {"render_modes": []}

    def __init__(self, **options: Any):
        super().__init__()
        self._setup(options)
        self.observation_space = self.layout.observation_space
        self.action_space = self.layout.action_space
        self.engine: ReducedBatch | PlantLoop | None = None
        self.built: Built | None = None
        self.periods = self.total = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: its scenario drawn and built from Gymnasium's ``np_random`` (seeded by ``seed``) and
        ``options`` (only ``{"set": {dotted key: value}}``), the previous engine closed, the log started with
        ``record=True``.  Returns ``(observation, info)``."""
        super().reset(seed=seed)
        self.built = self._build(self.np_random, self._fixed(options))
        if self.engine is not None:
            self.engine.close()
        self.engine = engine_for([self.built], self.layout)
        if self.cfg.record:
            self.engine.start_log()
        self.periods = 0
        self.total = period_count(self.built.resolved.duration, self.engine.period)
        return self._observe(), self._info()

    def _observe(self):
        obs = self.layout.observation(self.engine)
        return {k: v[0] for k, v in obs.items()} if isinstance(obs, dict) else obs[0]

    def _info(self) -> dict[str, Any]:
        # the engine is there: reset calls this just after making it, step after its None check
        return cast("ReducedBatch | PlantLoop", self.engine).info(0)

    def step(self, action):
        """Run ``periods_per_step`` control periods with ``action`` (per leg, clipped to the action box; with
        ``record=True`` no further than the run's last row) and return ``(observation, reward, terminated, truncated,
        info)``, the reward averaged over the step's periods.  A `RuntimeError` before `reset`."""
        if self.engine is None:
            raise RuntimeError("call reset() before step()")
        engine = self.engine
        periods = self.cfg.periods_per_step
        if self.cfg.record:  # a recorded episode ends with the run's last row, not past it
            periods = max(1, min(periods, self.total - self.periods))
        engine.step(action, periods)
        self.periods += periods
        terminated = bool(engine.done[0])
        truncated = (not terminated) and self.periods >= self.total
        info = self._info()
        if self.cfg.record and (terminated or truncated):
            faults = self.built.faults
            result = self.engine.result(self.built.plant, 0 if faults is None else faults.injected)
            info["metrics"] = measure_run(self.built, result).metrics
        return self._observe(), float(engine.reward[0]), terminated, truncated, info

    def close(self):
        """Close the engine (a plant loop closes its plant: the end-of-run checks and outputs); a second call does
        nothing."""
        if self.engine is not None:
            self.engine.close()
            self.engine = None


class VtficVectorEnv(_Common, VectorEnv):
    """N reduced robots stepping in one compiled call (on ``threads`` threads; default: one per 64 robots, at
    most the machine's cores), each with its own drawn scenario.  Sub-environment i is seeded ``seed + i``
    (SyncVectorEnv's convention), so N `VtficEnv` reset with those seeds run the same robots.

    ``autoreset_mode`` (declared in ``metadata``): ``NEXT_STEP`` (default, as
    `gymnasium.vector.SyncVectorEnv`): the step after an episode's end resets that robot and returns
    its first observation with reward 0; ``SAME_STEP``: the step that ends an episode returns the next
    episode's first observation, the last one in ``info["final_obs"]`` (masked by ``info["_final_obs"]``),
    as stable-baselines3's vector environments expect.

    ``info`` holds the single environment's keys as arrays over the robots."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        threads: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **options: Any,
    ):
        if not isinstance(num_envs, int) or not 1 <= num_envs <= 1_000_000:
            raise ConfigError(f"num_envs = {num_envs!r}: must be an integer within [1, 1000000]")
        modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
        mode = next((m for m in modes if autoreset_mode in (m, m.value, m.name)), None)
        if mode is None:
            raise ConfigError(
                f"autoreset_mode = {autoreset_mode!r}: must be one of {', '.join(m.value for m in modes)}"
            )
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        probe = self._setup(options)
        if self.cfg.record:
            raise ConfigError("record = True: a vector environment does not log episodes; use VtficEnv")
        if not probe.compiled_loop:
            raise ConfigError(
                "the vector environment runs reduced, fault-free robots on the numba backend "
                f"(plant = {self.cfg.plant!r}); use gymnasium.vector.SyncVectorEnv over VtficEnv"
            )
        self.num_envs = num_envs
        self.threads = threads or max(1, min(os.cpu_count() or 1, num_envs // 64 or 1))
        self.single_observation_space = self.layout.observation_space
        self.single_action_space = self.layout.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.engine: ReducedBatch | None = None
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._autoreset = np.zeros(num_envs, bool)
        self.periods = np.zeros(num_envs, int)
        self.total = np.zeros(num_envs, int)

    def _start(self, rows: np.ndarray, fixed: dict | None) -> None:
        builts = [self._build(self._rngs[i], fixed) for i in rows]
        if self.engine is None:
            self.engine = ReducedBatch(builts, self.layout, self.threads)
        else:
            self.engine.reset_rows(rows, builts)
        for i, b in zip(rows, builts):
            self.periods[i] = 0
            self.total[i] = period_count(b.resolved.duration, self.engine.period)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Start every robot's episode: ``seed`` an int (robot i gets ``seed + i``) or one seed per robot (None: the
        robots' generators go on), ``options`` as `VtficEnv.reset`'s.  Returns the batched observations and
        ``info``."""
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.num_envs:
                raise ConfigError(f"seed: {len(seeds)} seeds for {self.num_envs} environments")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._start(np.arange(self.num_envs), self._fixed(options))
        self._autoreset[:] = False
        assert self.engine is not None  # _start just above made it (or kept the one there)
        return self.layout.observation(self.engine), self.engine.info()

    def step(self, actions):
        """Run ``periods_per_step`` control periods of every robot with ``actions`` (one row per robot, clipped to
        the action box) and return the batched ``(observations, rewards, terminated, truncated, info)``; ended robots
        restart as ``autoreset_mode`` says (class docstring).  A `RuntimeError` before `reset`."""
        if self.engine is None:
            raise RuntimeError("call reset() before step()")
        engine = self.engine
        engine.step(actions, self.cfg.periods_per_step)
        self.periods += self.cfg.periods_per_step
        reward, terminated = engine.reward.copy(), engine.done.copy()
        truncated = ~terminated & (self.periods >= self.total)
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            ended = terminated | truncated
            if not ended.any():
                return self.layout.observation(engine), reward, terminated, truncated, engine.info()
            # these start again now: the info is their new episode's, their last step's goes in final_*
            final_obs, final_info = self.layout.observation(engine), engine.info()
            self._start(np.flatnonzero(ended), None)
            info = engine.info()
            info.update(final_obs=final_obs, _final_obs=ended, final_info=final_info, _final_info=ended)
            return self.layout.observation(engine), reward, terminated, truncated, info
        restart = np.flatnonzero(self._autoreset)
        if len(restart):  # the robots whose episode ended last step start again (their step above is void)
            self._start(restart, None)
            reward[restart] = 0.0
            terminated[restart] = truncated[restart] = False
        self._autoreset = terminated | truncated
        return self.layout.observation(engine), reward, terminated, truncated, engine.info()

    def close_extras(self, **kwargs):
        """Close the engine (its thread pool shut down); a second call does nothing."""
        if self.engine is not None:
            self.engine.close()
            self.engine = None
