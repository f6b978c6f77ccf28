"""The composed VTFIC-family controller: checks → FDFE → FCAC → impedance law (eq. 17) → guard.

``VTFICController(params, shape)`` runs every built-in preset (IC, FCAC and every VTFIC variant, chosen
by `ControllerParams`) on one source, the kernels of `vtfic.control.compiled`.  ``shape``
is ``(n_legs,)`` or ``(batch, n_legs)``.  ``reset(measurement)`` starts it from a measurement;
``step(measurement, target_force)`` returns a `Command` whose arrays are fresh each period (a
caller may keep them).  ``snapshot()``/``restore()`` copy the state.  ``diagnostics`` holds θ, θ̂,
F^dis, Γ, F^df, F^di, q^f, the mode and the rejected-sample flags of the last step.

There is no second implementation.  The ``numpy`` backend (``run.backend: numpy``) is this same source
run uncompiled, under ``NUMBA_DISABLE_JIT=1`` (``docs/backends.md``); the tests check the kernels
against independent oracles, not against a twin.

Order within one period t (the paper's (17), with the target computed from the current sample so the
law sees it without an extra period of delay):

0. measurement checks: a non-finite or out-of-range sample is rejected and the last good value
   stands in;
1. contact q^f (6); slope θ_t from the chosen source (4)/(7), gated by q^f;
2. θ̂_{t+1} from the predictor (8);
3. F^dis (9)–(15) or the 'ff'/'dob' form (with ``fdfe.preview``, a leg behind another on its track
   fits it from that leg's terrain estimate instead: `.preview`); gated by q^f; event trigger Γ (16);
4. F^df = F^d ∓ Γ·F^dis; F^di = F^df + Feed(e) (18);
5. degraded modes: a leg in ``ic`` uses F^di = F^d, a leg in ``hold`` (or the robot in ``stop``)
   holds its position; a leg handed from VTFIC's law to IC's starts IC's law at rest;
6. impedance update with u = F^e − F^di, velocity limit with anti-windup; attitude/height correction
   ΔX^att and the attitude moment's target forces ΔF^att (six legs);
7. output guard: finite, |Ẋ^c| ≤ limit, |ΔẊ^c| ≤ a_max·T, within the stroke.  The step never raises
   on bad data; what the guard changed is counted.
"""

from __future__ import annotations

from ..interfaces import ESTIMATED, HOLD, IC, LEGS, MODE_NAMES, STOP, VTFIC, Command, Measurement
from .compiled import DIAGNOSTICS, CompiledController
from .params import ControllerParams


def default_leg_names(n: int) -> tuple[str, ...]:
    """The legs' names for ``n`` legs: the robot's six, RM for one, else ``leg0``, ``leg1``, …"""
    return LEGS if n == 6 else ("RM",) if n == 1 else tuple(f"leg{i}" for i in range(n))


class VTFICController(CompiledController):
    """IC, FCAC and every VTFIC variant, chosen by `ControllerParams`; ``shape`` ``(n_legs,)`` or
    ``(batch, n_legs)``, ``leg_names`` the legs' names (default `default_leg_names`)."""

    def __init__(
        self, params: ControllerParams, shape: tuple[int, ...] = (1,), leg_names: tuple[str, ...] | None = None
    ):
        shape = tuple(shape)
        super().__init__(params, shape, leg_names or default_leg_names(shape[-1]))


__all__ = [
    "Command",
    "Measurement",
    "VTFICController",
    "DIAGNOSTICS",
    "MODE_NAMES",
    "VTFIC",
    "IC",
    "ESTIMATED",
    "HOLD",
    "STOP",
    "default_leg_names",
]
