"""The MuJoCo backend's own tables (`vtfic.experiments.mujoco`), as ``results.json`` stores them.

Results key → model: ``mujoco_backend`` → `MujocoBackend` (servo frequency responses, the cross-check
against the reduced plant, the two leg models, the real-time factors, and the clip that
`vtfic.experiments.mujoco.clip` renders).  Phases are ``flat1``, ``upslope``, ``downslope``, ``flat2``
(``flat`` on flat ground), with ``all`` beside them.
"""

from __future__ import annotations

from pydantic import Field

from . import Table


class ServoResponse(Table):
    """The foot height's response to a sinusoidal foot reference, all six legs at once, robot standing."""

    #: the frequencies, ascending [Hz]
    freq_hz: list[float]
    #: measured foot-height amplitude over the reference's, at each frequency [-]
    gain: list[float]
    #: phase of the measured foot height against the reference, at each frequency [deg]
    phase_deg: list[float]
    #: the −3 dB bandwidth, interpolated [Hz]; None where the gain stays above 1/√2
    bandwidth_hz: float | None


class ServoError(Table):
    """A leg and servo model that failed to run (an unstable servo): reported, not hidden."""

    #: the exception's type and message
    error: str


class LoopClosure(Table):
    """The loop-closure residual over a run: the distance between each rod's end and its ball on the plate."""

    #: mean [m]
    mean_m: float
    #: largest [m]
    max_m: float


class CrossCheckRun(Table):
    """One plant's run of a cross-check case."""

    #: each leg's mean wheel force over the last 0.3 s [N]
    static_load_N: list[float]
    #: phase (and ``all``) → RM's force deviation dev_f [N]; None for an empty window
    dev_f_RM: dict[str, float | None]
    #: peak |roll| [deg]; None if not finite
    max_abs_roll_deg: float | None
    #: peak |pitch| [deg]; None if not finite
    max_abs_pitch_deg: float | None
    #: roll deviation over the run [deg]; None if not finite
    dev_roll_deg: float | None
    #: pitch deviation over the run [deg]; None if not finite
    dev_pitch_deg: float | None
    #: MuJoCo's loop-closure residual; None on the reduced plant, which has no closure
    loop_closure_m: LoopClosure | None


class CrossCheckCase(Table):
    """One scenario and controller on both plants, and how far apart they are."""

    #: the reduced plant, given MuJoCo's composite inertia
    hexapod: CrossCheckRun
    #: the MuJoCo robot
    mujoco: CrossCheckRun
    #: the largest relative difference of a leg's static load, MuJoCo against the reduced plant [-]
    static_load_rel_diff: float
    #: phase (and ``all``) → MuJoCo's RM dev_f over the reduced plant's [-], only where the latter is ≥ 1 N
    dev_f_ratio: dict[str, float]


class CrossCheck(Table):
    """The same scenarios and controllers on the reduced plant and on MuJoCo, at 0.5 m/s."""

    #: MuJoCo's composite inertia about roll, pitch and yaw [kg·m²]
    composite_inertia_kgm2: list[float]
    #: case (``flat ic``, ``single-slope vtfic``, …) → both plants' runs
    cases: dict[str, CrossCheckCase]


class LegModelRun(Table):
    """One leg model's run on the single slope (VTFIC, 1 m/s)."""

    #: phase (and ``all``) → RM's force deviation dev_f [N]; None for an empty window
    dev_f_RM: dict[str, float | None]
    #: peak |roll| [deg]; None if not finite
    max_abs_roll_deg: float | None
    #: peak |pitch| [deg]; None if not finite
    max_abs_pitch_deg: float | None
    #: the loop-closure residual (zero for tendon legs, which have no closure)
    loop_closure_m: LoopClosure | None


class RealtimeFactor(Table):
    """One leg model's real-time factors (simulated time / wall time) on the single slope at 1 m/s, medians
    over the repeats."""

    #: MuJoCo's ``mj_step`` alone [-]
    mujoco_step: float
    #: the plant (MuJoCo + IK/FK/servo/sensors), zero command [-]
    plant: float
    #: the closed loop with IC as a fault-free run takes it (compiled, `vtfic.sim.mujoco_loop`), the plant's
    #: settling excluded [-]
    closed_loop_ic: float
    #: the same with VTFIC [-]
    closed_loop_vtfic: float
    #: the closed loop with VTFIC through the runner's loop (faults, the forward sensor, video, adrc) [-]
    runner_loop_vtfic: float | None = None


class Clip(Table):
    """A rendered clip of a MuJoCo run (MP4)."""

    #: where the MP4 was written
    path: str


class ClipError(Table):
    """A clip that could not be rendered (no EGL/OSMesa on the machine)."""

    #: the exception's type and message
    error: str


class MujocoBackend(Table):
    """``mujoco_backend``: the MuJoCo backend's section of the reproduction."""

    #: leg and servo model (``tendon pd``, ``closed adrc``, …) → its frequency response, or why it failed
    servo: dict[str, ServoResponse | ServoError]
    #: the cross-check against the reduced plant
    cross_check: CrossCheck
    #: leg model (``closed``, ``tendon``) → its run on the single slope
    leg_models: dict[str, LegModelRun]
    #: leg model (``closed``, ``tendon``) → its real-time factors
    realtime_factor: dict[str, RealtimeFactor]
    #: the clip, rendered apart (`vtfic.experiments.registry` adds it); None (no ``clip`` key written)
    #: where none was asked for
    clip: Clip | ClipError | None = Field(default=None, exclude_if=lambda v: v is None)
