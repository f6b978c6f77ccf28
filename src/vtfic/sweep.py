"""``vtfic sweep SPEC.yaml --out DIR``: many runs of one scenario over a grid and Monte Carlo draws.

The spec (`SweepSpec`, validated like a scenario: unknown keys, wrong types and bad ranges are a
`ConfigError` naming the key, CLI exit code 2)::

    scenario: single-slope        # built-in name or a path
    plant: hexapod                # optional; overrides the scenario's plant
    set: {run.x_end: 2.42}        # fixed overrides, dotted keys as in --set
    grid:                         # cartesian product, in the order written
      speed: [0.5, 1.0, 1.5, 2.0]
      control.preset: [ic, vtfic]
    random:                       # optional: `samples` draws for every grid point
      samples: 10
      seed: 0
      params:
        terrain.height: {uniform: [0.05, 0.15]}
        plant.k_e: {loguniform: [2000, 20000]}
        seed: {integers: [0, 1000]}          # inclusive bounds
        control.preset: {choice: [ic, vtfic]}
    metrics: [dev_f.RM.upslope, max_abs_roll_deg]   # dotted paths into metrics.json
    keep: metrics                 # or `run`: every run directory as `vtfic run` writes it

Runs are the grid points × ``samples`` in a fixed order (the grid's last key varies fastest, then the
sample); a run's id is its zero-padded index, and its draws come from a generator seeded by
``(random.seed, index)``, so a run's row depends neither on the engine nor on the number of workers.

Files in ``DIR``, each written atomically: ``sweep.yaml`` (the resolved spec, first), ``chunks/*.json``
(the rows of each finished chunk of runs, as soon as it finishes), then ``runs.csv`` and
``runs.parquet`` (one row per run, sorted by id), ``summary.md`` with its figures, and
``manifest.json`` (last).  Running the same command again does only the runs that have no row; a
different spec in the same directory is refused.  Each chunk file records the SHA-256 of the code that made
it (`vtfic.sim.results.code_sha256`): a chunk made by other code (an edit, an upgrade) is deleted and its
runs are done again, so a resumed sweep never mixes two versions' rows; a worker whose code differs from
the driver's (a Ray node with another install) refuses its chunk.  A sweep killed at any moment and resumed gives the
same ``runs.csv`` as an uninterrupted one, apart from ``wall_s``.

Engines: local (default), chunks of runs on ``workers`` processes (a chunk whose worker dies is run
again), each chunk through `vtfic.sim.api.run_batch` (one compiled loop for the reduced-plant
runs); or Ray
(``ray="auto"``: a local instance bound to 127.0.0.1 with the dashboard off; ``"HOST:PORT"``: a running
cluster), one task per chunk, retried when its worker dies; the driver alone writes files.
"""

from __future__ import annotations

import csv
import io
import json
import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import yaml
from pydantic import field_validator, model_validator

from .control.api import canonical, option_bounds
from .io import json_hash, sha256, write_atomic, write_json
from .report.sweep import write_summary
from .runs import write_run_dir
from .sim import api as sim_api
from .sim.results import code_sha256, utc_now, versions
from .sim.scenario import Scenario, scenario
from .validation import ConfigError, Params, field, field_bounds, validated

DISTRIBUTIONS = ("uniform", "loguniform", "integers", "choice", "range")
#: ``{range: [uniform|loguniform|integers]}``: a field's own declared range as the bounds (`with_ranges`)
RANGE_KINDS = ("uniform", "loguniform", "integers")
SPEC_FILE, MANIFEST = "sweep.yaml", "manifest.json"
ROW_FIXED = ("run_id", "scenario_sha256")
ROW_TAIL = ("status", "error", "wall_s")


