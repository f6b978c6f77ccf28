"""What a vtfic environment is made of: its options (`EnvConfig`), the scenario each episode runs
(`draw_scenario`), its spaces, observation and reward (``docs/gym.md``).

Everything here works on batches, shape ``(B, …)``: the single environment is a batch of one, so the single
and the vector environment compute their observations and rewards with the same code.

**Actions** (per leg, the controller API's levels, `vtfic.control.api`):

* ``"target"``: offsets [N] on the target force F^di of the ``base`` preset's chain, within
  ``±max_offset`` (a residual policy; zero offsets run the preset exactly);
* ``"impedance"``: per-leg impedance parameters, ``[M^d × n, B^d × n, K^d × n]`` of the law (17) in its
  printed 'euler' form, within `IMPEDANCE_RANGE` of the base preset's (a variable impedance, as
  robosuite's ``variable``; the base preset's values run it exactly).  Only the law takes them: FDFE's
  disturbance force (eq. 11) keeps the base's B^d and K^d, the impedance the chain was designed for;
* ``"velocity"``: foot velocity commands Ẋ^c [m/s] (Z up) within the guard's velocity limit, which replace
  the impedance law; the safety stack is then IC's, with its attitude correction off unless the scenario
  sets ``control.options.attitude.enabled``, as for a velocity-level controller of the API (``base`` is
  the target action's).

An action outside its box is clipped to it (±inf to its ends); a NaN reaches the safety layer, which hands
its leg to IC for the period (``info["modes"]``).  Whatever the action, the guard keeps every command within the
velocity, acceleration and stroke limits.

**Observation** (float32, per leg then per robot; each term divided by a documented scale):
per leg ``(F^e − F^d)/F^d``, ``(X^a − X^a_0)/0.05 m`` (the foot height against its value at reset),
``Ẋ^a / v_lim``, ``mode / 4``; on six legs the body ``(z − z_0)/0.05 m``, ``β/0.05 rad``, ``α/0.05 rad``,
``β̇/0.5 rad/s``, ``α̇/0.5 rad/s``; then ``v0 / 2 m/s`` and ``(F^d(t) − F^d_0)/F^d_0``.  ``diagnostics=True``
adds, per leg, ``(F^di − F^d)/F^d`` of the target the law last tracked (the chain's, with the action's
offset and the body terms), the chain's ``F^dis/F^d`` and ``θ̂/0.2 rad``: zero before the first step, and
constant under the velocity action, which bypasses the chain.  ``privileged=True`` makes
the observation a dict: ``"policy"`` (the above) and ``"privileged"``: the true terrain height under each
leg ``ahead`` m ahead of its foot, relative to the terrain under it, over 0.1 m, and the ground's
``k^e/5000 N/m`` and ``b^e/4000 N·s/m`` — for a critic or a teacher, never for a deployable policy.

**Reward** per control period, averaged over the periods of a step::

    r = −( w_force · mean_legs((F^e − F^d)/F^d)²  +  w_attitude · (β² + α²)/θ_0²  +  w_effort · mean_legs(Ẋ^c/v_lim)² )

with ``θ_0 = attitude_scale_deg`` (2°) and the weights of ``reward`` (1, 1, 0.1 by default).

**Episodes.** ``terminated`` when the supervisor stops the robot or the body tips past ``tip_limit_deg``;
``truncated`` at the scenario's end (its ``round(duration/T) + 1`` control periods, the rows of a run).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

from ..control import PRESET_OPTIONS
from ..sim import compiled as sim_kernels
from ..sim.scenario import Scenario
from ..sim.scenario import scenario as load
from ..validation import ConfigError, Params, field

#: the controller level each action enters at (vtfic.control.compiled.step_with)
ACTION_LEVEL = {"target": 3, "velocity": 2, "impedance": 4}
#: the impedance action's box: (M^d, B^d, K^d) each within these multiples of the base preset's.  Every
#: point of it keeps the law (17) stable at T = 1 ms with the reduced plant's m^e = 66.7 kg (T < 2M/(B + m^e):
#: at M = 0.5·2, B = 2·500 it holds with 1.9 ms), so a policy cannot destabilise the law it tunes
IMPEDANCE_RANGE = {"M_d": (0.5, 4.0), "B_d": (0.25, 2.0), "K_d": (0.0, 4.0)}
#: the observation's scales (module docstring)
HEIGHT_SCALE = 0.05  # [m] foot and body height
ANGLE_SCALE = 0.05  # [rad] pitch, roll
RATE_SCALE = 0.5  # [rad/s]
SPEED_SCALE = 2.0  # [m/s]
THETA_SCALE = 0.2  # [rad] θ̂
AHEAD_SCALE = 0.1  # [m] terrain ahead
K_E_SCALE, B_E_SCALE = 5000.0, 4000.0  # [N/m], [N·s/m]
DEFAULT_AHEAD = (0.02, 0.05, 0.1, 0.2, 0.4)


class RewardWeights(Params):
    """The reward's weights (module docstring): ``force``, ``attitude`` and ``effort`` [-], each within [0, 1e6]."""

    force: float = field(1.0, unit="-", ge=0, le=1e6, doc="weight of the normalised squared force deviation")
    attitude: float = field(1.0, unit="-", ge=0, le=1e6, doc="weight of (β² + α²)/θ_0²")
    effort: float = field(0.1, unit="-", ge=0, le=1e6, doc="weight of the normalised squared foot velocity")


