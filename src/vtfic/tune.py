"""``vtfic tune SPEC.yaml --out DIR``: controller gains by Optuna, over several scenarios at once.

The spec (`TuneSpec`)::

    scenarios: [single-slope, multi-slope]     # every trial runs all of them (× the grid points)
    plant: hexapod                             # optional, as in a sweep
    set: {}                                    # fixed overrides for every scenario
    grid: {speed: [1.0, 2.0]}                  # optional: every trial runs every point too
    controller: vtfic                          # the preset whose options are tuned, or a controller of
    #                                            the API (file.py:Class, module:Class, an installed one)
    params:                                    # keys under control.options
      fcac.K: {loguniform: [1.0e-6, 1.0e-3]}
      fdfe.trigger.delta_f_max: {uniform: [50, 300]}
      # k_pitch: {range: [uniform]}            # a field over the range its model declares
    objective: mean(dev_f.*.all) + 50 * max_abs_roll_deg    # minimised; averaged over the runs
    constraints: [max_abs_roll_deg < 5, guard_trips == 0]   # must hold in every run
    validate: [{scenario: single-slope, set: {speed: 1.75}}] # held-out runs, reported for the best trial
    trials: 100
    seed: 0

Expressions (`Expression`) are arithmetic (``+ - * / **``, unary minus, numbers) over metric
paths (dotted paths into ``metrics.json``; ``*`` matches every key at its level, e.g. every leg) and
``mean``, ``min``, ``max``, ``sum``, ``abs``; a path with ``*`` gives a list and must sit inside one of
the reducing functions.  A constraint is one comparison (``< <= > >= == !=``).  Nothing else is
evaluated: the expression is parsed into a tree and walked, never passed to ``eval``.

The study lives in ``DIR/study.db`` (SQLite), so a killed tune resumes and several processes share it.
The study records the SHA-256 of the code that began it (`vtfic.sim.results.code_sha256`, a study
attribute): a tune run again by other code (an edit, an upgrade) is refused rather than resumed, since its
trials' values would mix two versions, and so is a worker whose code differs from the driver's.  Unlike a
sweep's chunks, a study is not discarded for the user: delete ``study.db`` (or use a new directory) to begin
again.
Its first trial is the preset's own values, so the best trial is never worse than the start.  Each
trial's FCAC gain is checked first against the sampled loop's bound ``K_max(T, e)``
(`vtfic.analysis.stability.k_max`, with e the FCAC error saturation): a gain beyond it is
pruned and recorded as unstable, not simulated; so is a trial whose whole linearised loop
(`vtfic.analysis.stability.loop_radius`: the ``'dob'`` form's observer and Q filter, FCAC, the
adaptive tracking, the plant's actuator) has a spectral radius ≥ 1, since a training course can
happen not to excite a growing mode (a Q filter at ω_q = 1272 rad/s passed the single slope and
oscillates on flat ground).  A trial that breaks a constraint is pruned with the
constraint recorded.  Outputs: ``best.yaml`` (a scenario file, ``vtfic run DIR/best.yaml``),
``trials.parquet``, ``report.md`` with figures (history, parameter importances, the best trial
against the preset, the validation runs), and ``manifest.json``.
"""

from __future__ import annotations

import ast
import itertools
import re
import time
from pathlib import Path
from typing import Any

import yaml
from pydantic import field_validator, model_validator

from .analysis.stability import fcac_error_bound, is_linear, k_max, loop_radius
from .control import api, preset
from .io import write_atomic
from .parallel import parallel_map
from .report.tune import write_report
from .sim import api as sim_api
from .sim.results import code_sha256, utc_now
from .sim.scenario import resolve, scenario
from .sweep import (
    RandomSpec,
    metric,
    probe_metrics,
    ray_get,
    ray_init,
    read_spec,
    same_code_as_driver,
    with_ranges,
    write_manifest,
)
from .validation import ConfigError, Params, field, validated

FUNCTIONS = {"mean": lambda v: sum(v) / len(v), "min": min, "max": max, "sum": sum, "abs": abs}
#: a metric path; not a letter inside a number (the e of 1e-3, 2.5E4), which a digit or a point precedes
_PATH = re.compile(r"(?<![0-9.])[A-Za-z_][A-Za-z0-9_]*(?:\.(?:\*|[A-Za-z0-9_]+))*")
_OPS = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}
_CMP = {
    ast.Lt: lambda a, b: a < b,
    ast.LtE: lambda a, b: a <= b,
    ast.Gt: lambda a, b: a > b,
    ast.GtE: lambda a, b: a >= b,
    ast.Eq: lambda a, b: a == b,
    ast.NotEq: lambda a, b: a != b,
}


