"""The forward sensor's faults under ``map-preview``: how soon each is detected, and what it costs.

Each case runs the single slope with ``map-preview`` (`vtfic.control.map_preview`) and the forward sensor,
one ``preview-*`` fault (`vtfic.sim.faults.PREVIEW_FAULT_KINDS`) from ``onset`` to the end of the run.  Its
cost is the mean over the legs of dev_f against ``recommended`` without the sensor (the goal: at most
1.1×); its detection latency is the time from the onset to the first period in which RM distrusts the map
(``diag.preview_fault``), None where RM never does.  ``clean`` runs a noise-free sensor with 0.2 % slip,
the only setting in which the map is fed forward at all (docs/preview.md); with the default sensor every
leg stays reactive and no fault can cost anything.
"""

from __future__ import annotations

import numpy as np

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


def preview_faults(
    plant: str = "hexapod", speed: float = 2.0, onset: float = 0.15, clean: bool = True, workers: int | None = None
) -> dict[str, dict]:
    """Per case (``none``, ``recommended`` and each fault kind): ``cost`` (mean dev_f over recommended's),
    ``detected_s`` (RM's detection latency [s] or None), ``dev_f_RM_up_down`` [N] and ``preview_used_RM`` (the
    fraction of periods RM read the map)."""
    length = scenario("single-slope").replace({"speed": speed}).duration()
    faults = [{"kind": kind, "start": onset, "end": length + 1.0} for kind in PREVIEW_FAULT_KINDS]
    specs = [case(plant, speed, [], clean, preview=False), case(plant, speed, [], clean)]
    specs += [case(plant, speed, [f], clean) for f in faults]
    runs = run_many(specs, workers=workers)

    def mean_dev(run) -> float:
        return float(np.mean([d["all"] for d in run.metrics.dev_f.values()]))

    base = mean_dev(runs[0])
    out: dict[str, dict] = {}
    for name, run in zip(("recommended", "none", *PREVIEW_FAULT_KINDS), runs):
        diag = run.result.diagnostics
        rm = run.result.leg_names.index("RM")
        latency = None
        if "preview_fault" in diag and name not in ("recommended", "none"):
            hits = np.nonzero((run.result.time >= onset - 1e-12) & (diag["preview_fault"][:, rm] > 0))[0]
            latency = float(run.result.time[hits[0]] - onset) if hits.size else None
        out[name] = {
            "cost": mean_dev(run) / base,
            "detected_s": latency,
            "dev_f_RM_up_down": (run.metrics.dev_f["RM"]["upslope"], run.metrics.dev_f["RM"]["downslope"]),
            "preview_used_RM": float(np.mean(diag["preview_used"][:, rm])) if "preview_used" in diag else 0.0,
        }
    return out
