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
                 progress: Optional[Callable[[float], None]] = None) -> Run:
    built = build(scenario, plant)
    result = simulate(built.plant, built.controller, built.duration, built.target, progress)
    metrics = metrics_mod.compute(result, built.terrain, built.x_range, scenario.control.target_force,
                                  scenario.plant.k_e, step_of(scenario))
    run = Run(scenario, result, metrics, built.terrain)
    if out is not None:
        write_run_dir(run, Path(out))
    return run


def write_run_dir(run: Run, out: Path) -> None:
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
    write_run(out, sc.model_dump(mode="json"), run.metrics, run.result, figs)