class Expression:
    """An objective or a constraint over a run's metrics (see the module docstring)."""

    def __init__(self, text: str, where: str, comparison: bool = False):
        self.text, self.where = text, where
        self.paths: list[str] = []

        def placeholder(m: re.Match) -> str:
            word = m.group(0)
            after = text[m.end() :].lstrip()
            if word in FUNCTIONS and after.startswith("("):
                return word
            self.paths.append(word)
            return f"_m{len(self.paths) - 1}"

        source = _PATH.sub(placeholder, text)
        try:
            tree = ast.parse(source, mode="eval").body
        except SyntaxError:
            raise ConfigError(
                f"{where} = {text!r}: not an expression (metric paths, numbers, + - * / **, {', '.join(FUNCTIONS)})"
            ) from None
        if comparison != isinstance(tree, ast.Compare):
            why = (
                "a constraint is one comparison, e.g. max_abs_roll_deg < 5"
                if comparison
                else "the objective is a number, not a comparison"
            )
            raise ConfigError(f"{where} = {text!r}: {why}")
        self._check(tree)
        self.tree = tree

    def _check(self, node) -> None:
        ok = (
            ast.BinOp,
            ast.UnaryOp,
            ast.Call,
            ast.Constant,
            ast.Name,
            ast.Compare,
            ast.Load,
            ast.USub,
            ast.UAdd,
            *_OPS,
            *_CMP,
        )
        for sub in ast.walk(node):
            if not isinstance(sub, ok):
                raise ConfigError(f"{self.where} = {self.text!r}: {type(sub).__name__} is not allowed")
            if isinstance(sub, ast.Call) and not (
                isinstance(sub.func, ast.Name) and sub.func.id in FUNCTIONS and len(sub.args) == 1 and not sub.keywords
            ):
                raise ConfigError(f"{self.where} = {self.text!r}: functions are {', '.join(FUNCTIONS)} of one argument")
            if isinstance(sub, ast.Constant) and not isinstance(sub.value, (int, float)):
                raise ConfigError(f"{self.where} = {self.text!r}: {sub.value!r} is not a number")
            if isinstance(sub, ast.Compare) and len(sub.ops) != 1:
                raise ConfigError(f"{self.where} = {self.text!r}: one comparison only")

    def value(self, metrics: dict) -> Any:
        """The expression on a run's metrics: a number for an objective, a bool for a constraint (``KeyError``
        for a missing path, ``ValueError`` for a value that is no number or an unreduced ``*`` path)."""
        return self._eval(self.tree, metrics)

    def _lookup(self, path: str, metrics: dict):
        if "*" not in path:
            return metric(metrics, path)
        nodes = [metrics]
        for part in path.split("."):
            nxt = []
            for n in nodes:
                if not isinstance(n, dict):
                    raise KeyError(path)
                nxt += list(n.values()) if part == "*" else ([n[part]] if part in n else [])
            nodes = nxt
        if not nodes or any(isinstance(n, dict) for n in nodes):
            raise KeyError(path)
        return nodes

    def _eval(self, node, metrics):
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            return self._lookup(self.paths[int(node.id[2:])], metrics)
        if isinstance(node, ast.UnaryOp):
            v = self._number(self._eval(node.operand, metrics))
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp):
            return _OPS[type(node.op)](
                self._number(self._eval(node.left, metrics)), self._number(self._eval(node.right, metrics))
            )
        if isinstance(node, ast.Call):
            arg = self._eval(node.args[0], metrics)
            if node.func.id == "abs":
                return abs(self._number(arg))
            values = [self._number(v) for v in (arg if isinstance(arg, list) else [arg])]
            return FUNCTIONS[node.func.id](values)
        return _CMP[type(node.ops[0])](
            self._number(self._eval(node.left, metrics)), self._number(self._eval(node.comparators[0], metrics))
        )

    def _number(self, v) -> float:
        if isinstance(v, list):
            raise ValueError(f"{self.where}: a path with * gives several values; reduce it with mean, min, max or sum")
        if v is None or isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{self.where}: a metric is {v!r}, not a number")
        return float(v)


