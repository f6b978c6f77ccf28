"""Terrain preview on the six-leg plants (``vtfic experiment preview``, docs/preview.md): where preview helps,
where it stops, and the sensor's faults.

**Robustness** (`robustness`): ``map-preview`` with the forward sensor against ``recommended`` without it, on the
single slope, over the sensor's settings one at a time: the depth camera's noise scaled from 0 to 3× its
default, the latency, and the odometry's drift (slip), each from the clean sensor (`CLEAN`), and the default
sensor itself; then ``preview-mpc`` with the default, the clean and the worst sensor (`MPC_ROWS`).  Each row gives RM's
dev_f on the slope, the six legs' mean against ``recommended``'s and the fraction of periods RM read the map:
where the map is too noisy to trust, the legs stay reactive and map-preview costs nothing (ratio 1); preview
must never do worse than that.

**Faults** (`preview_faults`):

each case runs the single slope with ``map-preview`` (`vtfic.control.map_preview`) and the forward sensor,
one ``preview-*`` fault (`vtfic.sim.faults.PREVIEW_FAULT_KINDS`) from ``onset`` to the end of the run.  Its
cost is the mean over the legs of dev_f against ``recommended`` without the sensor (the goal: at most
1.1×); its detection latency is the time from the onset to the first period in which RM distrusts the map
(``diag.preview_fault``), None where RM never does.  ``clean`` runs a noise-free sensor with 0.2 % slip,
the only setting in which the map is fed forward at all (docs/preview.md); with the default sensor every
leg stays reactive and no fault can cost anything.
"""

from __future__ import annotations

import numpy as np

from .. import bound as bounds
from ..analysis.tables.preview import PreviewFaultRow, PreviewResults, PreviewRow
from ..sim.api import run_many
from ..sim.faults import PREVIEW_FAULT_KINDS
from ..sim.scenario import Scenario, scenario

CONTROLLER = "vtfic.control.map_preview:MapPreview"
#: a noise-free sensor and good odometry (the setting in which the map is read)
CLEAN = {
    "sensors.preview.noise_a_mm": 0.001,
    "sensors.preview.noise_b_mm": 0.0,
    "sensors.preview.lateral_noise": 0.0,
    "sensors.preview.odometry_slip": 0.002,
    "sensors.preview.odometry_std": 0.002,
}


def case(plant: str, speed: float, faults: list[dict], clean: bool, preview: bool = True) -> Scenario:
    """The single slope on ``plant`` at ``speed`` [m/s] with ``faults``: ``map-preview`` and the sensor, or
    (``preview`` False) ``recommended`` without them."""
    edits: dict = {"speed": speed, "plant.kind": plant, "faults": faults}
    if preview:
        edits |= {"control.preset": CONTROLLER, "sensors.preview.enabled": True, **(CLEAN if clean else {})}
    else:
        edits["control.preset"] = "recommended"
    return scenario("single-slope").replace(edits)


def fault_specs(plant: str, speed: float, onset: float = 0.15, clean: bool = True) -> list[Scenario]:
    """``recommended`` without the sensor, ``map-preview`` without a fault, then one run per `PREVIEW_FAULT_KINDS`,
    each fault from ``onset`` [s] to the end."""
    length = scenario("single-slope").replace({"speed": speed}).duration()
    faults = [{"kind": kind, "start": onset, "end": length + 1.0} for kind in PREVIEW_FAULT_KINDS]
    return [case(plant, speed, [], clean, preview=False), case(plant, speed, [], clean)] + [
        case(plant, speed, [f], clean) for f in faults
    ]


def figures(run, reference: float, onset: float | None = None) -> dict:
    """A run's row: ``cost`` (its six legs' mean dev_f over ``reference`` [N]), ``dev_f_RM_up_down`` [N],
    ``preview_used_RM`` (the fraction of periods RM read the map) and ``detected_s``: given a fault's ``onset``
    [s], RM's detection latency [s], None where RM never distrusted the map (and without an onset)."""
    diag = run.result.diagnostics
    rm = run.result.leg_names.index("RM")
    detected = None
    if onset is not None and "preview_fault" in diag:
        hits = np.nonzero((run.result.time >= onset - 1e-12) & (diag["preview_fault"][:, rm] > 0))[0]
        detected = float(run.result.time[hits[0]] - onset) if hits.size else None
    return {
        "cost": _mean_dev(run) / reference,
        "dev_f_RM_up_down": (run.metrics.dev_f["RM"]["upslope"], run.metrics.dev_f["RM"]["downslope"]),
        "preview_used_RM": float(np.mean(diag["preview_used"][:, rm])) if "preview_used" in diag else 0.0,
        "detected_s": detected,
    }


def _fault_rows(runs, onset: float) -> dict[str, dict]:
    """`fault_specs`' runs as rows: ``recommended``, ``none`` and each fault kind, costs against the first."""
    reference = _mean_dev(runs[0])
    names = ("recommended", "none", *PREVIEW_FAULT_KINDS)
    return {name: figures(run, reference, onset if k >= 2 else None) for k, (name, run) in enumerate(zip(names, runs))}


def preview_faults(
    plant: str = "hexapod", speed: float = 2.0, onset: float = 0.15, clean: bool = True, workers: int | None = None
) -> dict[str, dict]:
    """Per case (``recommended``, ``none`` and each fault kind): its `figures`, the cost against recommended's."""
    return _fault_rows(run_many(fault_specs(plant, speed, onset, clean), workers=workers), onset)


