"""The preview experiment's tables (`vtfic.experiments.preview`), as ``results.json`` stores them under
``preview`` (the reduced robot) and ``mujoco_preview``."""

from __future__ import annotations

from . import Table


class PreviewFigures(Table):
    """One run's preview figures on the single slope."""

    #: RM's dev_f on the upslope and the downslope [N]
    dev_f_RM_up_down: tuple[float, float]
    #: the six legs' mean dev_f over ``recommended``'s without the sensor [-]
    cost: float
    #: the fraction of periods in which RM read the map [-]
    preview_used_RM: float


class PreviewRow(PreviewFigures):
    """One setting of the forward sensor under ``map-preview`` (the first row: ``recommended`` without it)."""

    #: the setting, in words (``noise × 0.1``, ``latency 100 ms``, …)
    setting: str


class PreviewFaultRow(PreviewFigures):
    """One preview fault (or ``none``, ``recommended``) under ``map-preview`` with the clean sensor."""

    #: from the fault's onset to RM's first period distrusting the map [s]; None where it never did
    detected_s: float | None


class PreviewResults(Table):
    """Terrain preview on one plant: the robustness rows per speed and the preview faults (at 2 m/s)."""

    #: the six-leg plant (``hexapod`` or ``mujoco``)
    plant: str
    #: speed [m/s] → the rows, ``recommended`` without the sensor first
    robustness: dict[float, list[PreviewRow]]
    #: case → its row: ``recommended``, ``none`` (no fault) and each ``preview-*`` fault
    faults: dict[str, PreviewFaultRow]
    #: speed [m/s] → the stored MuJoCo bound's RM dev_f on the upslope and the downslope [N] (`vtfic.bound`;
    #: MuJoCo only, where a bound of the single slope at that speed is stored and current)
    bound_RM_up_down: dict[float, tuple[float, float]] = {}
