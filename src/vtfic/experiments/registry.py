"""Named experiments (``vtfic experiment NAME``) and the full reproduction (``vtfic reproduce``)."""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from pathlib import Path

from .. import __version__
from .. import leaderboard as lb
from ..analysis import stability
from ..analysis.tables.leaderboard import Leaderboard
from ..analysis.tables.reproduction import MUJOCO_KEYS, Meta, Reproduction
from ..analysis.tables.single_leg import StabilityTable
from ..control import ContactModelParams, ImpedanceParams
from ..report import plots
from ..report import reproduction as report
from ..report.leaderboard import ratio_grids
from ..report.sweep import heat_map
from ..validation import ConfigError
from . import claims, faults, hexapod, preview, redundancy, single_leg
from . import mujoco as mj


def leaderboard(fast: bool, progress, workers, plants: tuple[str, ...], out: Path) -> tuple[Leaderboard, dict]:
    """The leaderboard's fast set on ``plants`` (with ``fast``, the reproduction's own fast mode: the single
    slope with three presets on the reduced robot), into ``out/leaderboard/``."""
    if fast:
        plants, small = plants[:1], {"only": ("single-slope",), "presets": ("ic", "vtfic", "recommended")}
    else:
        small = {}
    res = lb.run(Path(out) / "leaderboard", plants, fast=True, workers=workers, progress=progress, **small)
    return res, {f"leaderboard_{plant}.png": heat_map(ratio_grids(res, plant)) for plant in res.plants}


#: name → (results key, description, function)
EXPERIMENTS: dict[str, tuple[str, str, Callable]] = {
    "single-slope": (
        "hexapod_single_slope",
        "six-leg robot, single slope, every preset × 4 speeds (Tables 2–3, Figs. 17–19)",
        hexapod.single_slope,
    ),
    "muddy-road": (
        "hexapod_muddy_road",
        "six-leg robot, muddy road with/without event trigger (Figs. 13–14)",
        hexapod.muddy_road,
    ),
    "multi-slope": (
        "hexapod_multi_slope",
        "six-leg robot, multi-slope course at 1 m/s (Table 4, Figs. 21–23)",
        hexapod.multi_slope,
    ),
    "literal-failure": (
        "literal_failure",
        "single leg: the paper-literal FDFE beside IC, and the flaw isolated",
        single_leg.literal_failure,
    ),
    "slope-table": (
        "slope_table",
        "single leg: every preset × speed × contact model on the single slope",
        single_leg.slope_table,
    ),
    "fcac": ("fcac", "single leg: FCAC comparison, 600 N step from zero (C8)", single_leg.fcac_comparison),
    "faults": (
        "faults",
        "six-leg robot: sensor, link and actuator faults, degraded modes, SIGKILL test "
        "(`vtfic experiment faults` runs every fault in every phase)",
        faults.faults_experiment,
    ),
    "preview": (
        "preview",
        "six-leg robot: terrain preview (map-preview) against the forward sensor's noise, latency and drift, "
        "and its faults (docs/preview.md)",
        preview.preview_experiment,
    ),
    "leaderboard": (
        "leaderboard",
        "every preset on the leaderboard's terrains, on the six-leg plants "
        "(`vtfic leaderboard --fast`; docs/leaderboard.md)",
        leaderboard,
    ),
    "redundancy": (
        "redundancy",
        "six-leg robot: the body monitor's calibration, fault isolation and "
        "false-detection sweep (docs/redundancy.md; not part of `vtfic reproduce`)",
        redundancy.redundancy_experiment,
    ),
}
#: experiments beyond the paper that `vtfic reproduce` leaves out (run them with `vtfic experiment NAME`)
BEYOND_REPRODUCTION = ("redundancy",)

STABILITY_PERIODS = (1e-3, 2e-3, 5e-3, 7e-3, 10e-3)


def stability_results(error: float = 600.0, power: float = 3.0) -> StabilityTable:
    """`vtfic.analysis.stability.analysis_table` for the default impedance and contact parameters at
    `STABILITY_PERIODS` [s] and gain 1, K_max at FCAC error ``error`` [N] and power ``power``."""
    return stability.analysis_table(ImpedanceParams(), ContactModelParams(), STABILITY_PERIODS, (1.0,), error, power)