#: the sensor's default depth noise: σ(d) = a + b·(d − d₀)², and the lateral σ_l = c·d (`PreviewSensorSpec`)
NOISE_DEFAULTS = {"noise_a_mm": 2.4, "noise_b_mm": 6.6, "lateral_noise": 0.0022}


def scaled_noise(k: float) -> dict:
    """The sensor's depth and lateral noise at ``k`` times their defaults, as scenario edits."""
    return {f"sensors.preview.{key}": v * k for key, v in NOISE_DEFAULTS.items()}


#: the rows of ``preview-mpc`` (`vtfic.control.preview_mpc`) after map-preview's: (label, sensor edits): the
#: default and the clean sensor, then the worst sensor of issue 23's goal, one setting at a time
MPC_ROWS: tuple[tuple[str, dict], ...] = (
    ("preview-mpc, default sensor", {}),
    ("preview-mpc, clean sensor", CLEAN),
    ("preview-mpc, noise × 3", scaled_noise(3.0)),
    ("preview-mpc, clean, latency 100 ms", CLEAN | {"sensors.preview.latency_ms": 100.0}),
    (
        "preview-mpc, clean, drift 3 %",
        CLEAN | {"sensors.preview.odometry_slip": 0.03, "sensors.preview.odometry_std": 0.03},
    ),
)


def settings_grid(fast: bool) -> list[tuple[str, dict]]:
    """(label, sensor edits) of the robustness rows: the default sensor, the clean one, the noise scaled, the
    latency and the drift (each from the clean sensor)."""
    scales = (0.001, 0.01, 1.0, 3.0) if fast else (0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0)
    rows: list[tuple[str, dict]] = [("default sensor", {}), ("clean sensor, 0.2 % slip", dict(CLEAN))]
    for k in scales:
        rows.append((f"noise × {k:g}", CLEAN | scaled_noise(k)))
    for ms in (100.0,) if fast else (100.0, 200.0):
        rows.append((f"latency {ms:g} ms", CLEAN | {"sensors.preview.latency_ms": ms}))
    for slip in (0.01, 0.03):
        rows.append(
            (
                f"drift {100 * slip:g} %",
                CLEAN | {"sensors.preview.odometry_slip": slip, "sensors.preview.odometry_std": slip},
            )
        )
    return rows


def robustness_specs(plant: str, speed: float, fast: bool = False) -> list[Scenario]:
    """``recommended`` without the sensor, then ``map-preview`` with the sensor at each `settings_grid` row,
    then ``preview-mpc`` at each `MPC_ROWS` row."""
    base = scenario("single-slope").replace({"speed": speed, "plant.kind": plant})
    return (
        [base.replace({"control.preset": "recommended"})]
        + [
            base.replace({"control.preset": CONTROLLER, "sensors.preview.enabled": True, **edits})
            for _, edits in settings_grid(fast)
        ]
        + [
            base.replace({"control.preset": "preview-mpc", "sensors.preview.enabled": True, **edits})
            for _, edits in MPC_ROWS
        ]
    )


def robustness(plant: str, speed: float, fast: bool = False, workers: int | None = None) -> list[dict]:
    """The robustness rows (module docstring) on ``plant`` at ``speed`` [m/s], each its `figures` with its
    ``setting``: ``recommended`` without the sensor first, then one per `settings_grid` row."""
    return _labelled(run_many(robustness_specs(plant, speed, fast), workers=workers), fast)


def _labelled(runs, fast: bool) -> list[dict]:
    labels = ["recommended, no sensor", *(g[0] for g in settings_grid(fast)), *(m[0] for m in MPC_ROWS)]
    reference = _mean_dev(runs[0])
    rows = [figures(run, reference) | {"setting": label} for label, run in zip(labels, runs)]
    for row in rows:
        del row["detected_s"]
    return rows


def _mean_dev(run) -> float:
    """The six legs' mean dev_f over the run [N]."""
    return float(np.mean([d["all"] for d in run.metrics.dev_f.values()]))


def preview_experiment(fast: bool = False, progress=None, workers: int | None = None, plant: str = "hexapod"):
    """The preview section's table (`PreviewResults`): the robustness rows at 2 m/s (and 1 m/s unless ``fast``,
    with more noise levels) and the faults at 2 m/s, in one batch of runs; on MuJoCo the stored bound's RM
    figures beside them; no figures."""
    speeds = (2.0,) if fast else (1.0, 2.0)
    onset = 0.15
    groups = [robustness_specs(plant, v, fast) for v in speeds] + [fault_specs(plant, 2.0, onset)]
    runs = run_many([sc for group in groups for sc in group], workers=workers)
    parts, at = [], 0
    for group in groups:
        parts.append(runs[at : at + len(group)])
        at += len(group)
    if progress:
        progress(f"preview ({plant}): {len(runs)} runs")
    bound = bounds.single_slope_rm(speeds) if plant == "mujoco" else {}
    return (
        PreviewResults(
            plant=plant,
            robustness={v: [PreviewRow(**r) for r in _labelled(part, fast)] for v, part in zip(speeds, parts)},
            faults={k: PreviewFaultRow(**v) for k, v in _fault_rows(parts[-1], onset).items()},
            bound_RM_up_down=bound,
        ),
        {},
    )