class EnvConfig(Params):
    """The options of ``gymnasium.make("vtfic/Hexapod-v0", **options)`` (and of ``vtfic/Leg-v0``)."""

    plant: Literal["hexapod", "mujoco", "leg"] = field("hexapod", doc="the plant every episode runs on")
    scenario: str = field("single-slope", doc="a built-in scenario or a YAML path: what an episode runs")
    set: dict[str, Any] = field({}, doc="dotted scenario keys set for every episode, as vtfic run --set")
    action: Literal["target", "velocity", "impedance"] = field(
        "target", doc="what the action commands (module docstring)"
    )
    base: str = field(
        "recommended", doc="the preset whose chain and stack the target and impedance actions act through"
    )
    max_offset: float | None = field(
        None, unit="N", gt=0, le=1e5, doc="the target action's bound; None: half the nominal target F^d"
    )
    periods_per_step: int = field(1, unit="periods", ge=1, le=1000, doc="control periods per env step")
    randomize: dict[str, Any] = field(
        {},
        doc="per-episode draws: dotted key → [low, high] (uniform) or a "
        "list of choices; key 'scenario': a list of scenarios",
    )
    reward: RewardWeights = field(RewardWeights(), doc="the reward's weights")
    attitude_scale_deg: float = field(2.0, unit="deg", gt=0, le=90, doc="θ_0 of the reward's attitude term")
    tip_limit_deg: float = field(15.0, unit="deg", gt=0, le=90, doc="|pitch| or |roll| that ends an episode")
    diagnostics: bool = field(False, doc="add the controller's F^di, F^dis and θ̂ to the observation")
    privileged: bool = field(False, doc="a dict observation with the true terrain ahead and ground")
    ahead: tuple[float, ...] = field(DEFAULT_AHEAD, unit="m", doc="distances of the privileged terrain view")
    record: bool = field(False, doc="log the episode as a run does; its metrics in the last step's info")
    backend: Literal["numba", "numpy"] = field(
        "numba", doc="numpy: the kernels run uncompiled, for debugging (needs NUMBA_DISABLE_JIT=1 in the process)"
    )

    def model_post_init(self, _context: Any) -> None:
        """Check what the field types do not: ``base`` must be one of ``PRESET_OPTIONS`` and each ``ahead`` distance
        within 0–5 m; a `ConfigError` otherwise."""
        if self.base not in PRESET_OPTIONS:
            raise ConfigError(f"base = {self.base!r}: must be one of {', '.join(PRESET_OPTIONS)}")
        if any(not (0.0 <= d <= 5.0) for d in self.ahead):
            raise ConfigError(f"ahead = {list(self.ahead)}: each distance must be within [0, 5] [m]")


def _draw(key: str, spec: Any, rng: np.random.Generator) -> Any:
    if (
        isinstance(spec, (list, tuple))
        and len(spec) == 2
        and all(isinstance(v, (int, float)) for v in spec)
        and not all(isinstance(v, bool) for v in spec)
    ):
        lo, hi = float(spec[0]), float(spec[1])
        if not lo <= hi:
            raise ConfigError(f"randomize.{key} = {list(spec)}: low must not exceed high")
        return float(rng.uniform(lo, hi))
    if isinstance(spec, (list, tuple)) and spec:
        return spec[int(rng.integers(len(spec)))]
    raise ConfigError(f"randomize.{key} = {spec!r}: must be [low, high] or a non-empty list of choices")


