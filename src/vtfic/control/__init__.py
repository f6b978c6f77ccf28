"""vtfic.control — pure controller code (numpy + pydantic parameters only).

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

__all__ = ["Command", "Measurement", "VTFICController", "DIAGNOSTICS", "ContactModelParams",
           "ControllerParams", "FCACParams", "FDFEParams", "ImpactParams", "ImpedanceParams",
           "PredictorParams", "SlopeParams", "TriggerParams", "PRESET_OPTIONS", "PRESET_SUMMARY",
           "preset", "api"]