class ValidateCase(Params):
    """A scenario with overrides of its own: an entry of ``scenarios`` or a held-out run of ``validate``."""

    scenario: str = field(..., doc="built-in scenario name or a YAML path")
    set: dict[str, Any] = field({}, doc="overrides, dotted keys")

    def label(self) -> str:
        """The case in a report's table: the scenario in backticks, then its overrides ``key=value``."""
        return f"`{self.scenario}` " + ", ".join(f"{k}={x}" for k, x in self.set.items())


class TuneSpec(Params):
    """A tune's spec (the module docstring): the scenarios and grid every trial runs, the controller and its
    tuned ``params`` (keys under ``control.options``, the sweep's distributions), the objective and the
    constraints (parsed as `Expression`), the held-out runs, the number of trials and the sampler's
    seed."""

    scenarios: list[str | ValidateCase] = field(
        ...,
        min_length=1,
        doc="every trial runs all of them: a name or YAML path, or {scenario, set} for a "
        "scenario with its own overrides (the single slope at 2 m/s beside the course at its own speed)",
    )
    plant: str | None = field(None, doc="overrides the scenarios' plant")
    set: dict[str, Any] = field({}, doc="fixed overrides for every scenario, dotted keys")
    grid: dict[str, list] = field({}, doc="every trial runs every point of this grid too")
    controller: str = field(
        ...,
        doc="the controller whose control.options are tuned: a preset or a controller "
        "of the API (module:Class, file.py:Class, an installed one)",
    )
    params: dict[str, dict[str, list]] = field(..., min_length=1, doc="keys under control.options")
    objective: str = field(..., doc="minimised, averaged over the trial's runs")
    constraints: list[str] = field([], doc="each must hold in every run of a trial")
    held_out: list[ValidateCase] = field(
        [], alias="validate", doc="key `validate`: held-out runs for the best trial and the preset"
    )
    trials: int = field(100, unit="trials", ge=1, le=100_000)
    seed: int = field(0, ge=0, doc="the sampler's seed")

    @field_validator("params")
    @classmethod
    def _params(cls, params: dict) -> dict:
        RandomSpec(params=params)  # the sweep's distributions and their checks
        return params

    @field_validator("controller")
    @classmethod
    def _controller(cls, name: str) -> str:
        return api.checked_name(name)

    @model_validator(mode="after")
    def _expressions(self):
        Expression(self.objective, "objective")
        for i, c in enumerate(self.constraints):
            Expression(c, f"constraints.{i}", comparison=True)
        return self


def load_spec(path: Path) -> TuneSpec:
    """A validated tune spec from a YAML file: a controller file taken beside the spec where it exists there,
    and each ``{range: [kind]}`` replaced by the option's declared bounds (`vtfic.sweep.with_ranges`)."""
    data = read_spec(path, "tune")
    if isinstance(data.get("controller"), str):  # a controller file is relative to the spec, as a sweep's scenario
        data["controller"] = api.canonical(data["controller"], Path(path).parent)
    spec = validated(TuneSpec, data)
    if any("range" in d for d in spec.params.values()):  # a field's own range as the bounds
        ref = api.find(spec.controller)
        params = with_ranges(spec.params, lambda key: api.option_bounds(ref, key), "params.")
        spec = validated(TuneSpec, {**spec.model_dump(by_alias=True), "params": params})
    return spec


# -- cases and trials ---------------------------------------------------------------------------------------
def _base(spec: TuneSpec, name: str, extra: dict | None = None):
    sc = scenario(name)
    if spec.plant is not None:
        sc = sc.with_plant(spec.plant)
    changes = {**spec.set, **(extra or {}), "control.preset": spec.controller}
    return sc.replace(changes)


def cases(spec: TuneSpec) -> list:
    """The base scenarios of every trial: each scenario × each grid point."""
    points = [dict(zip(spec.grid, p)) for p in itertools.product(*spec.grid.values())] or [{}]
    return [
        _base(spec, case.scenario, {**case.set, **point})
        if isinstance(case, ValidateCase)
        else _base(spec, case, point)
        for case in spec.scenarios
        for point in points
    ]


def with_options(sc, options: dict):
    """The scenario with the trial's control.options (dotted keys under control.options)."""
    return sc.replace({f"control.options.{k}": v for k, v in options.items()})