def false_mode_changes(results: Reproduction) -> dict[str, int]:
    """Mode changes in the fault-free runs of every paper scenario and speed, per preset (should be 0); the
    muddy road's cases count for the preset before the comma of their label."""
    out: dict[str, int] = {}

    def add(name: str, count: int) -> None:
        out[name] = out.get(name, 0) + count

    for speed_row in results.hexapod_single_slope.table.values() if results.hexapod_single_slope else ():
        for name, ss_row in speed_row.items():
            add(name, ss_row.mode_changes)
    for name, ms_row in results.hexapod_multi_slope.table.items() if results.hexapod_multi_slope else ():
        add(name, ms_row.mode_changes)
    for label, mud_row in results.hexapod_muddy_road.cases.items() if results.hexapod_muddy_road else ():
        add(label.split(",")[0], mud_row.mode_changes)
    return out


#: six-leg experiments that also run on MuJoCo; their results key there is ``mujoco_…``
SIX_LEG = ("single-slope", "muddy-road", "multi-slope", "redundancy", "preview")
PLANT_CHOICES = ("hexapod", "mujoco", "both")


#: each step's wall time [s] in one warm `vtfic reproduce` on the 2-core EPYC (its ``meta.experiment_wall_s``,
#: 2026-12-25; the preview steps with preview-mpc's rows): the steps' relative sizes, for the ETA (`step_weights`)
STEP_WALL_S = {
    "single-slope (hexapod)": 2.7,
    "single-slope (mujoco)": 5.9,
    "muddy-road (hexapod)": 0.5,
    "muddy-road (mujoco)": 1.5,
    "multi-slope (hexapod)": 1.3,
    "multi-slope (mujoco)": 3.0,
    "literal-failure": 0.5,
    "slope-table": 1.3,
    "fcac": 1.0,
    "faults": 6.3,
    "preview (hexapod)": 14.9,
    "preview (mujoco)": 29.6,
    "mujoco backend": 12.2,
    "figures": 5.5,
}
#: the leaderboard runs every six-leg plant in one step: its share per plant [s] (the same machine, each plant's
#: families in one batch: `leaderboard.run(…, plants=(PLANT,), fast=True)` took 12.6–13.7 s on the reduced robot
#: and 44–51 s on MuJoCo, 2026-12-25)
LEADERBOARD_WALL_S = {"hexapod": 13.0, "mujoco": 50.0}
#: the same for ``--fast`` (one `vtfic reproduce --fast`, the same machine, 2026-12-25): its steps' sizes differ
#: from the full run's, above all the leaderboard's (three presets on the single slope of the first plant only:
#: 1.2 s, against 63 s in full), so the full run's weights gave a fast run ETAs of two to three times the time
#: it had left
STEP_WALL_S_FAST = {
    "single-slope (hexapod)": 2.2,
    "single-slope (mujoco)": 4.0,
    "muddy-road (hexapod)": 1.0,
    "muddy-road (mujoco)": 1.8,
    "multi-slope (hexapod)": 1.8,
    "multi-slope (mujoco)": 2.9,
    "literal-failure": 1.2,
    "slope-table": 2.3,
    "fcac": 0.8,
    "faults": 8.1,
    "preview (hexapod)": 8.5,
    "preview (mujoco)": 10.5,
    "leaderboard": 1.2,
    "mujoco backend": 12.2,
    "figures": 5.4,
}


def step_labels(names: list[str], plant: str) -> list[str]:
    """The steps ``run`` takes, in order, by the label of their "… done" progress message: one per experiment
    and six-leg plant, one for the MuJoCo backend's own section, one for the figures."""
    plants = {"hexapod": ("hexapod",), "mujoco": ("mujoco",), "both": ("hexapod", "mujoco")}[plant]
    labels = [step_label(name, pl) for name in names for pl in (plants if name in SIX_LEG else ("hexapod",))]
    return labels + (["mujoco backend"] if "mujoco" in plants else []) + ["figures"]


def step_label(name: str, plant: str) -> str:
    """An experiment's step on a plant, as its progress message names it."""
    return f"{name} ({plant})" if name in SIX_LEG else name


def step_count(names: list[str], plant: str) -> int:
    """How many "… done" progress messages ``run`` sends (`step_labels`)."""
    return len(step_labels(names, plant))