class RandomSpec(Params):
    """A sweep's Monte Carlo draws (``random``): ``samples`` draws [runs] for every grid point from a generator
    seeded by ``seed`` and the run index, and each dotted key's distribution (``uniform``, ``loguniform``,
    ``integers`` with inclusive bounds, ``choice``, or ``range``: the field's own declared range)."""

    samples: int = field(1, unit="runs", ge=1, le=10_000_000, doc="draws for every grid point")
    seed: int = field(0, ge=0, doc="seed of the draws (with the run index)")
    params: dict[str, dict[str, list]] = field({}, doc="dotted key → {uniform|loguniform|integers|choice: …}")

    @field_validator("params")
    @classmethod
    def _distributions(cls, params: dict) -> dict:
        for key, dist in params.items():
            if len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
                raise ValueError(f"random.params.{key} = {dist!r}: give one of {', '.join(DISTRIBUTIONS)}")
            kind, arg = next(iter(dist.items()))
            if kind == "choice":
                if not arg:
                    raise ValueError(f"random.params.{key}.choice: must list at least one value")
                continue
            if kind == "range":
                if len(arg) != 1 or arg[0] not in RANGE_KINDS:
                    raise ValueError(
                        f"random.params.{key}.range = {arg!r}: must be one of "
                        f"{', '.join(f'[{k}]' for k in RANGE_KINDS)} (the field's own range)"
                    )
                continue
            if len(arg) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in arg):
                raise ValueError(f"random.params.{key}.{kind} = {arg!r}: must be [low, high], two numbers")
            lo, hi = arg
            if kind == "integers" and not (float(lo).is_integer() and float(hi).is_integer()):
                raise ValueError(f"random.params.{key}.integers = {arg!r}: bounds must be integers")
            if (hi < lo) if kind == "integers" else (hi <= lo):
                raise ValueError(
                    f"random.params.{key}.{kind} = {arg!r}: high must be {'≥' if kind == 'integers' else '>'} low"
                )
            if kind == "loguniform" and lo <= 0:
                raise ValueError(f"random.params.{key}.loguniform = {arg!r}: low must be > 0")
        return params


class SweepSpec(Params):
    """A sweep's spec (the module docstring): the scenario, an optional plant and fixed ``set`` overrides, the
    ``grid`` and the ``random`` draws, the ``metrics`` each run's row keeps, what to ``keep`` and the runs per
    ``chunk``; a key is swept at most once and never also fixed."""

    scenario: str = field(..., doc="built-in scenario name or a YAML path")
    plant: Literal["leg", "hexapod", "mujoco"] | None = field(None, doc="overrides the scenario's plant")
    set: dict[str, Any] = field({}, doc="fixed overrides, dotted keys")
    grid: dict[str, list] = field({}, doc="dotted key → values (cartesian product)")
    random: RandomSpec | None = None
    metrics: list[str] = field(..., min_length=1, doc="dotted paths into metrics.json")
    keep: Literal["metrics", "run"] = field("metrics", doc="'run': keep every run directory")
    chunk: int = field(64, unit="runs", ge=1, le=100_000, doc="runs per task (one batched loop each)")

    @field_validator("grid")
    @classmethod
    def _grid(cls, grid: dict) -> dict:
        for key, values in grid.items():
            if not values:
                raise ValueError(f"grid.{key}: must list at least one value")
        return grid

    @model_validator(mode="after")
    def _keys(self):
        swept = list(self.grid) + list(self.random.params if self.random else {})
        twice = sorted({k for k in swept if swept.count(k) > 1})
        if twice:
            raise ValueError(f"{', '.join(twice)}: swept both in grid and in random.params")
        fixed = sorted(set(self.set) & set(swept))
        if fixed:
            raise ValueError(f"{', '.join(fixed)}: both fixed in set and swept")
        return self

    @property
    def swept(self) -> list[str]:
        """The swept keys, in column order: grid keys, then random keys."""
        return list(self.grid) + list(self.random.params if self.random else {})

    @property
    def samples(self) -> int:
        """Draws per grid point (1 without ``random``)."""
        return self.random.samples if self.random else 1

    def size(self) -> int:
        """The number of runs: the grid's points times `samples`."""
        return math.prod(len(v) for v in self.grid.values()) * self.samples