def preset_values(spec: TuneSpec) -> dict:
    """The controller's own value of every tuned key (the first trial): the preset's, or for a controller
    of the API its ``Params`` defaults and the stack's values (``ic``'s, or a residual one's base preset's)."""
    ref = api.find(spec.controller)
    own = ref.cls.Params() if not ref.builtin else None
    p = preset(api.stack_preset(ref, own))
    out = {}
    for key in spec.params:
        node: Any = own if own is not None and key.split(".")[0] in type(own).model_fields else p
        for part in key.split("."):
            if not hasattr(node, part):
                raise ConfigError(f"params.{key}: not a controller option of {ref.label!r}")
            node = getattr(node, part)
        out[key] = node
    return out


def unstable_gain(sc) -> str | None:
    """Why the scenario's FCAC gain makes the sampled loop unstable (K > K_max(T, e)), or its whole loop
    is (`unstable_loop`), or None."""
    if not sc.control.controller.builtin:  # a controller of the API: the models below are the built-ins'
        return None
    p = sc.controller_params()
    fc = p.fcac
    if fc.enabled and fc.form == "power" and fc.K != 0:
        error = fcac_error_bound(p)
        bound = k_max(
            p.impedance, p.fdfe.contact, p.period, error, fc.m, sc.plant.resolved_contact(), p.impedance.discretisation
        )
        if fc.K > bound:
            return f"fcac.K = {fc.K:.3g} > K_max(T = {p.period:g} s, e = {error:g} N) = {bound:.3g}"
    return unstable_loop(sc)


def unstable_loop(sc) -> str | None:
    """Why the scenario's whole controller loop is unstable on its plant's contact (spectral radius ≥ 1 of
    the linearised sampled loop at FCAC errors 0 and its saturation), or None; None too where the loop is
    not linear (FDFE's slope-triggered forms)."""
    p = sc.controller_params()
    if not is_linear(p):
        return None
    act = sc.plant.actuator
    if sc.plant.kind == "leg":
        if act.kind == "servo":  # the single leg's second-order position servo is not in the model
            return None
        hz = None
    else:  # the six-leg robots: a first-order velocity lag (MuJoCo's legs taken as the reduced robot's)
        hz = None if act.kind == "ideal" else act.bandwidth_hz
    r = resolve(sc)
    for e in (0.0, fcac_error_bound(p)) if p.fcac.enabled else (0.0,):
        rho = loop_radius(p, r.k_e, r.b_e, e, hz)
        if not rho < 1.0:
            return f"the sampled loop's spectral radius is {rho:.4g} ≥ 1 (FCAC error {e:g} N)"
    return None


def evaluate(spec: TuneSpec, options: dict, scenarios: list | None = None) -> dict:
    """Run one trial's runs: {"objective", "violated", "unstable", "runs": [metrics …]}."""
    objective = Expression(spec.objective, "objective")
    constraints = [Expression(c, f"constraints.{i}", comparison=True) for i, c in enumerate(spec.constraints)]
    scs = [with_options(sc, options) for sc in (scenarios if scenarios is not None else cases(spec))]
    for sc in scs:
        why = unstable_gain(sc)
        if why:
            return {"objective": None, "violated": [], "unstable": why, "runs": []}
    runs = sim_api.run_batch(scs, workers=1)
    failed = [run.metrics.controller_failure["message"] for run in runs if run.metrics.controller_failure is not None]
    if failed:  # a controller of the API that fails on a trial's gains: pruned, with why
        return {"objective": None, "violated": [], "unstable": failed[0], "runs": []}
    values, violated = [], []
    for run in runs:
        values.append(objective.value(run.metrics.to_json()))
        for c in constraints:
            if not c.value(run.metrics.to_json()) and c.text not in violated:
                violated.append(c.text)
    return {
        "objective": sum(values) / len(values),
        "violated": violated,
        "unstable": None,
        "runs": [run.metrics.to_json() for run in runs],
    }


def check(spec: TuneSpec) -> None:
    """Validate what the model cannot: the tuned keys, every case with the preset's values, and the
    expressions' metric paths (against a 50 ms run of the first case)."""
    start = preset_values(spec)
    base = cases(spec)
    for sc in base:
        with_options(sc, start)
    metrics = probe_metrics(with_options(base[0], start))
    for i, text in enumerate([spec.objective] + list(spec.constraints)):
        expr = Expression(text, "objective" if i == 0 else f"constraints.{i - 1}", comparison=i > 0)
        for path in expr.paths:
            try:
                expr._lookup(path, metrics)
            except KeyError:
                raise ConfigError(
                    f"{expr.where}: {path!r} is not a metric (top-level keys: {', '.join(sorted(metrics))})"
                ) from None


