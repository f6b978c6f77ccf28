"""Run directories: simulate a scenario and write what ``vtfic run`` writes (above ``sim`` and ``report``).

``sim`` only simulates and measures; this module adds the files: the manifest
first (``status: running``), then ``scenario.yaml``, ``metrics.json`` and
``timeseries.parquet`` (``timeseries.csv`` with ``csv``), with ``plots`` the one
figure ``overview.png``, each written atomically, and the completed manifest last
(`vtfic.sim.results`).

Figures are opt-in: drawing them took most of a run's wall time (12 PNGs, 5 s of a 6 s run), and
the report, ``compare`` and Foxglove draw from the time series anyway.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .sim.api import Run, run_scenario
from .sim.results import interrupt_run, start_run, write_run
from .sim.scenario import Scenario


def run_to_dir(
    scenario: Scenario,
    out: Path,
    plant: str | None = None,
    progress: Callable[[float], None] | None = None,
    video: Path | None = None,
    backend: str | None = None,
    observer=None,
    plots: bool = False,
    csv: bool = False,
) -> Run:
    """Simulate ``scenario`` and write its result directory ``out``; returns the run (``observer``:
    `vtfic.sim.api.run_scenario`; ``plots``, ``csv``: `write_run_dir`)."""
    out = Path(out)
    resolved = scenario if plant is None else scenario.with_plant(plant)
    manifest = start_run(out, resolved.model_dump(mode="json"))
    run = run_scenario(resolved, progress=progress, video=video, backend=backend, observer=observer)
    write_run_dir(run, out, manifest, plots, csv)
    return run


def run_hw_to_dir(
    scenario: Scenario,
    url: str,
    out: Path,
    realtime: bool = False,
    hw_config: Path | None = None,
    observer=None,
    linger: float | None = None,
    key: Path | None = None,
    insecure: bool = False,
    plots: bool = False,
    csv: bool = False,
) -> Run:
    """The controller against the hardware at ``url`` (`vtfic.hw.connect`, with ``key`` and
    ``insecure`` for a UDP link) and the run directory ``out``, as for any plant; ``observer``: a live log
    (`vtfic.mcap_log.LiveLog`)."""
    # the hardware path's modules (python-can, canopen: 1.5 s of imports) only for a hardware run
    from .hw.connect import hardware  # noqa: PLC0415
    from .hw.lockstep import run_against  # noqa: PLC0415

    out = Path(out)
    sc = scenario.with_plant("hexapod")  # the controller's and the metrics' six-leg geometry
    with hardware(url, realtime, hw_config, key, insecure) as make_plant:
        manifest = start_run(out, sc.model_dump(mode="json"))
        try:
            run = run_against(sc, make_plant, observer, linger)
        except KeyboardInterrupt:  # a second Ctrl-C: the robot was stopped and the link closed; no results
            interrupt_run(out, manifest, "operator interrupt (a second Ctrl-C): quit at once, before any result")
            raise
    write_run_dir(run, out, manifest, plots, csv)
    return run


def write_run_dir(run: Run, out: Path, manifest: dict | None = None, plots: bool = False, csv: bool = False) -> None:
    """Write a finished run's files into ``out``: with ``plots`` the figure ``overview.png`` (from the run's
    own resolved parameters; a failed run gets its data alone), the time series as CSV with ``csv``."""
    sc = run.scenario
    figs = {}
    if plots and run.result.failure is None:
        from .report.plots import run_overview  # noqa: PLC0415  # matplotlib (0.5 s) only when a figure is asked for

        title = f"{sc.name}, {sc.control.controller.label}, {sc.speed:g} m/s"
        figs["overview.png"] = run_overview(run.result, run.k_e, run.target_force, title)
    write_run(out, sc.model_dump(mode="json"), run.metrics, run.result, figs, manifest, csv)
