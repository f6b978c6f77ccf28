"""The plant protocol shared by every plant, and the control-period check."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..control import Command, Measurement
from ..validation import ConfigError


class Plant(Protocol):
    """Anything that turns commands into measurements.

    ``dt`` is the integration step [s]; ``leg_names`` names the leg axis.
    ``reset()`` returns the first measurement; ``step(command, period)``
    advances by one control period (a whole number of ``dt``) and returns the
    next one.  ``signals()`` gives plant-side values to log (true terrain
    height under each foot, foot x, …) as arrays of the leg shape.
    """

    dt: float
    leg_names: tuple[str, ...]

    def reset(self) -> Measurement: ...

    def step(self, command: Command, period: float) -> Measurement: ...

    def signals(self) -> dict: ...


def substeps(period: float, dt: float) -> int:
    """Number of plant steps per control period; rejects a period that is not a whole multiple."""
    if dt <= 0 or period <= 0:
        raise ConfigError(f"control period = {period} s and plant step = {dt} s must both be > 0")
    n = round(period / dt)
    if n < 1 or abs(n * dt - period) > 1e-9 * period:
        raise ConfigError(f"control period = {period * 1e3:g} ms is not a whole multiple of the plant "
                          f"step = {dt * 1e3:g} ms (allowed: period = n·step, n ≥ 1) [ms]")
    return n


STOP_DECELERATION = 2.0  # [m/s²] forward deceleration of a controlled stop


class PlantFaults:
    """Plant-side fault state, set by :mod:`vtfic.sim.faults` (everything off by default).

    ``stuck``: the leg's actuator does not move; ``velocity_limit``: a saturated
    actuator's reduced limit [m/s] (inf: none); ``no_contact``: the ground under
    the leg has dropped away (a hole) — no contact force.
    """

    def __init__(self, n_legs: int):
        self.stuck = np.zeros(n_legs, dtype=bool)
        self.velocity_limit = np.full(n_legs, np.inf)
        self.no_contact = np.zeros(n_legs, dtype=bool)