def _suggest(trial, spec: TuneSpec) -> dict:
    out = {}
    for key, dist in spec.params.items():
        kind, arg = next(iter(dist.items()))
        if kind == "uniform":
            out[key] = trial.suggest_float(key, float(arg[0]), float(arg[1]))
        elif kind == "loguniform":
            out[key] = trial.suggest_float(key, float(arg[0]), float(arg[1]), log=True)
        elif kind == "integers":
            out[key] = trial.suggest_int(key, int(arg[0]), int(arg[1]))
        else:
            out[key] = trial.suggest_categorical(key, list(arg))
    return out


def _objective(spec: TuneSpec, base: list):
    import optuna

    def fn(trial):
        options = _suggest(trial, spec)
        res = evaluate(spec, options, base)
        if res["unstable"]:
            trial.set_user_attr("unstable", res["unstable"])
            raise optuna.TrialPruned(res["unstable"])
        trial.set_user_attr("objective", res["objective"])
        if res["violated"]:
            trial.set_user_attr("violated", res["violated"])
            raise optuna.TrialPruned("violated: " + "; ".join(res["violated"]))
        return res["objective"]

    return fn


def _study(spec: TuneSpec, out: Path, worker: int = 0):
    """The study in ``out/study.db``; worker k samples with seed ``spec.seed + k`` (the same seed in two
    processes would draw the same trials)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = f"sqlite:///{(out / 'study.db').resolve()}"
    sampler = optuna.samplers.TPESampler(seed=spec.seed + worker)
    return optuna.create_study(
        study_name="vtfic", storage=storage, sampler=sampler, direction="minimize", load_if_exists=True
    )


def _same_code(study, code: str, out: Path) -> None:
    """Refuse a study that other code began (``code_sha256`` attribute absent or different)."""
    made_by = study.user_attrs.get("code_sha256")
    if made_by != code:
        by = f"code_sha256 {made_by[:12]}…" if made_by else "code that did not record its SHA-256"
        raise ConfigError(
            f"--out {str(out)!r} holds a study begun by other vtfic code ({by}, this code's {code[:12]}…): "
            "its trials would mix two versions; use a new directory, or delete study.db to begin again"
        )


def _worker(job: dict) -> int:
    """One process's share of the trials on the shared study (module-level: it pickles to a pool); refused
    when this worker's code differs from the driver's (``job["code_sha256"]``)."""
    same_code_as_driver(job["code_sha256"], "tune")
    spec = TuneSpec(**job["spec"])
    study = _study(spec, Path(job["out"]), job["worker"])
    study.optimize(_objective(spec, cases(spec)), n_trials=job["trials"], catch=(ValueError,))
    return job["trials"]


def run(
    spec: TuneSpec, out: Path, trials: int | None = None, workers: int = 1, progress=None, ray: str | None = None
) -> dict:
    """Run (or resume) a tune into ``out``; returns {"trials", "complete", "best_value", "wall_s"}.

    ``workers`` processes (or, with ``ray``, Ray tasks) share the study: each runs its share of the
    trials against ``study.db``, so with Ray the workers must see ``out`` (one machine, or a shared
    file system)."""
    import optuna

    out = Path(out)
    t0 = time.perf_counter()
    text = yaml.safe_dump(spec.model_dump(mode="json", by_alias=True), sort_keys=False)
    old = out / "tune.yaml"
    if old.exists() and old.read_text() != text:
        raise ConfigError(
            f"--out {str(out)!r} holds a tune of another spec (tune.yaml differs); use a new "
            "directory, or the same spec to resume"
        )
    check(spec)
    code = code_sha256()
    out.mkdir(parents=True, exist_ok=True)
    study = _study(spec, out)
    if not study.trials:  # nothing to mix yet: this code begins the study
        study.set_user_attr("code_sha256", code)
    _same_code(study, code, out)
    if (out / "manifest.json").exists():
        (out / "manifest.json").unlink()
    write_atomic(old, text.encode())
    started = utc_now()
    if not study.trials:
        study.enqueue_trial(preset_values(spec), user_attrs={"start": "the preset's own values"})
    target = trials if trials is not None else spec.trials
    waiting = optuna.trial.TrialState.WAITING  # the enqueued start runs as one of the trials asked for
    todo = max(0, target - sum(t.state != waiting for t in study.trials))
    if todo and any(t.state == waiting for t in study.trials):
        # the start first, here: two processes may both take one waiting trial (Optuna's RDB storage)
        study.optimize(_objective(spec, cases(spec)), n_trials=1, catch=(ValueError,))
        todo -= 1
    if todo:
        shares = [todo // workers + (1 if i < todo % workers else 0) for i in range(max(1, workers))]
        jobs = [
            {
                "spec": spec.model_dump(mode="json", by_alias=True),
                "out": str(out),
                "trials": n,
                "worker": k,
                "code_sha256": code,
            }
            for k, n in enumerate(shares)
            if n
        ]
        if ray is not None:
            ray_started = ray_init(ray, workers)  # whether this tune started Ray (and so stops it)
            import ray as ray_module

            try:
                task = ray_module.remote(max_retries=3)(_worker)
                ray_get([task.remote(job) for job in jobs])
            finally:
                if ray_started:
                    ray_module.shutdown()
        elif len(jobs) == 1:
            study.optimize(
                _objective(spec, cases(spec)),
                n_trials=jobs[0]["trials"],
                catch=(ValueError,),
                callbacks=[lambda s, t: progress(len(s.trials), target)] if progress else None,
            )
        else:
            parallel_map(_worker, jobs, len(jobs))
    study = _study(spec, out)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise RuntimeError("no trial completed: every trial was pruned (unstable or a constraint broken)")
    best = study.best_trial
    _write_outputs(out, spec, study, best)
    write_manifest(
        out, "tune", text, started, {"trials": len(study.trials), "complete": len(complete)}, skip=("study.db",)
    )
    return {
        "trials": len(study.trials),
        "complete": len(complete),
        "best_value": best.value,
        "best_params": best.params,
        "wall_s": time.perf_counter() - t0,
    }


def best_scenario(spec: TuneSpec, params: dict):
    """The first scenario with the best trial's options: what ``best.yaml`` holds."""
    return with_options(cases(spec)[0], params)


