"""A trained policy as a controller of the API: an ONNX model, run by onnxruntime, that maps the
environment's observation to its action — so a policy trained in ``vtfic/Hexapod-v0`` is ranked on the
leaderboard, compared in the report and driven against the (fake) hardware like any controller.

The model's file carries the environment options it was trained with (`stamp`, in the ONNX
metadata under ``vtfic.env``); the controller rebuilds the same observation from the API's
`Observation` with the same compiled code (`vtfic.sim.compiled.outcome`),
and clips the model's output to the same action box.  So, while the safety checks change no value (a
fault-free run), the controller's run and the environment's episode of the same scenario are one and the
same (``tests/test_gym.py``): the environment observes the plant's raw measurement, the controller the
checked one.

* `OnnxResidual` (entry point ``onnx-residual``): an ``action="target"`` policy, a residual on its
  base preset (level ``residual``);
* `OnnxVelocity` (``onnx-velocity``): an ``action="velocity"`` policy (level ``velocity``).

``vtfic run single-slope --controller policy.onnx`` (or ``--controller onnx-residual --set
control.options.model=policy.onnx``); ``vtfic leaderboard --fast --controller policy.onnx``.  A policy
whose observation needs what a deployed robot lacks (``privileged``) or what the API does not show
(``diagnostics``, the base chain's) is refused.  The model takes one input (1, obs) float32 and gives one
output (1, legs); ``vtfic bench`` reports its inference cost per period (``gym.onnx_policy_us``).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any, cast

import numpy as np
from pydantic import field_validator

from ..control import PRESET_OPTIONS
from ..control.compiled import DIAGNOSTICS
from ..io import write_atomic
from ..sim import compiled as kernels
from ..validation import ConfigError, Params, field, validated
from .config import EnvConfig, Layout

STAMP_KEY = "vtfic.env"


def stamp(path: str | Path, config: EnvConfig | dict) -> None:
    """Record the environment options a policy was trained with in its ONNX file (rewritten atomically)."""
    import onnx

    _write(onnx.load(str(path)), config, Path(path))


def _write(model: Any, config: EnvConfig | dict, path: Path) -> None:
    """``model`` stamped with ``config`` (its metadata ``vtfic.env``), written atomically (`write_atomic`)."""
    cfg = config if isinstance(config, EnvConfig) else validated(EnvConfig, config)
    del model.metadata_props[:]
    entry = model.metadata_props.add()
    entry.key, entry.value = STAMP_KEY, cfg.model_dump_json()
    write_atomic(path, model.SerializeToString())


def export_mlp(
    path: str | Path,
    layers: list[tuple[np.ndarray, np.ndarray]],
    config: EnvConfig | dict,
    activation: str = "tanh",
    scale: float | np.ndarray = 1.0,
) -> None:
    """Write a multilayer perceptron as a stamped ONNX model: ``action = scale · L_k(σ(… σ(L_1(obs))))``, each
    ``L_i(x) = W_i x + b_i`` (``layers``: (W_i, b_i), W_i of shape (out, in)), σ ``"tanh"`` or ``"relu"``
    between the layers, none after the last.  A stable-baselines3 ``MlpPolicy``'s deterministic action is
    its ``mlp_extractor.policy_net`` then its ``action_net`` (``examples/rl/``): no PyTorch exporter needed."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    if activation not in ("tanh", "relu"):
        raise ConfigError(f"activation = {activation!r}: must be 'tanh' or 'relu'")
    nodes, inits = [], []
    x = "obs"
    for k, (w, b) in enumerate(layers):
        w, b = np.asarray(w, np.float32), np.asarray(b, np.float32).reshape(1, -1)
        inits += [numpy_helper.from_array(w, f"W{k}"), numpy_helper.from_array(b, f"b{k}")]
        out = f"h{k}"
        nodes.append(helper.make_node("Gemm", [x, f"W{k}", f"b{k}"], [out], transB=1))
        if k < len(layers) - 1:
            nodes.append(helper.make_node("Tanh" if activation == "tanh" else "Relu", [out], [f"a{k}"]))
            out = f"a{k}"
        x = out
    n_out = np.asarray(layers[-1][0]).shape[0]
    inits.append(numpy_helper.from_array(np.broadcast_to(np.asarray(scale, np.float32), (1, n_out)).copy(), "scale"))
    nodes.append(helper.make_node("Mul", [x, "scale"], ["action"]))
    n_in = np.shape(layers[0][0])[1]
    graph = helper.make_graph(
        nodes,
        "vtfic_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, n_in])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, [1, n_out])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    onnx.checker.check_model(model)
    _write(model, config, Path(path))


def export_linear(path: str | Path, weight: np.ndarray, bias: np.ndarray, config: EnvConfig | dict) -> None:
    """Write a linear policy ``action = weight @ obs + bias`` as a stamped ONNX model (for a policy found by
    a search, and for the tests)."""
    export_mlp(path, [(weight, bias)], config)


def load_config(path: str | Path) -> EnvConfig:
    """The environment options stamped in a policy's ONNX file; one line naming the file where absent."""
    import onnx

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"control.options.model = {str(path)!r}: no such file")
    try:
        meta = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
    except Exception as exc:
        raise ConfigError(f"control.options.model = {str(path)!r}: not an ONNX model ({exc})") from None
    if STAMP_KEY not in meta:
        raise ConfigError(
            f"control.options.model = {str(path)!r}: has no {STAMP_KEY} metadata; stamp it with "
            "vtfic.gym.policy.stamp(path, env_options)"
        )
    return validated(EnvConfig, json.loads(meta[STAMP_KEY]), "vtfic.env")


