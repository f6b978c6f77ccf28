"""The plant protocol shared by every plant, and the control-period check."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from ..interfaces import Command, Measurement
from ..validation import ConfigError


class Plant(Protocol):
    """Anything that turns commands into measurements: the reduced plants, MuJoCo, compiled plants.

    ``dt`` is the integration step [s]; ``leg_names`` names the leg axis; ``k_e`` is
    the ground stiffness the plant simulates [N/m]; ``stroke_hits`` counts the
    integration steps a leg spent against an end stop; ``faults`` is the plant-side
    fault state (`PlantFaults`) the fault injector sets.  ``reset()`` returns
    the first measurement; ``step(command, period)`` advances by one control period
    (a whole number of ``dt``) and returns the next one.  ``signals()`` gives
    plant-side values to log (true terrain height under each foot, foot x, …) as
    arrays of the leg shape; ``close()`` runs the end-of-run checks and writes any
    outputs; ``extra_metrics()`` adds plant-specific metrics; ``supports_video``
    says whether ``attach_video(path)`` renders the run.  ``body_inertia`` is the
    six-leg body's (roll, pitch) inertia about its centre of mass [kg·m²] for the
    controller's body equations (`vtfic.control.redundancy`), None without a body;
    ``leg_mass`` the mass that moves with each foot relative to the body [kg];
    ``contact_depth`` the wheel contacts' depth below the centre of mass [m].
    """

    dt: float
    leg_names: tuple[str, ...]
    k_e: float
    stroke_hits: int
    faults: PlantFaults
    supports_video: bool
    body_inertia: tuple[float, float] | None
    leg_mass: float
    contact_depth: float

    def reset(self) -> Measurement:
        """Reset to the initial state; returns the first measurement."""
        ...

    def step(self, command: Command, period: float) -> Measurement:
        """Advance by one control ``period`` [s] (a whole number of ``dt``) under ``command``; returns the next
        measurement."""
        ...

    def signals(self) -> dict:
        """Plant-side values to log (true terrain height under each foot, foot x, …), arrays of the leg shape."""
        ...

    def close(self) -> None:
        """Run the end-of-run checks and write any outputs."""
        ...

    def extra_metrics(self) -> dict:
        """Plant-specific metrics, added to the run's."""
        ...


class PlantBase:
    """Defaults of the optional parts of `Plant`: nothing to close, no extra metrics, no video."""

    supports_video = False
    body_inertia: tuple[float, float] | None = None
    leg_mass = 0.0
    contact_depth = 0.0
    #: the forward terrain sensor (`vtfic.sensors.preview.PreviewSensor`), mounted by the scenario's
    #: ``sensors.preview``; None: none, and the measurements carry no scans
    preview_sensor: Any = None

    def _scans(self, time: float, position: np.ndarray, pitch: float, roll: float, speed: float) -> tuple:
        """The forward sensor's scans delivered at ``time`` [s], taken from the body's true pose (its
        centre's world ``position`` (3,) [m], ``pitch``, ``roll`` [rad]) moving at ``speed`` [m/s]; () without
        a sensor."""
        if self.preview_sensor is None:
            return ()
        return self.preview_sensor.poll(time, position, pitch, roll, speed)

    def close(self) -> None:
        """Nothing to check or write at the end of a run."""

    def extra_metrics(self) -> dict:
        """No plant-specific metrics: an empty dict."""
        return {}


def substeps(period: float, dt: float) -> int:
    """Number of plant steps per control period; rejects a period that is not a whole multiple."""
    if dt <= 0 or period <= 0:
        raise ConfigError(f"control period = {period} s and plant step = {dt} s must both be > 0")
    n = round(period / dt)
    if n < 1 or abs(n * dt - period) > 1e-9 * period:
        raise ConfigError(
            f"control period = {period * 1e3:g} ms is not a whole multiple of the plant "
            f"step = {dt * 1e3:g} ms (allowed: period = n·step, n ≥ 1) [ms]"
        )
    return n


STOP_DECELERATION = 2.0  # [m/s²] forward deceleration of a controlled stop


class PlantFaults:
    """Plant-side fault state, set by `vtfic.sim.faults` (everything off by default).

    ``stuck``: the leg's actuator does not move; ``velocity_limit``: a saturated
    actuator's reduced limit [m/s] (inf: none); ``no_contact``: the ground under
    the leg has dropped away (a hole) — no contact force.
    """

    def __init__(self, n_legs: int):
        self.stuck = np.zeros(n_legs, dtype=bool)
        self.velocity_limit = np.full(n_legs, np.inf)
        self.no_contact = np.zeros(n_legs, dtype=bool)