def draw_scenario(cfg: EnvConfig, rng: np.random.Generator, fixed: dict[str, Any] | None = None) -> Scenario:
    """The scenario of one episode: ``cfg.scenario`` (or a drawn ``randomize.scenario``) on ``cfg.plant`` with
    the base preset, ``cfg.set``, the drawn ``randomize`` values, a drawn seed (the random road's) and then
    ``fixed`` (``reset(options={"set": …})``); validated as a whole, so a bad key is one line naming it."""
    draws = {k: _draw(k, v, rng) for k, v in cfg.randomize.items()}
    name = draws.pop("scenario", cfg.scenario)
    stack = "ic" if cfg.action == "velocity" else cfg.base  # a velocity-level controller's stack is IC's
    changes: dict[str, Any] = {"plant.kind": cfg.plant, "control.preset": stack, "seed": int(rng.integers(2**31 - 1))}
    changes.update(cfg.set)
    changes.update(draws)
    changes.update(fixed or {})
    sc = load(str(name)).replace(changes)
    if cfg.action == "velocity" and "enabled" not in sc.control.options.get("attitude", {}):
        sc = sc.replace({"control.options.attitude.enabled": False})  # the policy owns the foot
    if cfg.action == "impedance" and sc.controller_params().impedance.discretisation != "euler":
        raise ConfigError(
            "action = 'impedance' runs the law (17) in its 'euler' form: "
            "control.options.impedance.discretisation must be 'euler'"
        )
    return sc


class Layout:
    """The spaces of an environment of ``n_legs`` legs, and its observation and reward from batch arrays."""

    def __init__(self, cfg: EnvConfig, n_legs: int, target_force: float, velocity_limit: float, impedance: Any = None):
        self.cfg, self.n = cfg, n_legs
        self.f0, self.vlim = float(target_force), float(velocity_limit)
        self.six = n_legs == 6
        if cfg.action == "impedance":  # ``impedance``: the base's ImpedanceParams
            nominal = [getattr(impedance, k) for k in IMPEDANCE_RANGE]
            low = np.repeat([v * IMPEDANCE_RANGE[k][0] for k, v in zip(IMPEDANCE_RANGE, nominal)], n_legs)
            high = np.repeat([v * IMPEDANCE_RANGE[k][1] for k, v in zip(IMPEDANCE_RANGE, nominal)], n_legs)
            # float64: the base's values exactly (their float32 rounding is another impedance, by ~1e-8)
            self.nominal = np.repeat(nominal, n_legs).astype(float)
            self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        else:
            bound = (cfg.max_offset or 0.5 * self.f0) if cfg.action == "target" else self.vlim
            self.nominal = np.zeros(n_legs)
            self.action_space = spaces.Box(-bound, bound, (n_legs,), np.float32)
        self.size = 4 * n_legs + (5 if self.six else 0) + 2 + (3 * n_legs if cfg.diagnostics else 0)
        policy = spaces.Box(-np.inf, np.inf, (self.size,), np.float32)
        if cfg.privileged:
            self.view_size = n_legs * len(cfg.ahead) + 2
            self.observation_space: spaces.Space = spaces.Dict(
                {"policy": policy, "privileged": spaces.Box(-np.inf, np.inf, (self.view_size,), np.float32)}
            )
        else:
            self.observation_space = policy
        self.att_scale = math.radians(cfg.attitude_scale_deg)
        self.tip = math.radians(cfg.tip_limit_deg)
        # the box in float64, as the controller's output is clipped to it
        self.bounds = (self.action_space.low.astype(float), self.action_space.high.astype(float))

    def outcome_parameters(self) -> np.ndarray:
        """The scales, weights and limits of the compiled outcome (`vtfic.sim.compiled.outcome`, which
        computes the observation, reward and end this module's docstring defines)."""
        op = np.zeros(sim_kernels.OP_SIZE)
        w = self.cfg.reward
        op[
            [
                sim_kernels.OP_F0,
                sim_kernels.OP_VLIM,
                sim_kernels.OP_DIAG,
                sim_kernels.OP_W_FORCE,
                sim_kernels.OP_W_ATTITUDE,
                sim_kernels.OP_W_EFFORT,
                sim_kernels.OP_ATT_SCALE,
                sim_kernels.OP_TIP,
                sim_kernels.OP_HEIGHT,
                sim_kernels.OP_ANGLE,
                sim_kernels.OP_RATE,
                sim_kernels.OP_SPEED,
                sim_kernels.OP_THETA,
            ]
        ] = [
            self.f0,
            self.vlim,
            float(self.cfg.diagnostics),
            w.force,
            w.attitude,
            w.effort,
            self.att_scale,
            self.tip,
            HEIGHT_SCALE,
            ANGLE_SCALE,
            RATE_SCALE,
            SPEED_SCALE,
            THETA_SCALE,
        ]
        return op

    def observation(self, rb) -> Any:
        """The batch's observations from an engine ``rb`` (`vtfic.gym.robots`) after its step: its
        compiled rows, with the privileged view beside them where asked for (copies: the buffers are reused)."""
        policy = rb.obs.copy()
        if not self.cfg.privileged:
            return policy
        view = np.concatenate(
            [rb.view.reshape(len(policy), -1) / AHEAD_SCALE, np.stack([rb.k_e / K_E_SCALE, rb.b_e / B_E_SCALE], 1)], 1
        ).astype(np.float32)
        return {"policy": policy, "privileged": view}
