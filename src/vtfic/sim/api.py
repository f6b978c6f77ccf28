"""Run a scenario end to end: build, simulate, measure.  Writing a run directory is `vtfic.runs`."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import cast

from .. import kernels
from ..analysis import metrics as metrics_mod
from ..analysis.metrics import RunMetrics
from ..control.api import ControllerFailure
from ..parallel import parallel_map
from ..trajectory import Result
from ..validation import ConfigError
from . import compiled, mujoco_loop
from .runner import simulate
from .scenario import Built, Resolved, ResolvedView, Scenario, backend_of, build, one_compiled_loop


@dataclass
class Run(ResolvedView):
    """A finished run: the resolved scenario, its trajectory and its metrics."""

    resolved: Resolved
    result: Result
    metrics: RunMetrics

    @property
    def target_force(self) -> float:
        """The nominal target force F^d [N] of the run's resolved controller parameters."""
        return self.resolved.params.target_force


def step_of(scenario: Scenario) -> tuple[float, float, float] | None:
    """(t_step, F_before, F_after) of a step scenario, else None."""
    f0 = scenario.control.target_force
    if scenario.target_steps:
        st = sorted(scenario.target_steps, key=lambda s: s.time)[0]
        return st.time, f0, f0 + st.delta
    if scenario.run.initial_contact == "touching":
        return 0.0, 0.0, f0
    return None


def run_scenario(
    scenario: Scenario,
    plant: str | None = None,
    progress: Callable[[float], None] | None = None,
    video: Path | None = None,
    backend: str | None = None,
    observer=None,
) -> Run:
    """Build, simulate and measure a scenario.

    ``plant`` overrides the scenario's plant kind, ``backend`` its ``run.backend``;
    ``video`` (MuJoCo plant only): an MP4/GIF path; ``observer``: watches every period as it is
    computed (`vtfic.mcap_log.LiveLog`; the run then takes the reference loop, which has the hook).
    On the ``numpy`` backend in a process that compiles its kernels, the run happens in an uncompiled child
    process (`vtfic.kernels.uncompiled`), without ``progress``.
    """
    if backend_of(scenario, backend) == "numpy" and kernels.compiled():
        if observer is not None:
            raise ConfigError("an observed run on the numpy backend needs NUMBA_DISABLE_JIT=1 in this process")
        return kernels.uncompiled(run_scenario, scenario, plant, None, video, "numpy")
    built = build(scenario, plant, backend)
    if video is not None:
        if not built.plant.supports_video:
            raise ConfigError(
                f"--video {video}: only the mujoco plant renders video (plant = {built.scenario.plant.kind!r})"
            )
        built.plant.attach_video(Path(video))
    r = built.resolved
    if built.compiled_loop and observer is None:
        result = compiled.run_compiled(built.plant, built.controller, r, progress)
    elif (
        built.scenario.plant.kind == "mujoco"
        and built.faults is None
        and observer is None
        and mujoco_loop.loop_compiles(built.plant, built.controller)
    ):
        result = mujoco_loop.run_mujoco(built.plant, built.controller, r, progress)
    else:  # the reference loop (numpy, MuJoCo's exceptions to its compiled loop, every run with injected faults)
        result = simulate(built.plant, built.controller, r.duration, r.target, progress, built.faults, observer)
    return measure_run(built, result)


def measure_run(built: Built, result: Result) -> Run:
    """The run of a simulated trajectory: its metrics (and the plant's own) beside the resolved scenario."""
    r = built.resolved
    cp = r.params
    if result.failure is not None:  # a controller that failed: what happened, not metrics of a part-run
        return Run(
            r,
            result,
            RunMetrics(
                controller_failure=result.failure,
                periods_run=len(result.time),
                non_finite_commands=result.counters.get("non_finite_commands", 0),
            ),
        )
    metrics = metrics_mod.compute(
        result,
        r.terrain,
        r.x_range,
        cp.target_force,
        r.k_e,
        step_of(r.scenario),
        cp.impedance.velocity_limit,
        cp.safety.stroke,
    )
    extra = built.plant.extra_metrics()
    if result.stopped is not None:  # the run ended early: these metrics cover the periods before the stop
        extra["stopped"] = {
            **result.stopped,
            "periods_run": len(result.time),
            "metrics_cover": "the periods before the stop only",
        }
    metrics = RunMetrics.model_validate({**metrics.model_dump(exclude_unset=True), **extra}) if extra else metrics
    return Run(r, result, metrics)


def _run_one(scenario: Scenario) -> Run:
    return run_scenario(scenario)