def read_spec(path: Path, what: str) -> dict:
    """A spec file's mapping (``what``: "sweep" or "tune"), or a ConfigError that says what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} spec {str(path)!r}: no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} spec {str(path)!r}: malformed YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{what} spec {str(path)!r}: the top level must be a mapping of keys")
    return data


def load_spec(path: Path) -> SweepSpec:
    """A validated sweep spec from a YAML file: a relative scenario path, and a controller file in ``set`` or
    ``grid``, taken beside the spec where such a file exists there, and each ``{range: [kind]}`` replaced by
    the field's declared bounds (`with_ranges`)."""
    path = Path(path)
    data = read_spec(path, "sweep")
    if isinstance(data.get("scenario"), str) and not os.path.isabs(data["scenario"]):
        beside = path.parent / data["scenario"]  # a scenario path is relative to the spec
        if beside.suffix in (".yaml", ".yml") and beside.exists():
            data["scenario"] = str(beside.resolve())
    for key in ("control.controller", "control.preset"):  # a controller file too is relative to the spec
        if isinstance(data.get("set"), dict) and isinstance(data["set"].get(key), str):
            data["set"][key] = canonical(data["set"][key], path.parent)
        if isinstance(data.get("grid"), dict) and isinstance(data["grid"].get(key), list):
            data["grid"][key] = [canonical(v, path.parent) if isinstance(v, str) else v for v in data["grid"][key]]
    spec = validated(SweepSpec, data)
    if spec.random is not None and any("range" in d for d in spec.random.params.values()):
        base = base_scenario(spec)
        params = with_ranges(spec.random.params, lambda key: scenario_bounds(base, key), "random.params.")
        spec = validated(
            SweepSpec, {**spec.model_dump(by_alias=True), "random": {**spec.random.model_dump(), "params": params}}
        )
    return spec


def with_ranges(params: dict, bounds, where: str = "") -> dict:
    """``params`` with each ``{range: [kind]}`` replaced by ``{kind: [low, high]}``, the bounds the field
    declares (``bounds(key)``): a controller's own gains are searched over the range its author gave them."""
    out = {}
    for key, dist in params.items():
        kind, arg = next(iter(dist.items()))
        if kind != "range":
            out[key] = dist
            continue
        low, high = bounds(key)
        if arg[0] == "loguniform" and low <= 0:
            raise ConfigError(
                f"{where}{key}.range = [loguniform]: the field's range starts at {low:g}; loguniform needs low > 0"
            )
        out[key] = {arg[0]: [int(low), int(high)] if arg[0] == "integers" else [low, high]}
    return out


def scenario_bounds(base, key: str) -> tuple[float, float]:
    """The declared range of a scenario key: a controller option's (`vtfic.control.api.option_bounds`)
    or a scenario field's."""
    prefix = "control.options."
    if key.startswith(prefix):
        return option_bounds(base.control.controller, key[len(prefix) :])
    return field_bounds(Scenario, key)


# -- runs ---------------------------------------------------------------------------------------------------
def run_id(index: int, total: int) -> str:
    """The id of run ``index`` of ``total``: the index zero-padded to the width of the largest index."""
    return str(index).zfill(max(1, len(str(max(total - 1, 0)))))


def draw(spec: SweepSpec, index: int) -> dict:
    """The random values of run ``index`` (a generator seeded by the spec's seed and the index)."""
    if spec.random is None or not spec.random.params:
        return {}
    rng = np.random.default_rng(np.random.SeedSequence([spec.random.seed, index]))
    out = {}
    for key, dist in spec.random.params.items():
        kind, arg = next(iter(dist.items()))
        if kind == "uniform":
            out[key] = float(rng.uniform(arg[0], arg[1]))
        elif kind == "loguniform":
            out[key] = float(math.exp(rng.uniform(math.log(arg[0]), math.log(arg[1]))))
        elif kind == "integers":
            out[key] = int(rng.integers(int(arg[0]), int(arg[1]) + 1))
        elif kind == "range":  # a spec built in code, not by load_spec: its bounds were never looked up
            raise ConfigError(
                f"random.params.{key} = {dist!r}: the field's range is not resolved; build the spec with "
                "load_spec, or pass it through with_ranges first"
            )
        else:
            choice = arg[int(rng.integers(len(arg)))]
            out[key] = choice.item() if isinstance(choice, np.generic) else choice
    return out


def values(spec: SweepSpec, index: int) -> dict:
    """Swept key → value of run ``index``."""
    g = index // spec.samples
    point = {}
    for key in reversed(list(spec.grid)):  # mixed radix: the last key varies fastest, as a product's
        options = spec.grid[key]
        point[key] = options[g % len(options)]
        g //= len(options)
    return {**{k: point[k] for k in spec.grid}, **draw(spec, index)}


