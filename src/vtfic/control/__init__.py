"""vtfic.control — the controllers: validated parameters (pydantic), presets, the controller API and the
compiled step every controller runs on (numba; uncompiled under ``NUMBA_DISABLE_JIT=1``).

A robot can run this package alone: it imports no simulator, plotting or I/O.
"""

from . import api
from .controller import DIAGNOSTICS, Command, Measurement, VTFICController
from .params import (
    ContactModelParams,
    ControllerParams,
    FCACParams,
    FDFEParams,
    ImpactParams,
    ImpedanceParams,
    PredictorParams,
    SlopeParams,
    TriggerParams,
)
from .presets import PRESET_OPTIONS, PRESET_SUMMARY, preset

__all__ = [
    "Command",
    "Measurement",
    "VTFICController",
    "DIAGNOSTICS",
    "ContactModelParams",
    "ControllerParams",
    "FCACParams",
    "FDFEParams",
    "ImpactParams",
    "ImpedanceParams",
    "PredictorParams",
    "SlopeParams",
    "TriggerParams",
    "PRESET_OPTIONS",
    "PRESET_SUMMARY",
    "preset",
    "api",
]
