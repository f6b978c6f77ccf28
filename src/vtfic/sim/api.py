"""Run a scenario end to end: build, simulate, measure.  Writing a run directory is :mod:`vtfic.runs`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from ..analysis import metrics as metrics_mod
from ..trajectory import Result
from ..validation import ConfigError
from .runner import simulate
from .scenario import Resolved, ResolvedView, Scenario, build


@dataclass
class Run(ResolvedView):
    """A finished run: the resolved scenario, its trajectory and its metrics."""

    resolved: Resolved
    result: Result
    metrics: dict

    @property
    def target_force(self) -> float:
        return self.resolved.params.target_force


def step_of(scenario: Scenario) -> Optional[tuple[float, float, float]]:
    """(t_step, F_before, F_after) of a step scenario, else None."""
    f0 = scenario.control.target_force
    if scenario.target_steps:
        st = sorted(scenario.target_steps, key=lambda s: s.time)[0]
        return st.time, f0, f0 + st.delta
    if scenario.run.initial_contact == "touching":
        return 0.0, 0.0, f0
    return None


def run_scenario(scenario: Scenario, plant: Optional[str] = None,
                 progress: Optional[Callable[[float], None]] = None, video: Optional[Path] = None,
                 backend: Optional[str] = None) -> Run:
    """Build, simulate and measure a scenario.

    ``plant`` overrides the scenario's plant kind, ``backend`` its ``run.backend``;
    ``video`` (MuJoCo plant only): an MP4/GIF path.
    """
    built = build(scenario, plant, backend)
    if video is not None:
        if not built.plant.supports_video:
            raise ConfigError(f"--video {video}: only the mujoco plant renders video (plant = "
                              f"{built.scenario.plant.kind!r})")
        built.plant.attach_video(Path(video))
    r = built.resolved
    if built.faults is None and built.compiled_loop:
        from .compiled import run_compiled
        result = run_compiled(built.plant, built.controller, r, progress)
    else:   # the reference loop (numpy, MuJoCo, and every run with injected faults)
        result = simulate(built.plant, built.controller, r.duration, r.target, progress, built.faults)
    cp = r.params
    metrics = metrics_mod.compute(result, r.terrain, r.x_range, cp.target_force, r.k_e, step_of(r.scenario),
                                  cp.impedance.velocity_limit, cp.safety.stroke)
    metrics.update(built.plant.extra_metrics())
    return Run(r, result, metrics)


def _run_one(scenario: Scenario) -> Run:
    return run_scenario(scenario)


def run_many(scenarios: list[Scenario], workers: int | None = None,
             progress: Optional[Callable[[str], None]] = None) -> list[Run]:
    """Run independent simulations, in parallel processes when ``workers`` > 1 (default: CPU count, ≤ 4).

    Results come back in the order of ``scenarios``; each run is deterministic, so the
    output does not depend on the number of workers.
    """
    import multiprocessing as mp
    import os
    scenarios = list(scenarios)
    n = workers if workers is not None else min(4, os.cpu_count() or 1)
    if n <= 1 or len(scenarios) <= 1:
        out = []
        for i, sc in enumerate(scenarios):
            out.append(_run_one(sc))
            if progress:
                progress(f"{i + 1}/{len(scenarios)} runs")
        return out
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    with ctx.Pool(n) as pool:
        out = []
        for i, run in enumerate(pool.imap(_run_one, scenarios)):
            out.append(run)
            if progress and ((i + 1) % 5 == 0 or i + 1 == len(scenarios)):
                progress(f"{i + 1}/{len(scenarios)} runs")
        return out