def base_scenario(spec: SweepSpec):
    """The spec's scenario with its ``plant`` and its fixed ``set`` overrides (validated): every run's base."""
    base = scenario(spec.scenario)
    if spec.plant is not None:
        base = base.with_plant(spec.plant)
    return base.replace(dict(spec.set)) if spec.set else base


def scenario_of(base, vals: dict):
    """The scenario of one run: the base with the run's swept values (validated as a whole)."""
    return base.replace(vals) if vals else base


def metric(metrics: dict, path: str) -> Any:
    """The value at the dotted ``path`` of a run's metrics; ``KeyError(path)`` where it is missing or names a
    section (a mapping) rather than a value."""
    node: Any = metrics
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(path)
        node = node[part]
    if isinstance(node, dict):
        raise KeyError(path)
    return node


PROBE_S = 0.05  # [s] simulated by the run whose metrics show which metric paths exist


def probe_metrics(scenario) -> dict:
    """The metrics of a 50 ms run of ``scenario``: which paths a spec may name.  Run through ``run_batch``,
    so that it also loads the batch kernels before any worker process forks."""
    short = (
        scenario.replace({"run.x_end": None, "run.duration": PROBE_S}) if scenario.duration() > PROBE_S else scenario
    )
    return sim_api.run_batch([short], workers=1)[0].metrics.to_json()