def run_many(
    scenarios: list[Scenario], workers: int | None = None, progress: Callable[[str], None] | None = None
) -> list[Run]:
    """Run independent simulations, in parallel processes when ``workers`` > 1 (default: CPU count, ≤ 4).

    Results come back in the order of ``scenarios``; each run is deterministic, so the
    output does not depend on the number of workers.  In a process that compiles its kernels, the
    scenarios on the ``numpy`` backend go together to one uncompiled child process
    (`vtfic.kernels.uncompiled`), which runs them on ``workers`` processes of its own.
    """
    scenarios = list(scenarios)
    uncompiled = [i for i, sc in enumerate(scenarios) if backend_of(sc) == "numpy"] if kernels.compiled() else []
    if uncompiled:
        runs: list = [None] * len(scenarios)
        for i, run in zip(uncompiled, kernels.uncompiled(run_many, [scenarios[i] for i in uncompiled], workers)):
            runs[i] = run
        rest = [i for i in range(len(scenarios)) if runs[i] is None]
        for i, run in zip(rest, run_many([scenarios[i] for i in rest], workers, progress)):
            runs[i] = run
        return runs
    total = len(scenarios)

    def report(done: int) -> None:
        if progress and (done % 5 == 0 or done == total):
            progress(f"{done}/{total} runs")

    return parallel_map(_run_one, scenarios, workers, report)


def _expected_cost(sc: Scenario) -> float:
    """A run's rough cost for ordering a pool's work: its simulated time [s], four times as much for a
    controller whose step is plain Python (preview-mpc's 1.5× real time against MuJoCo's compiled loop's
    5–7×, 2-core EPYC)."""
    ref = sc.control.controller
    return sc.duration() * (1.0 if ref.builtin or ref.compiled else 4.0)


BATCH_GROUP = 256  # robots built and logged at a time (a six-leg robot's log is ~0.3 MB per simulated second)


def run_batch(
    scenarios: list[Scenario], workers: int | None = None, progress: Callable[[str], None] | None = None
) -> list[Run]:
    """Run many scenarios, the reduced-plant ones as batched compiled loops; results in input order.

    Scenarios may differ in anything (speed, terrain, seed, gains, plant kind, faults).  Those that are one
    compiled loop (leg or hexapod plant, ``numba`` backend, no ``faults:``) are built and run
    ``BATCH_GROUP`` at a time per plant kind, each group one compiled loop over its robots on ``workers``
    threads (default: every core).  The rest (MuJoCo, ``numpy``, injected faults, whose fault injector is
    Python, and a controller of the API with a plain-Python step, which holds the GIL in every period it is
    called back, so that robots of it on two threads take turns) go to `run_many`'s process pool.  Each result
    equals `run_scenario` of the same scenario exactly (``tests/test_batch.py``): a robot's loop is the single
    run's loop.
    """
    scenarios = list(scenarios)
    workers = workers if workers is not None else (os.cpu_count() or 1)
    out: list[Run | None] = [None] * len(scenarios)
    done = 0

    def report():
        if progress:
            progress(f"{done}/{len(scenarios)} runs")

    by_kind: dict[str, list[int]] = {}
    rest: list[int] = []
    for i, sc in enumerate(scenarios):
        ref = sc.control.controller
        if one_compiled_loop(sc) and (ref.builtin or ref.compiled):
            by_kind.setdefault(sc.plant.kind, []).append(i)
        else:
            rest.append(i)
    for idx in by_kind.values():
        for g in range(0, len(idx), BATCH_GROUP):
            part = idx[g : g + BATCH_GROUP]
            prepared = []
            for i in part:
                b = build(scenarios[i])
                try:
                    prepared.append((i, b, compiled.prepare(b.plant, b.controller, b.resolved)))
                except ControllerFailure:  # a controller of the API whose init failed: recorded as one run's
                    out[i] = measure_run(b, compiled.run_compiled(b.plant, b.controller, b.resolved))
            compiled.run_robots([robot for _, _, robot in prepared], workers)
            for i, b, robot in prepared:
                out[i] = measure_run(b, compiled.finish(robot, b.plant, b.controller))
            done += len(part)
            report()
    if rest:
        # the longest first, so that the pool does not end on one long run with the other workers idle
        rest.sort(key=lambda i: -_expected_cost(scenarios[i]))
        for i, run in zip(rest, run_many([scenarios[i] for i in rest], workers)):
            out[i] = run
        done += len(rest)
        report()
    return cast(list[Run], out)  # every index filled: each scenario is in by_kind or in rest