def deployable(path: str | Path) -> EnvConfig:
    """A policy file's stamped options, refused in one line where its observation needs what a deployed
    controller lacks: the privileged view, or the base chain's diagnostics (not in the API's observation);
    or where its action has no level of the API (the impedance, three values per leg)."""
    cfg = load_config(path)
    if cfg.action not in ("target", "velocity"):
        raise ConfigError(
            f"control.options.model = {str(path)!r}: a policy of action {cfg.action!r}, which no "
            "level of the controller API takes yet (target and velocity policies run as controllers)"
        )
    if cfg.privileged or cfg.diagnostics:
        raise ConfigError(
            f"control.options.model = {str(path)!r}: its observation has "
            f"{'the privileged view' if cfg.privileged else 'the base chain diagnostics'}, "
            "which a deployed controller does not have"
        )
    return cfg


def _absolute(path: str) -> str:
    """A model path as a scenario keeps it: absolute (a sweep's workers may start elsewhere)."""
    return str(Path(path).expanduser().resolve())


class _Onnx:
    """An ONNX policy as a controller (module docstring); a subclass gives its level and action."""

    action = ""

    @classmethod
    def init(cls, params, plant, obs):
        import onnxruntime

        cfg = deployable(params.model)
        if cfg.action != cls.action:
            raise ConfigError(
                f"control.options.model = {params.model!r}: a policy of action {cfg.action!r}; run it "
                f"with the controller onnx-{'residual' if cfg.action == 'target' else 'velocity'}"
            )
        if (cfg.plant == "leg") != (plant.n_legs == 1):
            raise ConfigError(
                f"control.options.model = {params.model!r}: a policy of plant {cfg.plant!r} "
                f"({'one leg' if cfg.plant == 'leg' else 'six legs'}); this robot has {plant.n_legs}"
            )
        if cls.action == "target" and cfg.base != params.base:
            raise ConfigError(f"control.options.base = {params.base!r}: the policy was trained on base {cfg.base!r}")
        layout = Layout(cfg, plant.n_legs, plant.target_force, plant.velocity_limit)
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1  # one robot, one period: no pool
        session = onnxruntime.InferenceSession(str(params.model), options, providers=["CPUExecutionProvider"])
        n = plant.n_legs
        return {
            "session": session,
            "input": session.get_inputs()[0].name,
            "layout": layout,
            "op": layout.outcome_parameters(),
            "n": n,
            "six": n == 6,
            "rel0": np.asarray(obs.foot_height, float).reshape(n).copy(),
            "z0": float(obs.body_height) if obs.body_height is not None else 0.0,
            "obs": np.zeros((1, layout.size), np.float32),
            "scratch": (np.zeros((1, 3)), np.zeros(1), np.zeros(1, bool)),
            "diag": np.zeros((len(DIAGNOSTICS), 1, n)),
            "every": cfg.periods_per_step,
            "period": 0,
            "action": np.zeros(n),
        }

    @staticmethod
    def step(params, state, obs):
        """The policy's action, recomputed every ``periods_per_step`` control periods and held between, as
        the environment it was trained in applied it."""
        k = state["period"]
        state["period"] = k + 1
        if k % state["every"]:
            return state, state["action"], {}
        n = state["n"]
        body = np.empty(0)
        if state["six"]:
            body = np.array([obs.body_height, obs.pitch, obs.roll, obs.pitch_rate or 0.0, obs.roll_rate or 0.0], float)
        sums, reward, done = state["scratch"]
        kernels.outcome(
            0,
            state["op"],
            np.asarray(obs.force, float).reshape(n),
            np.asarray(obs.foot_height, float).reshape(n),
            state["rel0"],
            np.asarray(obs.foot_velocity, float).reshape(n),
            np.asarray(obs.modes).reshape(n),
            body,
            state["z0"],
            float(np.asarray(obs.speed).reshape(-1)[0]),
            float(obs.target_force),
            state["diag"],
            False,
            sums,
            1,
            state["obs"],
            reward,
            done,
        )
        action = state["session"].run(None, {state["input"]: state["obs"]})[0]
        low, high = state["layout"].bounds
        state["action"] = np.clip(np.asarray(action, float).reshape(n), low, high)
        return state, state["action"], {}