def _write_outputs(out: Path, spec: TuneSpec, study, best) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = []
    for t in study.trials:
        rows.append(
            {
                "number": t.number,
                "state": t.state.name.lower(),
                "value": t.value,
                **{f"param.{k}": t.params.get(k) for k in spec.params},
                "unstable": t.user_attrs.get("unstable"),
                "violated": "; ".join(t.user_attrs.get("violated", [])) or None,
                "duration_s": t.duration.total_seconds() if t.duration else None,
            }
        )
    sink = pa.BufferOutputStream()
    pq.write_table(pa.Table.from_pylist(rows), sink)
    write_atomic(out / "trials.parquet", sink.getvalue().to_pybytes())
    sc = best_scenario(spec, best.params)
    write_atomic(out / "best.yaml", yaml.safe_dump(sc.model_dump(mode="json"), sort_keys=False))
    start = preset_values(spec)
    write_report(
        out, spec, rows, best, study.trials[0], start, _validation(spec, start, best.params), _importances(study)
    )


def _validation(spec: TuneSpec, start: dict, best: dict) -> dict | None:
    """The held-out runs with the preset's values and the best: one objective per run, and notes."""
    if not spec.held_out:
        return None
    held_out = [_base(spec, v.scenario, v.set) for v in spec.held_out]
    objective = Expression(spec.objective, "objective")
    results = {"preset": evaluate(spec, start, held_out), "best": evaluate(spec, best, held_out)}
    per_run = {}
    notes = []
    for name, res in results.items():
        values = []
        for m in res["runs"] or [None] * len(held_out):
            try:
                values.append(objective.value(m) if m is not None else None)
            except ValueError:
                values.append(None)
        per_run[name] = values
        if res["unstable"] or res["violated"]:
            notes.append(f"{name}: " + (res["unstable"] or "violated " + "; ".join(res["violated"])))
    labels = [v.label() for v in spec.held_out]
    return {"rows": list(zip(labels, per_run["preset"], per_run["best"])), "notes": notes}


def _importances(study) -> dict:
    import optuna

    try:
        return dict(optuna.importance.get_param_importances(study))
    except (RuntimeError, ValueError, ImportError) as exc:  # too few trials, or one parameter only
        return {"error": str(exc)}