def step_weights(names: list[str], plant: str, fast: bool = False) -> list[float]:
    """Each step's expected share of the time, in order (`STEP_WALL_S`, `LEADERBOARD_WALL_S`; with ``fast``,
    `STEP_WALL_S_FAST`; a step they do not list counts as 2 s)."""
    if fast:
        return [STEP_WALL_S_FAST.get(label, 2.0) for label in step_labels(names, plant)]
    plants = ("hexapod", "mujoco") if plant == "both" else (plant,)
    board = sum(LEADERBOARD_WALL_S[p] for p in plants)
    return [board if label == "leaderboard" else STEP_WALL_S.get(label, 2.0) for label in step_labels(names, plant)]


def _run_experiments(
    names, out, fast, progress, workers, fault_matrix, six_leg_plants
) -> tuple[Reproduction, dict, dict]:
    """(results, figures, wall times) of the named experiments, on each six-leg plant asked for, and of the
    MuJoCo backend's own section where MuJoCo is one of them."""
    results, figures, walls = {}, {}, {}
    for name in names:
        key, _, fn = EXPERIMENTS[name]
        for pl in six_leg_plants if name in SIX_LEG else ("hexapod",):
            t1 = time.perf_counter()
            extra = {"matrix": fault_matrix} if name == "faults" else {}
            if name == "leaderboard":  # it runs on every six-leg plant itself
                extra = {"plants": six_leg_plants, "out": out}
            if name in SIX_LEG:
                extra["plant"] = pl
            rkey = MUJOCO_KEYS[key] if pl == "mujoco" else key
            results[rkey], figs = fn(fast=fast, progress=progress, workers=workers, **extra)
            label = step_label(name, pl)
            walls[label] = time.perf_counter() - t1
            figures.update(figs)
            if progress:
                progress(f"{label} done in {walls[label]:.1f} s")
    backend = None
    if "mujoco" in six_leg_plants:
        t1 = time.perf_counter()
        backend, figs = mj.backend(fast, progress, workers)
        figures.update(figs)
        clip_path = Path(out) / "figures" / "mj_clip_single_slope_vtfic_1mps.mp4"
        backend = backend.model_copy(update={"clip": mj.clip(clip_path)})
        walls["mujoco backend"] = time.perf_counter() - t1
        if progress:
            progress(f"mujoco backend done in {walls['mujoco backend']:.1f} s")
    return Reproduction(**results, mujoco_backend=backend), figures, walls


def run(
    names: list[str],
    out: Path,
    fast: bool = False,
    progress: Callable[[str], None] | None = None,
    command: str = "reproduce",
    workers: int | None = None,
    fault_matrix: bool = False,
    plant: str = "hexapod",
) -> Path:
    """Run the named experiments and write the report into ``out`` (``fault_matrix``: faults × phases).

    ``plant``: the six-leg experiments run on the reduced ``hexapod``, on ``mujoco``, or on ``both``
    (the report then has a MuJoCo column and the MuJoCo backend's own section).
    """
    if plant not in PLANT_CHOICES:
        raise ConfigError(f"plant = {plant!r}: must be one of {', '.join(PLANT_CHOICES)}")
    t0 = time.perf_counter()
    six_leg_plants = {"hexapod": ("hexapod",), "mujoco": ("mujoco",), "both": ("hexapod", "mujoco")}[plant]
    with plots.deferred():  # every figure is rendered at the end, on every core
        rep, figures, walls = _run_experiments(names, out, fast, progress, workers, fault_matrix, six_leg_plants)
    t1 = time.perf_counter()
    traces = plots.interactive(figures)
    figures = plots.render(figures, workers)
    walls["figures"] = time.perf_counter() - t1
    if progress:
        progress(f"figures done in {walls['figures']:.1f} s")
    rep.stability = stability_results()
    rep.claims = claims.verdicts(rep)
    rep.false_mode_changes = false_mode_changes(rep)
    if "mujoco" in six_leg_plants:
        rep.mujoco_claims = claims.verdicts(rep.on_mujoco())
        rep.mujoco_false_mode_changes = false_mode_changes(rep.on_mujoco())
    rep.meta = Meta(
        command=command,
        version=__version__,
        fast=fast,
        wall_s=time.perf_counter() - t0,
        experiment_wall_s=walls,
        python=platform.python_version(),
        machine=platform.machine(),
    )
    return report.write(out, rep, figures, traces)