class OnnxResidual(_Onnx):
    """A trained residual policy (ONNX, action "target") on its base preset."""

    level = "residual"
    action = "target"

    class Params(Params):
        model: str = field("policy.onnx", doc="the policy's ONNX file (stamped with its environment's options)")
        base: str = field("recommended", doc="the preset it was trained on (checked against the stamp)")
        _model = field_validator("model")(_absolute)

        def model_post_init(self, _context: Any) -> None:
            if self.base not in PRESET_OPTIONS:
                raise ConfigError(f"base = {self.base!r}: must be one of {', '.join(PRESET_OPTIONS)}")


class OnnxVelocity(_Onnx):
    """A trained foot-velocity policy (ONNX, action "velocity")."""

    level = "velocity"
    action = "velocity"

    class Params(Params):
        model: str = field("policy.onnx", doc="the policy's ONNX file (stamped with its environment's options)")
        _model = field_validator("model")(_absolute)


@functools.cache
def _controller_class(path: str, mtime_ns: int) -> type:
    cfg = deployable(path)
    base = OnnxResidual if cfg.action == "target" else OnnxVelocity
    defaults: dict[str, Any] = {"model": path}
    if cfg.action == "target":
        defaults["base"] = cfg.base
    # the fields' descriptions and the classes' docstrings are strings: OnnxResidual's and OnnxVelocity's, above
    params = type(
        "Params",
        (base.Params,),
        {
            "__annotations__": {k: str for k in defaults},
            **{k: field(v, doc=cast(str, base.Params.model_fields[k].description)) for k, v in defaults.items()},
        },
    )
    name = "".join(c if c.isalnum() else "_" for c in Path(path).stem) or "policy"
    # python -OO strips docstrings: the class is then named by its base's name alone
    summary = (base.__doc__ or base.__name__).rstrip(".")
    return type(name, (base,), {"Params": params, "__doc__": f"{summary}: {Path(path).name}."})


def controller_for(path: str | Path) -> type:
    """The controller class of a policy file (``--controller policy.onnx``): `OnnxResidual` or
    `OnnxVelocity` by the stamped action, with ``model`` (and ``base``) defaulting to the file's."""
    path = Path(path).resolve()
    return _controller_class(str(path), path.stat().st_mtime_ns)


__all__ = ["OnnxResidual", "OnnxVelocity", "controller_for", "export_linear", "export_mlp", "load_config", "stamp"]