def check(spec: SweepSpec) -> None:
    """Validate what the model cannot: every grid point's scenario (with its first draw) and the metric
    paths (against a 50 ms run of the first scenario)."""
    base = base_scenario(spec)
    for g in range(max(1, spec.size() // spec.samples)):
        index = g * spec.samples
        try:
            scenario_of(base, values(spec, index))
        except ConfigError as exc:
            raise ConfigError(f"run {run_id(index, spec.size())} ({_describe(values(spec, index))}): {exc}") from None
    metrics = probe_metrics(scenario_of(base, values(spec, 0)))
    for path in spec.metrics:
        try:
            metric(metrics, path)
        except KeyError:
            raise ConfigError(
                f"metrics: {path!r} is not a number in metrics.json (top-level keys: {', '.join(sorted(metrics))})"
            ) from None


def _describe(vals: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in vals.items()) or "the base scenario"


DIE_ONCE_ENV = "VTFIC_SWEEP_DIE_ONCE"


def _die_once_for_tests(job: dict) -> None:
    """Test hook: with ``VTFIC_SWEEP_DIE_ONCE=DIR`` set, the worker that first takes the chunk holding run
    1 dies on the spot (``os._exit``), once (a marker file in DIR), so the retry path can be tested."""
    marker_dir = os.environ.get(DIE_ONCE_ENV)
    if not marker_dir or 1 not in job["indices"]:
        return
    marker = Path(marker_dir) / "died"
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.close(fd)
    os._exit(17)


def same_code_as_driver(driver_code: str, kind: str) -> None:
    """Refuse, in a worker, to run a ``kind`` (sweep, tune) whose driver runs other code (``driver_code``, its
    `code_sha256`): the rows or trials of two versions would be mixed."""
    if driver_code != code_sha256():
        raise ConfigError(
            f"this {kind}'s worker runs other vtfic code (code_sha256 {code_sha256()[:12]}…, the driver's "
            f"{driver_code[:12]}…): install the same vtfic on every node"
        )


def run_chunk(job: dict) -> list[dict]:
    """Rows of one chunk of runs (a task: module-level, so it pickles to a worker process or Ray).

    ``job``: the spec's dict, the run indices, the total, whether to return the runs themselves, the
    driver's `code_sha256` (refused if this worker's differs) and, optionally, ``workers`` for the chunk's
    batch (default 1: the chunk is one of a pool's tasks)."""
    return run_chunks([job], job.get("workers", 1))[0]


def run_chunks(jobs: list[dict], workers: int) -> list[list[dict]]:
    """`run_chunk` of every job, their runs in one `run_batch` on ``workers``: the reduced plants' compiled
    runs of every job in one batch, the rest in one process pool, so that the jobs' tails do not add up (the
    leaderboard's families, `run_together`).  Where a run raises inside the batch, each job is run again in
    a batch of its own, and within the job that raises again its runs one by one, to find it.  ``wall_s`` of
    a row: the seconds per run of its batch."""
    t0 = time.perf_counter()
    prepared = [_prepared(job) for job in jobs]
    ready = [sc for _, _, scs in prepared for _, sc in scs]
    try:
        batch = iter(sim_api.run_batch(ready, workers=workers))
        runs = [{index: next(batch) for index, _ in scs} for _, _, scs in prepared]
    except Exception:
        if len(jobs) > 1:  # one job's run raised: the others keep their batches
            return [run_chunks([job], workers)[0] for job in jobs]
        _, rows, scs = prepared[0]  # one run raised inside the batch: run them one by one to find it
        found: dict[int, Any] = {}
        for index, sc in scs:
            try:
                found[index] = sim_api.run_scenario(sc)
            except Exception as exc:
                rows[index]["error"] = f"{type(exc).__name__}: {exc}"
        runs = [found]
    wall = (time.perf_counter() - t0) / max(1, sum(len(job["indices"]) for job in jobs))
    return [_measured(job, spec, rows, found, wall) for job, (spec, rows, _), found in zip(jobs, prepared, runs)]


def _prepared(job: dict) -> tuple[SweepSpec, dict[int, dict], list[tuple[int, Any]]]:
    """A job's spec, its rows (each failed until measured) by run index, and the scenarios of the runs whose
    scenario validates, (index, scenario)."""
    _die_once_for_tests(job)
    same_code_as_driver(job["code_sha256"], "sweep")
    spec = SweepSpec(**job["spec"])
    base = base_scenario(spec)
    rows: dict[int, dict] = {}
    ready: list[tuple[int, Any]] = []
    for index in job["indices"]:
        vals = values(spec, index)
        rows[index] = {
            "run_id": run_id(index, job["total"]),
            "scenario_sha256": None,
            **vals,
            **dict.fromkeys(spec.metrics),
            "status": "failed",
            "error": None,
            "wall_s": None,
        }
        try:
            sc = scenario_of(base, vals)
        except Exception as exc:  # a draw the scenario refuses: this run fails, the others go on
            rows[index]["error"] = f"{type(exc).__name__}: {exc}"
            continue
        rows[index]["scenario_sha256"] = json_hash(sc.model_dump(mode="json"))
        ready.append((index, sc))
    return spec, rows, ready


def _measured(job: dict, spec: SweepSpec, rows: dict[int, dict], runs: dict[int, Any], wall: float) -> list:
    """A job's rows in its order, each with its run's metrics (``wall``: the seconds per run of the batch)."""
    for index, run in runs.items():
        row = rows[index]
        failure = run.metrics.controller_failure
        if failure is not None:  # a controller of the API failed: its message is the error
            row["error"] = failure["message"]
            continue
        measured = run.metrics.to_json()  # metric paths name its keys, as metrics.json holds them
        try:
            for path in spec.metrics:
                row[path] = metric(measured, path)
            row["status"], row["error"] = "ok", None
        except KeyError as exc:
            row["error"] = f"metric {exc.args[0]!r} missing from this run's metrics"
    for row in rows.values():
        row["wall_s"] = wall
    out = [rows[i] for i in job["indices"]]
    if job.get("keep_runs"):
        return [{"row": row, "run": runs.get(i)} for i, row in zip(job["indices"], out)]
    return out


# -- engines ------------------------------------------------------------------------------------------------
RETRIES = 3  # a chunk whose worker process dies is run again, at most this many times


def _local(jobs: list[dict], workers: int) -> Iterator[list]:
    """Chunks on ``workers`` forked processes, as they finish.  A worker that dies (killed, out of
    memory) breaks the pool: the chunks without a result go to a fresh pool, up to RETRIES times.

    Fewer chunks than workers (a small sweep, or the leaderboard's families of a few MuJoCo runs in one
    chunk each) run here one after another, each chunk's batch on every worker (`run_batch`: threads for
    the reduced plants' compiled loops, processes for the rest), so that no core idles."""
    if workers <= 1 or len(jobs) < workers:
        for job in jobs:
            yield run_chunk({**job, "workers": workers})
        return
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    todo = list(range(len(jobs)))
    tries = dict.fromkeys(todo, 0)
    while todo:
        with ProcessPoolExecutor(min(workers, len(todo)), mp_context=ctx) as pool:
            futures = {pool.submit(run_chunk, jobs[k]): k for k in todo}
            broken = False
            while futures and not broken:
                finished, _ = wait(futures, return_when=FIRST_COMPLETED)
                for fut in finished:
                    k = futures.pop(fut)
                    try:
                        rows = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    todo.remove(k)
                    yield rows
        for k in todo:
            tries[k] += 1
            if tries[k] > RETRIES:
                raise RuntimeError(
                    f"chunk of runs {jobs[k]['indices'][0]}…{jobs[k]['indices'][-1]}: its worker "
                    f"died {RETRIES + 1} times"
                )


LOCAL_RAY: dict[str, Any] = dict(
    include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False, configure_logging=False
)
#: Ray on Linux advertises the machine's routable address and binds its gRPC servers on every interface;
#: with "clusters" off it takes the loopback address and binds there only (checked in tests/test_sweep.py)
LOCAL_ONLY_ENV = ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


def ray_init(address: str, workers: int) -> bool:
    """Connect to Ray; returns whether this call started the instance.  ``auto`` starts a local instance
    on 127.0.0.1 only (Ray's dashboard and job API are unauthenticated): node address, GCS, raylet,
    workers and object transfer all listen on the loopback, the dashboard is off.  ``HOST:PORT`` joins a
    running cluster."""
    if address != "auto" and ":" not in address:
        raise ConfigError(f"--ray {address!r}: expected auto or HOST:PORT")
    if address == "auto":
        name, value = LOCAL_ONLY_ENV
        os.environ[name] = value  # read by ray at import, and by the processes it starts
        if "ray._private.ray_constants" in sys.modules:  # (a plain ModuleType to mypy: cast)
            cast(Any, sys.modules["ray._private.ray_constants"]).ENABLE_RAY_CLUSTER = False
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'vtfic[ray]'") from None
    if ray.is_initialized():
        return False
    if address == "auto":
        ray.init(num_cpus=workers, **LOCAL_RAY)
    else:
        ray.init(address=address, log_to_driver=False)
    return True


def ray_get(refs):
    """``ray.get(refs)``, with a task's `ConfigError` raised as itself: Ray wraps a task's exception in a
    ``RayTaskError`` whose message carries the worker's traceback, and bad input must reach the user as one
    line."""
    import ray

    try:
        return ray.get(refs)
    except ray.exceptions.RayTaskError as error:
        if isinstance(error.cause, ConfigError):
            raise error.cause from None
        raise


def _ray(jobs: list[dict]) -> Iterator[list]:
    import ray

    task = ray.remote(max_retries=3, retry_exceptions=False)(run_chunk)
    pending = [task.remote(job) for job in jobs]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            yield ray_get(ref)


# -- the sweep ----------------------------------------------------------------------------------------------
def _chunk_name(indices: list[int], total: int) -> str:
    return f"{run_id(indices[0], total)}-{run_id(indices[-1], total)}.json"


def _done_rows(out: Path, code: str) -> tuple[dict[str, dict], int]:
    """The rows of the stored chunks that ``code`` made, by run id, and how many rows were dropped (their
    chunk files deleted) because other code made them."""
    rows: dict[str, dict] = {}
    stale = 0
    for path in sorted((out / "chunks").glob("*.json")):
        chunk = json.loads(path.read_text())
        if chunk.get("code_sha256") != code:
            stale += len(chunk["rows"])
            path.unlink()
            continue
        for row in chunk["rows"]:
            rows[row["run_id"]] = row
    return rows, stale


def _resolved_text(spec: SweepSpec) -> str:
    return yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False)


def run(
    spec: SweepSpec,
    out: Path,
    workers: int | None = None,
    ray: str | None = None,
    progress: Callable[[int, int, int], None] | None = None,
    plots: tuple[str, ...] = (),
) -> dict:
    """Run (or resume) a sweep into ``out``; returns {"runs", "failed", "done_before", "stale", "wall_s"}
    (``stale``: stored runs made by other code, done again).

    ``progress(done, failed, total)`` after every chunk; ``plots``: the figures to draw
    (`plot_requests`; none by default)."""
    workers = workers or (os.cpu_count() or 1)
    sw = _begin(spec, Path(out), plots)
    if progress:
        progress(len(sw.done), sw.failed, sw.total)
    started_ray = ray_init(ray, workers) if ray is not None else False
    try:
        results = _ray(sw.jobs) if ray is not None else _local(sw.jobs, workers)
        _collect(results, spec, sw.out, sw.total, sw.code, sw.done, sw.failed, progress)
    finally:
        if started_ray:
            import ray as ray_module

            ray_module.shutdown()
    return _end(sw)


#: the most runs `run_together` batches at once: their runs and logs are held until the batch ends, and a
#: killed sweep redoes the batch it was in (the reduced robot's fast leaderboard is one batch of 187 runs)
TOGETHER_MAX = 256


def run_together(sweeps: list[tuple[SweepSpec, Path]], workers: int | None = None) -> list[dict]:
    """Run (or resume) several sweeps, each into its own directory as `run` would, their chunks batched
    together (`run_chunks`, whole chunks up to `TOGETHER_MAX` runs a batch) on ``workers`` (default: every
    core); `run`'s result for each.  For many small sweeps, such as the leaderboard's families: each sweep
    alone left a core idle at its end, and a family's one run of a plain-Python controller ran alone beside
    its compiled batch.  Each batch's chunks are stored as it ends, so a killed call resumes from there."""
    workers = workers or (os.cpu_count() or 1)
    begun = [_begin(spec, Path(out), ()) for spec, out in sweeps]
    pending = [(sw, job) for sw in begun for job in sw.jobs]
    while pending:
        size, take = 0, 0
        while take < len(pending) and (take == 0 or size + len(pending[take][1]["indices"]) <= TOGETHER_MAX):
            size += len(pending[take][1]["indices"])
            take += 1
        group, pending = pending[:take], pending[take:]
        for (sw, _), rows in zip(group, run_chunks([job for _, job in group], workers)):
            _collect(iter([rows]), sw.spec, sw.out, sw.total, sw.code, sw.done, sw.failed, None)
    return [_end(sw) for sw in begun]


@dataclass
class _Sweep:
    """A sweep between `_begin` and `_end`: its directory checked and claimed, its stored rows read."""

    spec: SweepSpec
    out: Path
    text: str
    requests: Any
    started: str
    code: str
    done: dict[str, dict]
    stale: int
    before: int
    total: int
    jobs: list[dict]
    failed: int
    t0: float


def _begin(spec: SweepSpec, out: Path, plots: tuple[str, ...]) -> _Sweep:
    """Check ``spec`` and the directory ``out`` (another spec's refused), claim it, read the rows this code
    made there before, and chunk the runs still to do into jobs."""
    t0 = time.perf_counter()
    text = _resolved_text(spec)
    old = out / SPEC_FILE
    if old.exists() and old.read_text() != text:
        raise ConfigError(
            f"--out {str(out)!r} holds a sweep of another spec ({SPEC_FILE} differs); use a new "
            "directory, or the same spec to resume"
        )
    requests = plot_requests(spec, plots)
    check(spec)
    out.mkdir(parents=True, exist_ok=True)
    (out / "chunks").mkdir(exist_ok=True)
    manifest = out / MANIFEST
    if manifest.exists():  # a finished sweep's manifest must not stand for a resumed one in progress
        manifest.unlink()
    write_atomic(old, text.encode())
    total = spec.size()
    started = utc_now()
    code = code_sha256()
    done, stale = _done_rows(out, code)
    todo = [i for i in range(total) if run_id(i, total) not in done]
    jobs = [
        {
            "spec": spec.model_dump(mode="json"),
            "indices": todo[k : k + spec.chunk],
            "total": total,
            "keep_runs": spec.keep == "run",
            "code_sha256": code,
        }
        for k in range(0, len(todo), spec.chunk)
    ]
    failed = sum(r["status"] != "ok" for r in done.values())
    return _Sweep(spec, out, text, requests, started, code, done, stale, len(done), total, jobs, failed, t0)


def _end(sw: _Sweep) -> dict:
    """Write a finished sweep's tables, summary and manifest; `run`'s result."""
    rows = [sw.done[run_id(i, sw.total)] for i in range(sw.total)]
    failed = sum(r["status"] != "ok" for r in rows)
    _write_tables(sw.out, sw.spec, rows)
    write_summary(sw.out, sw.spec, rows, sw.requests)
    write_manifest(sw.out, "sweep", sw.text, sw.started, {"runs": sw.total, "failed": failed}, skip=("chunks", "runs"))
    return {
        "runs": sw.total,
        "failed": failed,
        "done_before": sw.before,
        "stale": sw.stale,
        "wall_s": time.perf_counter() - sw.t0,
    }


def _collect(
    results: Iterator[list], spec: SweepSpec, out: Path, total: int, code: str, done: dict, failed: int, progress
) -> None:
    """Store each finished chunk's rows (and kept run directories) as it arrives."""
    for chunk in results:
        if spec.keep == "run":
            for item in chunk:
                if item["run"] is not None:
                    write_run_dir(item["run"], out / "runs" / item["row"]["run_id"])
            chunk = [item["row"] for item in chunk]
        ids = [int(r["run_id"]) for r in chunk]
        write_json(out / "chunks" / _chunk_name(ids, total), {"code_sha256": code, "rows": chunk})
        for r in chunk:
            done[r["run_id"]] = r
            failed += r["status"] != "ok"
        if progress:
            progress(len(done), failed, total)


def columns(spec: SweepSpec) -> list[str]:
    """The columns of ``runs.csv`` and ``runs.parquet`` in order: ``run_id``, ``scenario_sha256``, the swept
    keys, the metrics, then ``status``, ``error`` and ``wall_s``."""
    return list(ROW_FIXED) + spec.swept + list(spec.metrics) + list(ROW_TAIL)


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _write_tables(out: Path, spec: SweepSpec, rows: list[dict]) -> None:
    cols = columns(spec)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for r in rows:
        writer.writerow([_csv_value(r.get(c)) for c in cols])
    write_atomic(out / "runs.csv", buf.getvalue().encode())
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows])
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    write_atomic(out / "runs.parquet", sink.getvalue().to_pybytes())


