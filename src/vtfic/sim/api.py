"""Run a scenario end to end: build, simulate, compute metrics, optionally write the result directory."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from ..analysis import metrics as metrics_mod
from .runner import Result, simulate
from .scenario import Scenario, build


@dataclass
class Run:
    scenario: Scenario
    result: Result
    metrics: dict
    terrain: object


def step_of(scenario: Scenario) -> Optional[tuple[float, float, float]]:
    """(t_step, F_before, F_after) of a step scenario, else None."""
    f0 = scenario.control.target_force
    if scenario.target_steps:
        st = sorted(scenario.target_steps, key=lambda s: s.time)[0]
        return st.time, f0, f0 + st.delta
    if scenario.run.initial_contact == "touching":
        return 0.0, 0.0, f0
    return None


def run_scenario(scenario: Scenario, out: Optional[Path] = None, plant: Optional[str] = None,
                 progress: Optional[Callable[[float], None]] = None, video: Optional[Path] = None) -> Run:
    """Build, simulate and measure a scenario; ``video`` (MuJoCo plant only): an MP4/GIF path."""
    built = build(scenario, plant)
    if video is not None:
        if not hasattr(built.plant, "attach_video"):
            from ..validation import ConfigError
            raise ConfigError(f"--video {video}: only the mujoco plant renders video (plant = "
                              f"{built.scenario.plant.kind!r})")
        built.plant.attach_video(Path(video))
    manifest = None
    if out is not None:
        from .results import start_run
        manifest = start_run(Path(out), built.scenario.model_dump(mode="json"))
    result = simulate(built.plant, built.controller, built.duration, built.target, progress, built.faults)
    cp = built.controller.params
    metrics = metrics_mod.compute(result, built.terrain, built.x_range, scenario.control.target_force,
                                  built.plant.k_e, step_of(scenario), cp.impedance.velocity_limit, cp.safety.stroke)
    if hasattr(built.plant, "closure_stats"):
        metrics["loop_closure_m"] = built.plant.closure_stats()
    run = Run(built.scenario, result, metrics, built.terrain)
    if out is not None:
        write_run_dir(run, Path(out), manifest)
    return run


def write_run_dir(run: Run, out: Path, manifest: Optional[dict] = None) -> None:
    from ..report import plots
    from .results import write_run
    sc = run.scenario
    figs = {}
    for leg in run.result.leg_names:
        figs[f"force_{leg}.png"] = plots.force_tracking(
            run.result, leg, f"{sc.name}, {sc.control.preset}, {sc.speed:g} m/s — leg {leg}")
        figs[f"position_{leg}.png"] = plots.foot_position(
            run.result, leg, sc.plant.k_e, sc.control.target_force,
            f"{sc.name}, {sc.control.preset}, {sc.speed:g} m/s — leg {leg}")
    write_run(out, sc.model_dump(mode="json"), run.metrics, run.result, figs, manifest)


@dataclass(frozen=True)
class RunSpec:
    """One simulation of a batch: a scenario name or path, ``--set`` strings, nested overrides."""

    scenario: str
    sets: tuple[str, ...] = ()
    overrides: tuple[tuple[str, object], ...] = ()   # (dotted key, value)

    def load(self) -> Scenario:
        from .scenario import load_scenario
        from ..validation import merge, nest
        extra: dict = {}
        for key, value in self.overrides:
            extra = merge(extra, nest(key, value))
        return load_scenario(self.scenario, self.sets, **extra)


def _run_spec(spec: RunSpec) -> Run:
    return run_scenario(spec.load())


def run_many(specs: list[RunSpec], workers: int | None = None,
             progress: Optional[Callable[[str], None]] = None) -> list[Run]:
    """Run independent simulations, in parallel processes when ``workers`` > 1 (default: CPU count, ≤ 4).

    Results come back in the order of ``specs``; each run is deterministic, so the
    output does not depend on the number of workers.
    """
    import multiprocessing as mp
    import os
    specs = list(specs)
    for spec in specs:  # reject bad input before starting any process
        spec.load()
    n = workers if workers is not None else min(4, os.cpu_count() or 1)
    if n <= 1 or len(specs) <= 1:
        out = []
        for i, spec in enumerate(specs):
            out.append(_run_spec(spec))
            if progress:
                progress(f"{i + 1}/{len(specs)} runs")
        return out
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    with ctx.Pool(n) as pool:
        out = []
        for i, run in enumerate(pool.imap(_run_spec, specs)):
            out.append(run)
            if progress and (i + 1) % 5 == 0 or (progress and i + 1 == len(specs)):
                progress(f"{i + 1}/{len(specs)} runs")
        return out
