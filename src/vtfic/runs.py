"""Run directories: simulate a scenario and write what ``vtfic run`` writes (above ``sim`` and ``report``).

``sim`` only simulates and measures; this module adds the files: the manifest
first (``status: running``), then ``scenario.yaml``, ``metrics.json``,
``timeseries.csv`` and one force and one position figure per leg, each written
atomically, and the completed manifest last (:mod:`vtfic.sim.results`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

from .report import plots
from .sim.api import Run, run_scenario
from .sim.results import interrupt_run, start_run, write_run
from .sim.scenario import Scenario


def run_to_dir(scenario: Scenario, out: Path, plant: Optional[str] = None,
               progress: Optional[Callable[[float], None]] = None, video: Optional[Path] = None,
               backend: Optional[str] = None, observer=None) -> Run:
    """Simulate ``scenario`` and write its result directory ``out``; returns the run (``observer``:
    :func:`vtfic.sim.api.run_scenario`)."""
    out = Path(out)
    resolved = scenario if plant is None else scenario.with_plant(plant)
    manifest = start_run(out, resolved.model_dump(mode="json"))
    run = run_scenario(resolved, progress=progress, video=video, backend=backend, observer=observer)
    write_run_dir(run, out, manifest)
    return run


def run_hw_to_dir(scenario: Scenario, url: str, out: Path, realtime: bool = False,
                  hw_config: Optional[Path] = None, observer=None, linger: Optional[float] = None,
                  key: Optional[Path] = None, insecure: bool = False) -> Run:
    """The controller against the hardware at ``url`` (:mod:`vtfic.hw.connect`, with ``key`` and
    ``insecure`` for a UDP link) and the run directory ``out``, as for any plant; ``observer``: a live log
    (:class:`vtfic.mcap_log.LiveLog`)."""
    from .hw.connect import hardware
    from .hw.lockstep import run_against
    out = Path(out)
    sc = scenario.with_plant("hexapod")   # the controller's and the metrics' six-leg geometry
    with hardware(url, realtime, hw_config, key, insecure) as make_plant:
        manifest = start_run(out, sc.model_dump(mode="json"))
        try:
            run = run_against(sc, make_plant, observer, linger)
        except KeyboardInterrupt:   # a second Ctrl-C: the robot was stopped and the link closed; no results
            interrupt_run(out, manifest, "operator interrupt (a second Ctrl-C): quit at once, before any result")
            raise
    write_run_dir(run, out, manifest)
    return run


def write_run_dir(run: Run, out: Path, manifest: Optional[dict] = None) -> None:
    """Write a finished run's files into ``out`` (figures from the run's own resolved parameters)."""
    sc = run.scenario
    figs = {}
    for leg in run.result.leg_names if run.result.failure is None else ():   # a failed run: its data alone
        title = f"{sc.name}, {sc.control.preset}, {sc.speed:g} m/s — leg {leg}"
        figs[f"force_{leg}.png"] = plots.force_tracking(run.result, leg, title)
        figs[f"position_{leg}.png"] = plots.foot_position(run.result, leg, run.k_e, run.target_force, title)
    write_run(out, sc.model_dump(mode="json"), run.metrics, run.result, figs, manifest)