def plot_requests(spec: SweepSpec, texts: tuple[str, ...]) -> list[tuple[str, ...]]:
    """The figures ``--plot`` asks for, checked against the spec: ``(METRIC, KEY)`` for a metric against a
    swept key, ``(METRIC, X, Y)`` for a heat map; ``all`` stands for every metric against every swept key.
    Nothing is drawn unless asked for: the leaderboard's sweeps once drew 252 such PNGs that no report showed."""
    out: list[tuple[str, ...]] = []
    for text in texts:
        if text == "all":
            out += [(m, k) for m in spec.metrics for k in spec.swept]
            continue
        parts = tuple(text.split(":"))
        if len(parts) not in (2, 3):
            raise ConfigError(f"--plot {text!r}: expected METRIC:KEY, METRIC:X:Y or all")
        if parts[0] not in spec.metrics:
            raise ConfigError(
                f"--plot {text!r}: {parts[0]!r} is not one of the spec's metrics ({', '.join(spec.metrics)})"
            )
        for k in parts[1:]:
            if k not in spec.swept:
                raise ConfigError(f"--plot {text!r}: {k!r} is not a swept key ({', '.join(spec.swept) or 'none'})")
        out.append(parts)
    return list(dict.fromkeys(out))


def write_manifest(out: Path, kind: str, spec_text: str, started: str, counts: dict, skip: tuple[str, ...]) -> None:
    """``manifest.json`` of a sweep or tune directory, written last: its kind, the spec's SHA-256, the
    counts, versions, times, and every file's size and SHA-256 except those under the top-level names in
    ``skip`` (a kept run directory has its own manifest; chunks and studies are working state)."""
    files = {}
    for path in sorted(out.rglob("*")):
        rel = path.relative_to(out)
        if path.is_file() and path.name != MANIFEST and rel.parts[0] not in skip:
            files[rel.as_posix()] = {"bytes": path.stat().st_size, "sha256": sha256(path.read_bytes())}
    write_json(
        out / MANIFEST,
        {
            "format": 1,
            "kind": kind,
            "status": "complete",
            "spec_sha256": sha256(spec_text.encode()),
            **counts,
            "versions": versions(),
            "code_sha256": code_sha256(),
            "started": started,
            "ended": utc_now(),
            "files": files,
        },
    )
