"""The compiled controller: one step of IC/FCAC/VTFIC (every preset and option) over explicit, typed state.

`ControllerState` holds every piece of the controller's state as a named
array — the impedance chain, the FDFE estimator and predictor, the attitude
integrators, and the supervisor's last good values, counters, budgets, modes and
logs — shaped ``(B, n_legs)`` (or ``(B,)`` for body-level values) for a batch of
B robots.  `init` builds it from a first measurement, `step` is the
pure step ``(params, state, measurement, target) -> (state, command, diagnostics)``;
the loops use `step_into`, which advances the state in place.

This is the controllers' one source: `VTFICController` is
`CompiledController`, and the ``numpy`` backend runs these same functions uncompiled
(``NUMBA_DISABLE_JIT=1``, `vtfic.kernels.uncompiled`).  The model constants come from
`.fdfe`, `.impedance`, `.lqr` and `.preview`; the tests check each piece against an
independent oracle (hand values, ``expm``, statsmodels, python-control, ``numpy.polyfit``).  Every batch
row is an independent robot (its own stale counter and logs).

Options are packed once into a float vector and an integer vector
(`Packed`); strings become the integer codes below.  Mode changes and
guard trips are written into fixed-size logs (``EVENT_MAX`` / ``GUARD_LOG_MAX``
per robot; the counts cover everything) and turned into dictionaries by `events` and
`guard_log`.
"""

from __future__ import annotations

import math
from typing import NamedTuple, cast

import numpy as np

from ..interfaces import ESTIMATED, GRAVITY, HOLD, IC, MODE_NAMES, STOP, VTFIC, Command, leg_positions
from ..kernels import entry_point, kernel
from . import redundancy as rd
from .fdfe import TerrainObserver, impact_coefficient
from .impedance import discrete_matrices
from .lqr import body_gains, wrench_bandwidth, wrench_lag
from .packing import Derived, Layout, Row, cycles, offsets, zero_blocks
from .params import ControllerParams, PredictorParams
from .preview import fit_sums, half_window, legs_ahead, preview_length

EVENT_MAX = 4096
GUARD_LOG_MAX = 200
GUARD_KINDS = ("non_finite", "velocity", "acceleration", "stroke")
#: mode-change reasons, in the order the supervisor weighs them (index 0: recovery)
REASONS = (
    "inputs good again",
    "estimator invalid",
    "speed measurement lost",
    "attitude sensor lost",
    "foot position lost",
    "force sensor lost",
    "force sensor stuck",
    "force sensor dead (reads no contact while the foot descends)",
    "measurements stale (link)",
    "too many legs in hold",
    "supervisor stalled: no fresh data",
    "stop latched",
    "force reading wrong (body residuals)",
    "IMU judged wrong (attitude from the legs)",
    "attitude envelope",
    "body residual alarm, no candidate isolated",
    "target force implausible (beyond safety.target_limit)",  # weighed with the estimator's, appended: ids kept
)
(
    WHY_RECOVERED,
    WHY_ESTIMATOR,
    WHY_SPEED,
    WHY_BODY,
    WHY_FOOT,
    WHY_FORCE_LOST,
    WHY_STUCK,
    WHY_DEAD,
    WHY_STALE,
    WHY_TOO_MANY,
    WHY_STALLED,
    WHY_LATCHED,
    WHY_WRONG,
    WHY_IMU,
    WHY_ENVELOPE,
    WHY_ALARM,
    WHY_TARGET,
) = range(17)
EVENT_COLUMNS = 5 + len(rd.RESIDUALS)  # time, leg, from, to, reason, then the monitor's residuals
DIAGNOSTICS = ("theta", "theta_hat", "F_dis", "gamma", "F_df", "F_di", "contact", "mode", "rejected")


class _Derivation(NamedTuple):
    """What several derived slots read, computed once per `pack`."""

    n: int  # legs
    observer: TerrainObserver  # the terrain observer's discrete filter
    phi: np.ndarray  # the impedance law's Φ (3, 3) and Γ (3,)
    gamma: np.ndarray
    x: np.ndarray  # the legs' positions [m] (6,)
    y: np.ndarray
    ahead: np.ndarray  # the leg ahead on each track, and the x to it [m] (preview.legs_ahead)
    dx: np.ndarray
    window: int  # the preview fit's half-width [periods]


def _derivation(p: ControllerParams, n: int) -> _Derivation:
    x, y = leg_positions(p.geometry.spacing)
    phi, gamma = discrete_matrices(p.impedance, p.period)
    ahead, dx = legs_ahead(p.geometry.spacing, n)
    return _Derivation(
        n,
        TerrainObserver(p.fdfe.contact, p.fdfe.slope.observer_model, p.period),
        phi,
        gamma,
        x,
        y,
        ahead,
        dx,
        half_window(p),
    )


#: the kernels' parameters: every scalar option of ControllerParams by its path (``FP.FDFE_DOB_OMEGA``,
#: ``IP.FDFE_FORCE_FORM``), then what the step needs computed from them (`.packing`; ``d`` is the
#: `_Derivation` of the parameters)
LAYOUT = Layout(
    "Controller",
    ControllerParams,
    skip=("redundancy", "envelope", "attitude.lqr"),
    derived=(
        Derived("OBS_PHI", lambda p, d: d.observer.phi.ravel(), 4),  # the terrain observer, row-major
        Derived("OBS_GAMMA", lambda p, d: d.observer.gamma, 2),
        Derived("IMPACT", lambda p, d: impact_coefficient(p.fdfe.contact, p.fdfe.impact.horizon or p.period)),
        Derived("IMPEDANCE_PHI", lambda p, d: d.phi.ravel(), 9),  # row-major
        Derived("IMPEDANCE_GAMMA", lambda p, d: d.gamma, 3),
        Derived("LEG_X", lambda p, d: d.x, 6),
        Derived("LEG_Y", lambda p, d: d.y, 6),
        Derived("SLOPE_Y", lambda p, d: leg_positions(p.geometry.spacing, p.geometry.q_alpha)[1], 6),
        Derived("SUM_X2", lambda p, d: float(d.x @ d.x)),  # Σx², Σy² over the legs
        Derived("SUM_Y2", lambda p, d: float(d.y @ d.y)),
        Derived("BODY_GAINS", lambda p, d: body_gains(p).ravel(), 12),  # rows heave / pitch / roll, 4 columns each
        Derived("BODY_LAG", lambda p, d: wrench_lag(p)),  # the applied wrench's decay per period (lqr.wrench_lag)
        Derived("IMU_KEEPS_LAW", lambda p, d: p.redundancy.imu_fault_law == "vtfic", integer=True),
        Derived("BODY_LAG_ON", lambda p, d: wrench_bandwidth(p) is not None, integer=True),
        Derived("STROKE", lambda p, d: p.safety.stroke if p.safety.stroke is not None else (-np.inf, np.inf), 2),
        Derived("TARGET_LIMIT", lambda p, d: np.inf if p.safety.target_limit is None else p.safety.target_limit),
        Derived("PREVIEW_DX", lambda p, d: d.dx, 6),  # x to the leg ahead [m]
        Derived("PREVIEW_SUMS", lambda p, d: fit_sums(d.window), 3),  # the fit's Σi², mean i², Σ(i² − mean)²
        Derived("MONITOR", lambda p, d: rd.pack(p, d.n), rd.N_R),  # the body monitor's own vector (redundancy.pack)
        Derived("FIRST_ORDER", lambda p, d: d.observer.first_order, integer=True),
        Derived("TRIGGER_WINDOW", lambda p, d: cycles(p.fdfe.trigger.window or p.period, p.period), integer=True),
        Derived("FCAC_SATURATED", lambda p, d: p.fcac.error_saturation is not None, integer=True),
        Derived("RECOVERY_CYCLES", lambda p, d: cycles(p.safety.recovery_time, p.period), integer=True),
        Derived("STALL_CYCLES", lambda p, d: cycles(p.safety.stall_time, p.period), integer=True),
        Derived("HAS_STROKE", lambda p, d: p.safety.stroke is not None, integer=True),
        Derived("MOMENT_ON", lambda p, d: p.attitude.moment_on, integer=True),
        Derived("HEAVE_ON", lambda p, d: p.attitude.heave_on, integer=True),
        Derived("BODY_ANTI_WINDUP", lambda p, d: p.attitude.lqr.enabled and p.attitude.lqr.anti_windup, integer=True),
        Derived("PREVIEW_ON", lambda p, d: p.fdfe.preview.enabled and p.fdfe.enabled, integer=True),
        Derived("PREVIEW_LENGTH", lambda p, d: preview_length(p), integer=True),
        Derived("PREVIEW_HALF_WINDOW", lambda p, d: d.window, integer=True),
        Derived("AHEAD", lambda p, d: d.ahead, 6, integer=True),  # −1: none
    ),
)
FP, IP = LAYOUT.F, LAYOUT.I  # the offsets of the float and the integer vector
SOURCE = LAYOUT.codes("fdfe.slope.source")
FLIGHT = LAYOUT.codes("fdfe.slope.observer_flight")
PREDICTOR = LAYOUT.codes("fdfe.predictor.kind")
FORM = LAYOUT.codes("fdfe.force_form")
V_HIT = LAYOUT.codes("fdfe.impact.v_hit")
SIGN = LAYOUT.codes("fdfe.target_sign")
FCAC_FORM = LAYOUT.codes("fcac.form")
FCAC_ERROR = LAYOUT.codes("fcac.error")


class Packed(NamedTuple):
    """A `ControllerParams` as the kernel reads it: floats ``f`` and integer codes ``i`` (`LAYOUT`)."""

    f: np.ndarray
    i: np.ndarray


def pack(p: ControllerParams, n_legs: int = 6) -> Packed:
    """The parameters, and what the step computes once from them, as the kernel reads them."""
    return Packed(*LAYOUT.pack(p, _derivation(p, n_legs)))


class _StateArrays(NamedTuple):
    """The controller's state as the kernels take it: five blocks of named rows and the arrays of other
    shapes.  A call from Python unboxes every array of its arguments, about 0.1 µs apiece on the 2-core
    EPYC, and a compiled call increfs each: the state's 94 separate arrays (the monitor's included) were
    most of a call's cost.  In blocks (20 arrays), side by side: the step called from Python 24 → 9–17 µs
    (ic), the compiled step 2.8 → 1.6 µs (ic) and 4.5 → 3.1 µs (vtfic) (``vtfic bench``'s
    ``controller_call_us``, ``controller_step_us``; 2026-12-24).  Batch first, so that a robot's rows are
    ``block[b]``."""

    leg_f: np.ndarray  # (B, len(LF), n) float
    leg_i: np.ndarray  # (B, len(LI), n) int64
    leg_b: np.ndarray  # (B, len(LB), n) bool
    robot_f: np.ndarray  # (B, len(RF)) float
    robot_i: np.ndarray  # (B, len(RI)) int64
    pred_w: np.ndarray  # AR coefficients (B, n, p)
    pred_lags: np.ndarray  # [Δθ_t, Δθ_{t−1}, …] (B, n, p)
    pred_P: np.ndarray  # RLS or Kalman covariance (B, n, q, q)
    preview_terrain: np.ndarray  # ring buffer of every leg's terrain estimate X̂^e (B, n, L) [m]
    preview_ok: np.ndarray  # whether that sample was valid (B, n, L) bool
    last_body: np.ndarray  # (B, 8): z, pitch, roll, pitch rate, roll rate, f_x, f_y, f_z
    guard_trips: np.ndarray  # (B, 4) int, GUARD_KINDS
    event_log: np.ndarray  # (B, EVENT_MAX, EVENT_COLUMNS): time, leg, from, to, reason, residuals
    guard_log_buf: np.ndarray  # (B, GUARD_LOG_MAX + n, 3): time, leg, kind
    rd: rd.MonitorState  # the body monitor (redundancy.MonitorState)


class ControllerState(_StateArrays):
    """Every piece of the controller's state; leg rows ``(B, n)``, robot rows ``(B,)``: each a named view into
    its block (`vtfic.control.packing.Row`), read and written as one array."""

    __slots__ = ()
    # impedance chain and command
    x = Row("leg_f")  # X^c of the impedance chain [m]
    v = Row("leg_f")  # Ẋ^c [m/s]
    a = Row("leg_f")  # Ẍ^c [m/s²]
    x_out = Row("leg_f")  # commanded position after attitude and guard [m]
    v_out = Row("leg_f")  # commanded velocity after attitude and guard [m/s]
    # FDFE
    force = Row("leg_f")  # last checked F^e [N]
    height = Row("leg_f")  # last foot world height [m]
    deflection = Row("leg_f")  # δ̂ [m]
    deflection_rate = Row("leg_f")  # δ̂̇ [m/s]
    terrain_est = Row("leg_f")  # X̂^e [m]
    dob_y = Row("leg_f")  # the 'dob' Q filter: filtered X̂^e [m]
    dob_v = Row("leg_f")  # its velocity [m/s]
    adapt = Row("leg_f")  # Φ_F of the adaptive force tracking [N]
    law_weight = Row("leg_f")  # VTFIC's share of the target, 0 in IC's law, ramped back (safety.handback_ramp)
    contact = Row("leg_b")  # q^f (bool)
    theta = Row("leg_f")  # θ_t [rad]
    counter = Row("leg_i")  # event-trigger window counter (int)
    pred_last = Row("leg_f")  # predictor: last θ [rad]
    pred_started = Row("leg_b")  # predictor has a previous sample (bool)
    pred_level = Row("leg_f")  # kalman level [rad]
    pred_rate = Row("leg_f")  # kalman rate [rad/step]
    # wheelbase preview (control.preview)
    preview_at = Row("robot_i")  # (B,) int: the slot written this period
    # attitude (body)
    att = Row("leg_f")  # ΔX^att per leg [m]
    att_v = Row("leg_f")  # its velocity over the last period [m/s]
    z_ref = Row("robot_f")  # body height at reset [m] (B,)
    int_z = Row("robot_f")  # ∫ height error [m·s] (B,)
    int_b = Row("robot_f")  # ∫ pitch [rad·s] (B,)
    int_a = Row("robot_f")  # ∫ roll [rad·s] (B,)
    z_last = Row("robot_f")  # body height of the last period [m] (B,): the heave-rate filter
    body_int_z = Row("robot_f")  # ∫(z − z_ref) of the force-level heave term [m·s] (B,)
    body_int_b = Row("robot_f")  # ∫ pitch of the force-level moment term [rad·s] (B,)
    body_int_a = Row("robot_f")  # ∫ roll of the force-level moment term [rad·s] (B,)
    applied_z = Row("robot_f")  # the LQR's model of the applied heave force u_a [N] (B,): lqr.wrench_lag
    applied_b = Row("robot_f")  # … of the applied pitch moment [N·m] (B,)
    applied_a = Row("robot_f")  # … of the applied roll moment [N·m] (B,)
    z_rate = Row("robot_f")  # filtered ż [m/s] (B,)
    # supervisor: last good values
    last_force = Row("leg_f")
    last_rel = Row("leg_f")
    last_vel = Row("leg_f")
    last_speed = Row("robot_f")  # (B,)
    # supervisor: budgets and detectors
    bad_force = Row("leg_i")  # consecutive rejected force samples (int)
    bad_foot = Row("leg_i")  # consecutive rejected foot samples (int)
    bad_body = Row("robot_i")  # (B,) int
    bad_speed = Row("robot_i")  # (B,) int
    same = Row("leg_i")  # identical force readings in a row (int)
    motion = Row("leg_f")  # foot travel during them [m]
    stuck = Row("leg_b")  # bool
    drop = Row("leg_f")  # descent while reading no contact [m]
    dead = Row("leg_b")  # bool
    mode = Row("leg_i")  # VTFIC / IC / ESTIMATED / HOLD / STOP (int)
    good_run = Row("leg_i")  # cycles the inputs have been good (int)
    stale = Row("robot_i")  # (B,) int: periods without a fresh sample
    last_time = Row("robot_f")  # (B,) [s]
    # counters and logs
    rejected_samples = Row("robot_i")  # (B,) int
    non_finite_commands = Row("robot_i")  # (B,) int
    n_events = Row("robot_i")  # (B,) int (may exceed EVENT_MAX: the log keeps the first ones)
    n_guard_log = Row("robot_i")  # (B,) int


#: the rows' offsets in their blocks, generated from the declarations above (numba compiles them in)
LF, LI, LB = (
    offsets(ControllerState, block, name) for block, name in (("leg_f", "LF"), ("leg_i", "LI"), ("leg_b", "LB"))
)
RF, RI = offsets(ControllerState, "robot_f", "RF"), offsets(ControllerState, "robot_i", "RI")


class MeasurementArrays(NamedTuple):
    """A measurement as the kernel reads it (batch-first; body values zero when ``has_body`` is 0)."""

    force: np.ndarray  # (B, n) [N]
    rel: np.ndarray  # (B, n) foot height [m]
    vel: np.ndarray  # (B, n) foot velocity [m/s]
    slope: np.ndarray  # (B, n) terrain slope dh/dx (oracle only; zeros otherwise)
    speed: np.ndarray  # (B,) [m/s]
    body: np.ndarray  # (B, 8) z, pitch, roll, pitch rate, roll rate, specific force (NaN: not measured)
    time: np.ndarray  # (B,) [s]


def init(packed: Packed, m: MeasurementArrays, has_body: bool) -> ControllerState:
    """The state after a reset from the first measurement ``m``: the law at rest at the measured foot
    position, a leg already in contact at its static deflection F^e/k^e, every counter and log empty."""
    f, i = packed
    force = np.nan_to_num(np.asarray(m.force, float)).copy()
    rel = np.nan_to_num(np.asarray(m.rel, float)).copy()
    vel = np.nan_to_num(np.asarray(m.vel, float)).copy()
    B, n = force.shape
    body = np.nan_to_num(np.asarray(m.body, float)).copy() if has_body else np.zeros((B, 8))
    height = rel.copy()
    if has_body:
        lx, sy = f[FP.LEG_X : FP.LEG_X + n], f[FP.SLOPE_Y : FP.SLOPE_Y + n]
        height = rel + body[:, 0:1] + lx * np.sin(body[:, 1:2]) + sy * np.sin(body[:, 2:3])
    order = int(i[IP.FDFE_PREDICTOR_AR_ORDER]) if i[IP.FDFE_PREDICTOR_KIND] == PREDICTOR.ARIMA_RLS else 1
    q = order if i[IP.FDFE_PREDICTOR_KIND] == PREDICTOR.ARIMA_RLS else 2
    P0 = f[FP.FDFE_PREDICTOR_INITIAL_COVARIANCE] if i[IP.FDFE_PREDICTOR_KIND] == PREDICTOR.ARIMA_RLS else 1.0
    k_e = f[FP.FDFE_CONTACT_K_E]
    L = int(i[IP.PREVIEW_LENGTH])
    s = ControllerState(
        **zero_blocks(ControllerState, B, n),
        pred_w=np.zeros((B, n, order)),
        pred_lags=np.zeros((B, n, order)),
        pred_P=np.broadcast_to(np.eye(q) * P0, (B, n, q, q)).copy(),
        preview_terrain=np.zeros((B, n, L)),
        preview_ok=np.zeros((B, n, L), dtype=bool),
        last_body=body.copy(),
        guard_trips=np.zeros((B, 4), dtype=np.int64),
        event_log=np.zeros((B, EVENT_MAX, EVENT_COLUMNS)),
        guard_log_buf=np.zeros((B, GUARD_LOG_MAX + n, 3)),
        rd=rd.init_state(B, n),
    )
    # every other row starts at zero
    s.x[:], s.x_out[:], s.last_rel[:], s.last_vel[:] = rel, rel, rel, vel
    s.force[:], s.last_force[:], s.height[:] = force, force, height
    s.deflection[:] = force / k_e
    s.terrain_est[:] = height + force / k_e
    s.dob_y[:] = height + force / k_e
    s.law_weight[:] = 1.0
    s.contact[:] = force > f[FP.FDFE_SLOPE_CONTACT_THRESHOLD]
    s.z_ref[:], s.z_last[:] = body[:, 0], body[:, 0]  # (body: zeros without one)
    s.last_speed[:] = np.nan_to_num(np.asarray(m.speed, float))
    s.last_time[:] = -np.inf
    return s


def copy_state(s: ControllerState) -> ControllerState:
    """An independent copy of ``s``: every array copied, the body monitor's state by
    `vtfic.control.redundancy.copy`."""
    # mypy cannot know the starred generator's length (every field but the last, rd)
    return ControllerState(*(a.copy() for a in s[:-1]), rd.copy(s.rd))  # type: ignore[call-arg, arg-type]


def new_outputs(B: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Output buffers of one step: velocity, position, acceleration (B, n), stop (B,), diagnostics (9, B, n)."""
    return np.zeros((B, n)), np.zeros((B, n)), np.zeros((B, n)), np.zeros(B, dtype=np.bool_), np.zeros((9, B, n))


def step(packed: Packed, state: ControllerState, m: MeasurementArrays, target: np.ndarray, has_body: bool):
    """The pure step: returns (new state, (velocity, position, acceleration, stop), diagnostics (9, B, n))."""
    new = copy_state(state)
    B, n = new.x.shape
    v, x, a, stop, diag = new_outputs(B, n)
    step_into(packed.f, packed.i, new, *m, np.asarray(target, float), has_body, v, x, a, stop, diag)
    return new, (v, x, a, stop), diag


# -- the kernel --------------------------------------------------------------------------------------------
@kernel
def _runs_ic_law(mode, ic_required):
    """Whether a leg in ``mode`` runs IC's law: any mode but VTFIC, except an estimated leg of which IC is not
    required (it keeps VTFIC's law on its estimated force)."""
    return mode != VTFIC and not (mode == ESTIMATED and not ic_required)


@kernel
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@kernel
def _wrench_shift(f, j, n, m_b, m_a, f_z):
    """Leg j's target shift ΔF_j [N] before the clip: the least-squares allocation of the body wrench
    (F_z [N], M_β, M_α [N·m]) over the n legs, ΔF_j = −M_β·x_j/Σx² − M_α·y_j/Σy² − F_z/n (`AttitudeParams`)."""
    return -m_b * f[FP.LEG_X + j] / f[FP.SUM_X2] - m_a * f[FP.LEG_Y + j] / f[FP.SUM_Y2] - f_z / n


@kernel
def _log_event(s, b, time, leg, old, new, reason):
    k = s.robot_i[b, RI.N_EVENTS]
    if k < EVENT_MAX:
        s.event_log[b, k, 0] = time
        s.event_log[b, k, 1] = leg
        s.event_log[b, k, 2] = old
        s.event_log[b, k, 3] = new
        s.event_log[b, k, 4] = reason
        for r in range(EVENT_COLUMNS - 5):
            s.event_log[b, k, 5 + r] = s.rd.robot_f[b, rd.MRF.RES + r]
    s.robot_i[b, RI.N_EVENTS] = k + 1


@kernel
def _log_trips(guard_trips, n_guard_log, guard_log_buf, b, tripped, time):
    """Count and log the guard's trips kind by kind, as the reference does: a kind's trips are all
    logged while fewer than GUARD_LOG_MAX entries are in the log (so it may end a few entries over).

    It takes the three arrays it writes, not the state: numba increfs and decrefs every array of a
    function's arguments on each call (two atomic operations each), and this runs every period."""
    n = tripped.shape[0]
    for kind in range(4):
        count = 0
        for j in range(n):
            if tripped[j, kind]:
                count += 1
        guard_trips[b, kind] += count
        if count and n_guard_log[b] < GUARD_LOG_MAX:
            for j in range(n):
                if tripped[j, kind]:
                    k = n_guard_log[b]
                    guard_log_buf[b, k, 0] = time
                    guard_log_buf[b, k, 1] = j
                    guard_log_buf[b, k, 2] = kind
                    n_guard_log[b] = k + 1


@kernel
def _predict(
    f,
    ip,
    pred_started,
    pred_last,
    pred_w,
    pred_lags,
    pred_P,
    pred_level,
    pred_rate,
    b,
    j,
    theta,
    p_phi,
    w_new,
    P_new,
    P_sym,
):
    """Predictor (8) updated with θ_t; returns θ̂_{t+1}.  ``arima-rls``: an ARIMA(p,1,0) on Δθ fitted by
    recursive least squares (forgetting λ, bounded coefficients, capped covariance trace); ``kalman``: a
    constant-rate Kalman filter; ``hold``: θ̂ = θ; ``linear``: θ̂ = θ + Δθ.

    ``p_phi``, ``w_new`` (p,) and ``P_new``, ``P_sym`` (p, p) are scratch buffers (no allocation per leg)."""
    started = pred_started[b, j]
    last = pred_last[b, j]
    d = theta - last if started else 0.0
    kind = ip[IP.FDFE_PREDICTOR_KIND]
    if kind == PREDICTOR.HOLD:
        pred = theta
    elif kind == PREDICTOR.LINEAR:
        pred = theta + d
    elif kind == PREDICTOR.ARIMA_RLS:
        p = pred_w.shape[2]
        w = pred_w[b, j]
        phi = pred_lags[b, j]
        P = pred_P[b, j]
        lam = f[FP.FDFE_PREDICTOR_FORGETTING]
        for r in range(p):
            acc = 0.0
            for c in range(p):
                acc += P[r, c] * phi[c]
            p_phi[r] = acc
        denom = 0.0
        for r in range(p):
            denom += phi[r] * p_phi[r]
        denom = lam + denom
        wphi = 0.0
        for r in range(p):
            wphi += w[r] * phi[r]
        err = d - wphi
        ok = True
        for r in range(p):
            w_new[r] = w[r] + (p_phi[r] / denom) * err
            if not (math.isfinite(w_new[r]) and abs(w_new[r]) <= f[FP.FDFE_PREDICTOR_COEFFICIENT_BOUND]):
                ok = False
        for r in range(p):
            for c in range(p):
                P_new[r, c] = (P[r, c] - (p_phi[r] / denom) * p_phi[c]) / lam
        trace = 0.0
        for r in range(p):
            for c in range(p):
                P_sym[r, c] = 0.5 * (P_new[r, c] + P_new[c, r])
            trace += P_sym[r, r]
        cap = f[FP.FDFE_PREDICTOR_COVARIANCE_TRACE_CAP]
        scale = cap / max(trace, 1e-300) if trace > cap else 1.0
        for r in range(p):
            for c in range(p):
                P_sym[r, c] = P_sym[r, c] * scale
                if not math.isfinite(P_sym[r, c]):
                    ok = False
        if ok:
            for r in range(p):
                w[r] = w_new[r]
                for c in range(p):
                    P[r, c] = P_sym[r, c]
        for r in range(p - 1, 0, -1):
            phi[r] = phi[r - 1]
        phi[0] = d
        acc = 0.0
        for r in range(p):
            acc += w[r] * phi[r]
        pred = theta + acc
    else:  # kalman, constant-rate model
        P = pred_P[b, j]
        lvl_p = pred_level[b, j] + pred_rate[b, j]
        p00 = P[0, 0] + 2 * P[0, 1] + P[1, 1] + f[FP.FDFE_PREDICTOR_KALMAN_Q_LEVEL]
        p01 = P[0, 1] + P[1, 1]
        p11 = P[1, 1] + f[FP.FDFE_PREDICTOR_KALMAN_Q_RATE]
        sv = p00 + f[FP.FDFE_PREDICTOR_KALMAN_R]
        k0, k1 = p00 / sv, p01 / sv
        innov = theta - lvl_p
        if started:
            pred_level[b, j] = lvl_p + k0 * innov
            pred_rate[b, j] = pred_rate[b, j] + k1 * innov
            P[0, 0] = (1 - k0) * p00
            P[0, 1] = (1 - k0) * p01
            P[1, 0] = (1 - k0) * p01
            P[1, 1] = p11 - k1 * p01
        else:
            pred_level[b, j] = theta
            pred_rate[b, j] = 0.0
        pred = pred_level[b, j] + pred_rate[b, j]
    pred_last[b, j] = theta
    pred_started[b, j] = True
    return pred


@kernel
def _reset_predictor(f, ip, s, b, j):
    s.leg_f[b, LF.PRED_LAST, j] = 0.0
    s.leg_b[b, LB.PRED_STARTED, j] = False
    s.leg_f[b, LF.PRED_LEVEL, j] = 0.0
    s.leg_f[b, LF.PRED_RATE, j] = 0.0
    q = s.pred_P.shape[2]
    p0 = f[FP.FDFE_PREDICTOR_INITIAL_COVARIANCE] if ip[IP.FDFE_PREDICTOR_KIND] == PREDICTOR.ARIMA_RLS else 1.0
    for r in range(s.pred_w.shape[2]):
        s.pred_w[b, j, r] = 0.0
        s.pred_lags[b, j, r] = 0.0
    for r in range(q):
        for c in range(q):
            s.pred_P[b, j, r, c] = p0 if r == c else 0.0


@kernel
def _disturbance(f, ip, theta, theta_hat, speed, foot_vel, T):
    """F^dis [N] before gating: eq. (12)–(15) with the hit speed of ``fdfe.impact.v_hit`` (the 'ff' form:
    K^d·v̂ + B^d·â from the predicted slope)."""
    if ip[IP.FDFE_FORCE_FORM] == FORM.FF:
        v_hat = speed * math.tan(theta_hat)
        a_hat = (v_hat - speed * math.tan(theta)) / T
        return f[FP.IMPEDANCE_K_D] * v_hat + f[FP.IMPEDANCE_B_D] * a_hat
    cos = math.cos(theta_hat)
    sin = math.sin(theta_hat)
    kind = V_HIT.RELATIVE if ip[IP.FDFE_FORCE_FORM] == FORM.RELATIVE_IMPACT else ip[IP.FDFE_IMPACT_V_HIT]
    if kind == V_HIT.NORMAL:
        hit = speed * sin
    elif kind == V_HIT.RELATIVE:
        hit = speed * sin - foot_vel * math.cos(theta_hat)
    else:
        hit = speed / sin if abs(sin) >= f[FP.FDFE_IMPACT_MIN_SIN] else 0.0
    incline = f[FP.IMPACT] * hit
    if ip[IP.FDFE_IMPACT_GRAVITY_FEEDTHROUGH]:
        incline = incline + f[FP.FDFE_CONTACT_M_E] * GRAVITY * cos
    speed_difference = f[FP.IMPEDANCE_B_D] * (speed / cos - speed * cos) * sin
    force = incline * cos + speed_difference
    if ip[IP.FDFE_FORCE_FORM] == FORM.PRINTED:
        force = force + f[FP.IMPEDANCE_K_D] * foot_vel
    return force


@kernel
def _dob_force(f, v, a):
    """F^dis = K^d·(v̂ + τ·â) + B^d·â [N], v̂ [m/s] and â [m/s²] saturated (the 'dob' form)."""
    a_sat = _clip(a, -f[FP.FDFE_DOB_ACCELERATION_MAX], f[FP.FDFE_DOB_ACCELERATION_MAX])
    v_sat = _clip(v, -f[FP.FDFE_DOB_VELOCITY_MAX], f[FP.FDFE_DOB_VELOCITY_MAX])
    return f[FP.IMPEDANCE_K_D] * (v_sat + f[FP.FDFE_DOB_LEAD] * a_sat) + f[FP.IMPEDANCE_B_D] * a_sat


@kernel
def _preview_force(f, buf, ok, b, k, centre, w, length, T, own):
    """F^dis from the quadratic fit to leg k's terrain samples centre − w … centre + w; ``own`` where a sample
    was not valid (`.preview`; the fit's sums are packed, `.preview.fit_sums`)."""
    s2, mean, s4 = f[FP.PREVIEW_SUMS], f[FP.PREVIEW_SUMS + 1], f[FP.PREVIEW_SUMS + 2]
    slope, curve, valid = 0.0, 0.0, True
    for i in range(-w, w + 1):
        slot = (centre + i) % length
        valid = valid and ok[b, k, slot]
        slope += i * buf[b, k, slot]
        curve += (i * i - mean) * buf[b, k, slot]
    v = slope / s2 / T
    a = 2.0 * curve / s4 / (T * T)
    if not (valid and math.isfinite(v) and math.isfinite(a)):
        return own
    return _dob_force(f, v, a)


@kernel
def _feed(f, ip, error):
    """FCAC's Feed(e) [N] of eq. (18) for the force error e [N]: K·sign(e)·|e|^m ('power'), K·sign(e)·ln(1 + |e|)
    ('log') or K·e ('linear'), e first saturated at ``error_saturation`` where set (`.fcac`)."""
    e = error
    if ip[IP.FCAC_SATURATED]:
        e = _clip(e, -f[FP.FCAC_ERROR_SATURATION], f[FP.FCAC_ERROR_SATURATION])
    sgn = 1.0 if e > 0 else (-1.0 if e < 0 else 0.0)
    form = ip[IP.FCAC_FORM]
    if form == FCAC_FORM.POWER:
        return f[FP.FCAC_K] * sgn * abs(e) ** f[FP.FCAC_M]
    if form == FCAC_FORM.LOG:
        return f[FP.FCAC_K] * sgn * math.log1p(abs(e))
    return f[FP.FCAC_K] * e


@kernel
def scratch(n, p):
    """Work buffers of one step for n legs and a predictor of order p (allocated once per loop)."""
    return (
        np.empty((6, n)),
        np.empty((5, n), dtype=np.bool_),
        np.empty((2, n), dtype=np.int64),
        np.empty((n, 4), dtype=np.bool_),
        np.zeros(8),
        np.empty((2, p)),
        np.empty((2, p, p)),
        np.zeros(2),
    )


def checked_inputs(work):
    """What phase 1 of `step_with` left in its work buffers (one robot): the checked forces, foot
    heights and foot velocities (n,), the body measurement (8,) and the checked speed [m/s]."""
    legs, body, flags = work[0], work[4], work[7]
    return legs[0], legs[1], legs[2], body, flags[0]


def named_diagnostics(diag, shape):
    """The step's diagnostics (9, B, n) by name (`DIAGNOSTICS`), each shaped ``shape``."""
    return {k: diag[i].reshape(shape) for i, k in enumerate(DIAGNOSTICS)}


#: what the built-ins pass for an API controller's output (unused at level 0)
NO_EXTERNAL = np.zeros((1, 1))


@kernel
def step_into(
    f,
    ip,
    s,
    force_in,
    rel_in,
    vel_in,
    slope_in,
    speed_in,
    body_in,
    time_in,
    target,
    has_body,
    out_v,
    out_x,
    out_a,
    out_stop,
    diag,
):
    """One control period for every robot of the batch, the state advanced in place."""
    step_with(
        f,
        ip,
        s,
        force_in,
        rel_in,
        vel_in,
        slope_in,
        speed_in,
        body_in,
        time_in,
        target,
        has_body,
        out_v,
        out_x,
        out_a,
        out_stop,
        diag,
        scratch(s.leg_f.shape[2], s.pred_w.shape[2]),
        NO_EXTERNAL,
        None,
        None,
    )


@kernel
def _external(b, f_d, level, ext, st_force, force, rej, ok, wild, limit, f_di, f_d_leg, diag):
    """Stages 1–4 for a controller of the API (`vtfic.control.api`) whose output for robot ``b`` is
    ``ext[b]``: per-leg target forces [N] (``level`` 1, tracked by the impedance law) or foot velocities
    [m/s] (``level`` 2, which replace the law).  A non-finite output marks its leg's estimate invalid, and a
    target beyond ±``limit`` [N] (safety.target_limit) its target implausible (``wild``), so the modes
    stage hands that leg to IC in the same period and the value never reaches the law."""
    for j in range(force.shape[0]):
        out = ext[b, j]
        wild[j] = level == 1 and math.isfinite(out) and abs(out) > limit
        good = math.isfinite(out) and not wild[j]
        ok[j] = good
        f_di[j] = out if (good and level == 1) else f_d
        f_d_leg[j] = f_d
        st_force[b, j] = force[j]
        diag[0, b, j], diag[1, b, j], diag[2, b, j], diag[3, b, j] = 0.0, 0.0, 0.0, 0.0
        diag[4, b, j] = f_di[j]
        diag[6, b, j] = 1.0 if force[j] > 0.0 else 0.0
        diag[8, b, j] = 1.0 if rej[j] else 0.0


@kernel
def _compiled_user(user, b, speed, time, f_d, force, rel, vel, body, leg_i, ext):
    """A compiled controller of the API (`vtfic.control.api.compiled_step`) steps robot ``b`` here, between
    the checks and the modes, on the checked measurement; its output goes to ``ext[b]``.  ``user`` None: the
    built-ins and the API's Python steps (numba prunes the body by the argument's type).

    ``user`` = (step, p, state, diag, info): the step (a first-class function of `STEP_SIGNATURE
    <vtfic.control.api.STEP_SIGNATURE>`), its packed parameters, its state, its diagnostics (k, n) and the
    (3,) buffer it reads the speed [m/s], the time [s] and the nominal target F^d [N] from."""
    if user is None:
        return
    step, p, state, udiag, info = user
    info[0], info[1], info[2] = speed, time, f_d
    step(p, state, force, rel, vel, body, info, leg_i[b, LI.MODE], ext[b], udiag)


@kernel(inline="always")
def step_with(
    f,
    ip,
    s,
    force_in,
    rel_in,
    vel_in,
    slope_in,
    speed_in,
    body_in,
    time_in,
    target,
    has_body,
    out_v,
    out_x,
    out_a,
    out_stop,
    diag,
    work,
    ext,
    stage,
    user,
):
    """`step_into` with the work buffers of `scratch` passed in; the stages in order.

    ``stage`` None: a built-in's whole step, stages 1–4 its FDFE and FCAC.  ``(level, phase)``: a controller
    of the API (`vtfic.control.api`) whose output ``ext`` (B, n) replaces stages 1–4
    (`_external`; ``level`` 1 targets, 2 foot velocities) or, ``level`` 3, is added to their target F^di
    [N] (a residual on the built-in chain), or, ``level`` 4, gives each leg's impedance ``ext[b, j]``,
    ``ext[b, n + j]``, ``ext[b, 2n + j]`` = (M^d, B^d, K^d) for the law in its 'euler' form (a variable
    impedance; ``ext`` (B, 3n)); ``phase`` 0 runs every stage, 1 only stage
    0 (the checks: the checked values stay in ``work``, the speed and whether an estimate stands in go to
    its last buffer), 2 the rest, so that the controller's step in Python runs between them on the checked
    measurement (one robot).  ``user``: a compiled controller of the API, whose step runs between stage 0
    and stage 1 with ``stage`` = (level, 0) (`_compiled_user`); None otherwise.  ``stage`` is None or a
    tuple by type, so numba compiles the built-ins' step without the API's branches.  One function, not one
    per stage: numba increfs every array of the state at every call of a function that takes it, which cost
    a stage split about 1–2 µs a step with the state's 94 arrays (20 since the blocks).  For the same
    reason it is inlined into the compiled loops (``inline="always"``): with the API's phases it grew
    past what LLVM inlines by itself, and a call per period cost the built-ins 15–35 % of their step
    (2-core EPYC, 2026-12-20); inlined, they run as before, for about a minute more of compiling."""
    # the state's rows, bound once: a row taken from its block costs numba a view at every use, a local one
    # only once per call
    lf, li, lb, rf, ri = s.leg_f, s.leg_i, s.leg_b, s.robot_f, s.robot_i
    st_x = lf[:, LF.X]
    st_v = lf[:, LF.V]
    st_a = lf[:, LF.A]
    st_x_out = lf[:, LF.X_OUT]
    st_v_out = lf[:, LF.V_OUT]
    st_force = lf[:, LF.FORCE]
    st_height = lf[:, LF.HEIGHT]
    st_deflection = lf[:, LF.DEFLECTION]
    st_deflection_rate = lf[:, LF.DEFLECTION_RATE]
    st_terrain_est = lf[:, LF.TERRAIN_EST]
    st_dob_y = lf[:, LF.DOB_Y]
    st_dob_v = lf[:, LF.DOB_V]
    st_adapt = lf[:, LF.ADAPT]
    st_law_weight = lf[:, LF.LAW_WEIGHT]
    st_contact = lb[:, LB.CONTACT]
    st_theta = lf[:, LF.THETA]
    st_counter = li[:, LI.COUNTER]
    st_pred_last = lf[:, LF.PRED_LAST]
    st_pred_started = lb[:, LB.PRED_STARTED]
    st_pred_level = lf[:, LF.PRED_LEVEL]
    st_pred_rate = lf[:, LF.PRED_RATE]
    st_pred_w = s.pred_w
    st_pred_lags = s.pred_lags
    st_pred_P = s.pred_P
    st_preview_terrain = s.preview_terrain
    st_preview_ok = s.preview_ok
    st_preview_at = ri[:, RI.PREVIEW_AT]
    st_att = lf[:, LF.ATT]
    st_att_v = lf[:, LF.ATT_V]
    st_z_ref = rf[:, RF.Z_REF]
    st_int_z = rf[:, RF.INT_Z]
    st_int_b = rf[:, RF.INT_B]
    st_int_a = rf[:, RF.INT_A]
    st_z_last = rf[:, RF.Z_LAST]
    st_body_int_z = rf[:, RF.BODY_INT_Z]
    st_body_int_b = rf[:, RF.BODY_INT_B]
    st_body_int_a = rf[:, RF.BODY_INT_A]
    st_applied_z = rf[:, RF.APPLIED_Z]
    st_applied_b = rf[:, RF.APPLIED_B]
    st_applied_a = rf[:, RF.APPLIED_A]
    st_z_rate = rf[:, RF.Z_RATE]
    st_last_force = lf[:, LF.LAST_FORCE]
    st_last_rel = lf[:, LF.LAST_REL]
    st_last_vel = lf[:, LF.LAST_VEL]
    st_last_speed = rf[:, RF.LAST_SPEED]
    st_last_body = s.last_body
    st_bad_force = li[:, LI.BAD_FORCE]
    st_bad_foot = li[:, LI.BAD_FOOT]
    st_bad_body = ri[:, RI.BAD_BODY]
    st_bad_speed = ri[:, RI.BAD_SPEED]
    st_same = li[:, LI.SAME]
    st_motion = lf[:, LF.MOTION]
    st_stuck = lb[:, LB.STUCK]
    st_drop = lf[:, LF.DROP]
    st_dead = lb[:, LB.DEAD]
    st_mode = li[:, LI.MODE]
    st_good_run = li[:, LI.GOOD_RUN]
    st_stale = ri[:, RI.STALE]
    st_last_time = rf[:, RF.LAST_TIME]
    st_rejected_samples = ri[:, RI.REJECTED_SAMPLES]
    st_non_finite_commands = ri[:, RI.NON_FINITE_COMMANDS]
    st_guard_trips = s.guard_trips
    st_n_guard_log = ri[:, RI.N_GUARD_LOG]
    st_guard_log_buf = s.guard_log_buf
    st_rd = s.rd
    B, n = st_x.shape
    if stage is None:  # pruned on the argument's type: level and phase are constants below
        level, phase = 0, 0
    else:
        level, phase = stage
    T = f[FP.PERIOD]
    h = ip[IP.SAFETY_HOLD_CYCLES]
    fl, bl, il, tripped, body, pv, pm, flags = work
    force, rel, vel, f_di, f_d_leg, est = fl[0], fl[1], fl[2], fl[3], fl[4], fl[5]
    rej, ok, frozen, lost, wild = bl[0], bl[1], bl[2], bl[3], bl[4]
    target_limit = f[FP.TARGET_LIMIT]
    rp = f[FP.MONITOR :]
    req, reason = il[0], il[1]
    p_phi, w_new = pv[0], pv[1]
    P_new, P_sym = pm[0], pm[1]
    for b in range(B):
        time = time_in[b]
        speed, estimable = 0.0, False
        if phase != 2:
            # -- 0. measurement checks (supervisor.inputs) -------------------------------------------------------
            fresh = time > st_last_time[b]
            st_stale[b] = 0 if fresh else st_stale[b] + 1
            st_last_time[b] = max(st_last_time[b], time)
            for j in range(n):
                fv, rv, vv = force_in[b, j], rel_in[b, j], vel_in[b, j]
                f_bad = (
                    (not math.isfinite(fv))
                    or fv < f[FP.SAFETY_FORCE_MIN]
                    or fv > f[FP.SAFETY_FORCE_MAX]
                    or abs(fv - st_last_force[b, j]) > f[FP.SAFETY_FORCE_JUMP_MAX]
                )
                foot_bad = (
                    (not (math.isfinite(rv) and math.isfinite(vv)))
                    or abs(rv) > f[FP.SAFETY_FOOT_LIMIT]
                    or abs(vv) > f[FP.SAFETY_FOOT_VELOCITY_LIMIT]
                )
                if not fresh:
                    f_bad = True
                    foot_bad = True
                stp = 0.0 if foot_bad else rv - st_last_rel[b, j]
                same = (fv == st_last_force[b, j]) and (not f_bad) and fv > f[FP.SAFETY_STUCK_MIN_FORCE]
                if same:
                    st_same[b, j] += 1
                    st_motion[b, j] = st_motion[b, j] + abs(stp)
                else:
                    st_same[b, j] = 0
                    st_motion[b, j] = 0.0
                st_stuck[b, j] = (
                    st_same[b, j] >= ip[IP.SAFETY_STUCK_CYCLES] and st_motion[b, j] > f[FP.SAFETY_STUCK_MOTION]
                ) or (st_stuck[b, j] and same)
                airborne = (not f_bad) and fv <= f[FP.SAFETY_STUCK_MIN_FORCE]
                st_drop[b, j] = st_drop[b, j] + max(-stp, 0.0) if airborne else 0.0
                st_dead[b, j] = st_drop[b, j] > f[FP.SAFETY_DEAD_DROP] or (st_dead[b, j] and airborne)
                f_bad = f_bad or st_stuck[b, j] or st_dead[b, j]
                lost[j] = f_bad
                rej[j] = f_bad or foot_bad
                if f_bad:
                    st_bad_force[b, j] += 1
                    st_rejected_samples[b] += 1
                    fv = st_last_force[b, j]
                else:
                    st_bad_force[b, j] = 0
                if foot_bad:
                    st_bad_foot[b, j] += 1
                    st_rejected_samples[b] += 1
                    rv, vv = st_last_rel[b, j], st_last_vel[b, j]
                else:
                    st_bad_foot[b, j] = 0
                st_last_force[b, j], st_last_rel[b, j], st_last_vel[b, j] = fv, rv, vv
                force[j], rel[j], vel[j] = fv, rv, vv
            sp = speed_in[b]
            s_bad = (not math.isfinite(sp)) or sp < 0 or sp > f[FP.SAFETY_SPEED_MAX] or (not fresh)
            if s_bad:
                st_bad_speed[b] += 1
                st_rejected_samples[b] += 1
                sp = st_last_speed[b]
            else:
                st_bad_speed[b] = 0
            st_last_speed[b] = sp
            speed = sp
            estimable = False
            if has_body:
                zb, pb, ab = body_in[b, 0], body_in[b, 1], body_in[b, 2]
                b_ok = math.isfinite(body_in[b, 0] + body_in[b, 1] + body_in[b, 2] + body_in[b, 3] + body_in[b, 4])
                b_ok = (
                    b_ok
                    and abs(pb) <= f[FP.SAFETY_ATTITUDE_LIMIT]
                    and abs(ab) <= f[FP.SAFETY_ATTITUDE_LIMIT]
                    and abs(zb) <= f[FP.SAFETY_BODY_HEIGHT_LIMIT]
                )
                b_bad = (not b_ok) or (not fresh)
                if b_bad:
                    st_bad_body[b] += 1
                    st_rejected_samples[b] += 1
                else:
                    st_bad_body[b] = 0
                    for k in range(8):
                        st_last_body[b, k] = body_in[b, k]
                for k in range(8):
                    body[k] = st_last_body[b, k]
                for j in range(n):
                    rej[j] = rej[j] or b_bad
                # the body monitor (redundancy.monitor): a leg in U uses the body equations' estimate
                estimable = rd.monitor(rp, st_rd, b, force, rel, vel, body, fresh and not b_bad, lost, est)
                if estimable:
                    for j in range(n):
                        force[j] = est[j]
        if phase == 1:
            flags[0], flags[1] = speed, 1.0 if estimable else 0.0
            continue
        if phase == 2:
            speed, estimable = flags[0], flags[1] > 0.5
        f_d = target[b]
        _compiled_user(user, b, speed, time, f_d, force, rel, vel, body, li, ext)
        if level == 1 or level == 2:
            _external(b, f_d, level, ext, st_force, force, rej, ok, wild, target_limit, f_di, f_d_leg, diag)
        else:
            # -- 1.–4. FDFE and FCAC, per leg ------------------------------------------------------------------------
            for j in range(n):
                height = rel[j]
                if has_body:
                    height = (
                        rel[j] + body[0] + f[FP.LEG_X + j] * math.sin(body[1]) + f[FP.SLOPE_Y + j] * math.sin(body[2])
                    )
                fv = force[j]
                theta = 0.0
                theta_hat = 0.0
                dis = 0.0
                dob_a, dob_v = 0.0, 0.0
                gamma = 0.0
                f_df = f_d
                ok[j] = True
                wild[j] = False
                if ip[IP.FDFE_ENABLED]:
                    contact = fv > f[FP.FDFE_SLOPE_CONTACT_THRESHOLD]
                    was = st_contact[b, j]
                    src = ip[IP.FDFE_SLOPE_SOURCE]
                    if src == SOURCE.FOOT_PATH:
                        increment = height - st_height[b, j]
                    elif src == SOURCE.TERRAIN_OBSERVER:
                        if ip[IP.FDFE_SLOPE_OBSERVER_FLIGHT] == FLIGHT.COAST:
                            d0, r0, fm = st_deflection[b, j], st_deflection_rate[b, j], 0.5 * (st_force[b, j] + fv)
                        else:
                            d0 = st_deflection[b, j] if was else 0.0
                            r0 = st_deflection_rate[b, j] if was else fv / f[FP.FDFE_CONTACT_B_E]
                            fm = 0.5 * ((st_force[b, j] if was else 0.0) + fv)
                        defl = f[FP.OBS_PHI] * d0 + f[FP.OBS_PHI + 1] * r0 + f[FP.OBS_GAMMA] * fm
                        if ip[IP.FIRST_ORDER]:
                            rate = (fm - f[FP.FDFE_CONTACT_K_E] * defl) / f[FP.FDFE_CONTACT_B_E]
                        else:
                            rate = f[FP.OBS_PHI + 2] * d0 + f[FP.OBS_PHI + 3] * r0 + f[FP.OBS_GAMMA + 1] * fm
                        if ip[IP.FDFE_SLOPE_OBSERVER_FLIGHT] == FLIGHT.RESET and not contact:
                            defl, rate = 0.0, 0.0
                        terrain = height + defl
                        if ip[IP.FDFE_SLOPE_OBSERVER_FLIGHT] == FLIGHT.COAST or was:
                            increment = terrain - st_terrain_est[b, j]
                        else:
                            increment = 0.0
                        st_deflection[b, j], st_deflection_rate[b, j], st_terrain_est[b, j] = defl, rate, terrain
                        # the Q filter on X̂^e: ÿ = ω²(X̂^e − y) − 2ζω·ẏ, euler
                        if ip[IP.FDFE_FORCE_FORM] == FORM.DOB:
                            restart = ip[IP.FDFE_SLOPE_OBSERVER_FLIGHT] == FLIGHT.RESET and not was
                            y0 = terrain if restart else st_dob_y[b, j]
                            v0 = 0.0 if restart else st_dob_v[b, j]
                            w = f[FP.FDFE_DOB_OMEGA]
                            dob_a = w * w * (terrain - y0) - 2.0 * f[FP.FDFE_DOB_ZETA] * w * v0
                            dob_v = v0 + T * dob_a
                            st_dob_y[b, j], st_dob_v[b, j] = y0 + T * dob_v, dob_v
                    else:
                        increment = slope_in[b, j] * speed * T
                    if contact:
                        run = speed * T
                        tan = increment / run if run > 1e-9 else 0.0
                        theta = _clip(math.atan(tan), -f[FP.FDFE_SLOPE_MAX_ANGLE], f[FP.FDFE_SLOPE_MAX_ANGLE])
                    theta_hat = _predict(
                        f,
                        ip,
                        st_pred_started,
                        st_pred_last,
                        st_pred_w,
                        st_pred_lags,
                        st_pred_P,
                        st_pred_level,
                        st_pred_rate,
                        b,
                        j,
                        theta,
                        p_phi,
                        w_new,
                        P_new,
                        P_sym,
                    )
                    okj = math.isfinite(theta_hat) and math.isfinite(theta)
                    if not okj:
                        _reset_predictor(f, ip, s, b, j)
                        theta_hat, theta = 0.0, 0.0
                    theta_hat = _clip(theta_hat, -f[FP.FDFE_SLOPE_MAX_ANGLE], f[FP.FDFE_SLOPE_MAX_ANGLE])
                    if ip[IP.FDFE_FORCE_FORM] == FORM.DOB:
                        dis = _dob_force(f, dob_v, dob_a)
                    else:
                        dis = _disturbance(f, ip, theta, theta_hat, speed, vel[j], T)
                    if ip[IP.PREVIEW_ON]:  # own X̂^e stored, the leg ahead's fitted (.preview)
                        at = st_preview_at[b]
                        length = ip[IP.PREVIEW_LENGTH]
                        st_preview_terrain[b, j, at] = terrain
                        st_preview_ok[b, j, at] = contact and okj and math.isfinite(terrain) and st_mode[b, j] == VTFIC
                        k = ip[IP.AHEAD + j]
                        dxj = f[FP.PREVIEW_DX + j]
                        w = ip[IP.PREVIEW_HALF_WINDOW]
                        if k >= 0 and dxj > 0.0 and speed >= f[FP.FDFE_PREVIEW_MIN_SPEED]:
                            d = int(math.floor((dxj / speed - f[FP.FDFE_PREVIEW_LEAD]) / T + 0.5))
                            if d - w >= 1 and d + w < length:
                                dis = _preview_force(
                                    f, st_preview_terrain, st_preview_ok, b, k, at - d, w, length, T, dis
                                )
                    if ip[IP.FDFE_GATE_ON_CONTACT] and not contact:
                        dis = 0.0
                    if not math.isfinite(dis):
                        okj = False
                        dis = 0.0
                    ok[j] = okj
                    if ip[IP.FDFE_TRIGGER_ENABLED]:
                        hit = (
                            abs(fv - f_d) >= f[FP.FDFE_TRIGGER_DELTA_F_MAX]
                            or abs(dis) >= f[FP.FDFE_TRIGGER_DELTA_F_MAX]
                        )
                        st_counter[b, j] = ip[IP.TRIGGER_WINDOW] if hit else max(st_counter[b, j] - 1, 0)
                        g_on = st_counter[b, j] > 0
                    else:
                        g_on = True
                    gamma = 1.0 if g_on else 0.0
                    applied = dis if g_on else 0.0
                    f_df = f_d - applied if ip[IP.FDFE_TARGET_SIGN] == SIGN.MINUS else f_d + applied
                    st_contact[b, j] = contact
                    st_theta[b, j] = theta
                    diag[6, b, j] = 1.0 if contact else 0.0
                else:
                    diag[6, b, j] = 1.0 if fv > 0.0 else 0.0
                fi = f_df
                if ip[IP.FCAC_ENABLED]:
                    ref = f_df if ip[IP.FCAC_ERROR] == FCAC_ERROR.DF else f_d
                    fi = f_df + _feed(f, ip, ref - fv)
                if level == 3:  # a residual controller's offset on the chain's target; NaN: IC for the leg
                    offset = ext[b, j]
                    if math.isfinite(offset):
                        fi = fi + offset
                    else:
                        ok[j] = False
                elif level == 4:  # per-leg impedance (M^d, B^d, K^d): a value that is no impedance, IC's law
                    m_d, b_d, k_d = ext[b, j], ext[b, n + j], ext[b, 2 * n + j]
                    if not (math.isfinite(m_d + b_d + k_d) and m_d > 0.0 and b_d > 0.0 and k_d >= 0.0):
                        ok[j] = False
                if math.isfinite(fi) and abs(fi) > target_limit:  # a runaway law: IC's for the leg (safety)
                    ok[j], wild[j] = False, True
                f_di[j] = fi
                f_d_leg[j] = f_d
                st_force[b, j] = fv
                st_height[b, j] = height
                diag[0, b, j], diag[1, b, j], diag[2, b, j], diag[3, b, j], diag[4, b, j] = (
                    theta,
                    theta_hat,
                    dis,
                    gamma,
                    f_df,
                )
                diag[8, b, j] = 1.0 if rej[j] else 0.0
        # -- 5. modes (supervisor.update_modes) --------------------------------------------------------------
        busy = st_rd.robot_b[b, rd.MRB.IMU] or st_rd.robot_b[b, rd.MRB.ENV] or st_rd.robot_b[b, rd.MRB.ALARM]
        quiet = st_stale[b] == 0 and st_bad_body[b] == 0 and st_bad_speed[b] == 0 and not busy
        if quiet:
            for j in range(n):
                if (
                    st_mode[b, j] != 0
                    or (not ok[j])
                    or st_stuck[b, j]
                    or st_dead[b, j]
                    or st_bad_force[b, j] > 0
                    or st_bad_foot[b, j] > 0
                    or st_rd.leg_b[b, rd.MLB.WRONG, j]
                ):
                    quiet = False
                    break
        if not quiet:
            latched = False
            for j in range(n):
                latched = latched or st_mode[b, j] == STOP
            lose = ESTIMATED if estimable else HOLD  # what a wrong or lost force reading costs its leg
            for j in range(n):
                r, why = VTFIC, WHY_RECOVERED
                if (not ok[j]) and IC > r:
                    r, why = IC, (WHY_TARGET if wild[j] else WHY_ESTIMATOR)
                if st_bad_speed[b] > h and IC > r:
                    r, why = IC, WHY_SPEED
                if st_bad_body[b] > h and IC > r:
                    r, why = IC, WHY_BODY
                imu_wrong = st_rd.robot_b[b, rd.MRB.IMU]
                if imu_wrong and not ip[IP.IMU_KEEPS_LAW] and IC > r:
                    r, why = IC, WHY_IMU
                if st_rd.robot_b[b, rd.MRB.ENV] and IC > r:
                    r, why = IC, WHY_ENVELOPE
                if st_rd.robot_b[b, rd.MRB.ALARM] and IC > r:
                    r, why = IC, WHY_ALARM
                lost[j] = r == IC  # from here on: the leg must run IC's law, whatever its reading
                if imu_wrong and ip[IP.IMU_KEEPS_LAW] and r == VTFIC:  # its law on the legs' attitude, unless
                    r, why = ESTIMATED, WHY_IMU  # something above demands IC's (which keeps its own reason)
                if st_rd.leg_b[b, rd.MLB.WRONG, j] and lose > r:
                    r, why = lose, WHY_WRONG
                if st_bad_foot[b, j] > h and HOLD > r:
                    r, why = HOLD, WHY_FOOT
                if st_bad_force[b, j] > h and not st_stuck[b, j] and not st_dead[b, j] and lose > r:
                    r, why = lose, WHY_FORCE_LOST
                if st_stuck[b, j] and lose > r:
                    r, why = lose, WHY_STUCK
                if st_dead[b, j] and lose > r:
                    r, why = lose, WHY_DEAD
                if st_stale[b] > h and HOLD > r:
                    r, why = HOLD, WHY_STALE
                req[j], reason[j] = r, why
            n_hold = 0
            for j in range(n):
                if max(req[j], st_mode[b, j]) >= HOLD:
                    n_hold += 1
            for j in range(n):
                if n_hold > ip[IP.SAFETY_MAX_LEGS_IN_HOLD] and STOP > req[j]:
                    req[j], reason[j] = STOP, WHY_TOO_MANY
                if st_stale[b] > ip[IP.STALL_CYCLES] and STOP > req[j]:
                    req[j], reason[j] = STOP, WHY_STALLED
                if latched and STOP > req[j]:
                    req[j], reason[j] = STOP, WHY_LATCHED
            for j in range(n):
                old = st_mode[b, j]
                gr = st_good_run[b, j] + 1 if req[j] < old else 0
                up = gr >= ip[IP.RECOVERY_CYCLES] and old != STOP
                new = req[j] if req[j] > old else (old - 1 if up else old)
                if new == ESTIMATED and req[j] < ESTIMATED and old > ESTIMATED:
                    new = IC  # a held leg whose reading is good again has nothing to estimate
                if old == ESTIMATED and up:
                    # an estimated leg ran the law it had on its estimate: with its reading good again it
                    # goes back to what is asked of it, not through IC's law (two law switches, each a jolt)
                    new = req[j]
                st_good_run[b, j] = 0 if new != old else gr
                if new != old:
                    _log_event(s, b, time, j, old, new, reason[j] if new > old else WHY_RECOVERED)
                    if old == VTFIC and _runs_ic_law(new, lost[j]):
                        # the fallback law starts at rest: it does not inherit the failed law's momentum
                        st_v[b, j], st_a[b, j] = 0.0, 0.0
                st_mode[b, j] = new
        if quiet:
            for j in range(n):
                lost[j] = False
        degraded = False
        stop = False
        for j in range(n):
            mode = st_mode[b, j]
            degraded = degraded or mode != 0
            stop = stop or mode == STOP
            frozen[j] = mode >= HOLD
            diag[7, b, j] = mode
        out_stop[b] = stop
        # moment forces and the attitude controller (six legs with a body measurement)
        m_b = 0.0
        m_a = 0.0
        moment = has_body and ip[IP.MOMENT_ON]
        g = FP.BODY_GAINS
        lagged = ip[IP.BODY_LAG_ON]  # the LQR feeds back its model of the applied wrench (lqr.wrench_lag)
        if moment:  # the integrals as they stood before this period
            m_b = f[g + 4] * body[1] + f[g + 5] * body[3] + f[g + 6] * st_body_int_b[b]
            m_a = f[g + 8] * body[2] + f[g + 9] * body[4] + f[g + 10] * st_body_int_a[b]
            if lagged:
                m_b += f[g + 7] * st_applied_b[b]
                m_a += f[g + 11] * st_applied_a[b]
        heave = has_body and ip[IP.HEAVE_ON]
        f_z = 0.0
        if heave:
            rate = st_z_rate[b] + T / (f[FP.ATTITUDE_HEAVE_RATE_FILTER] + T) * (
                (body[0] - st_z_last[b]) / T - st_z_rate[b]
            )
            f_z = f[g] * (body[0] - st_z_ref[b]) + f[g + 1] * rate + f[g + 2] * st_body_int_z[b]
            if lagged:
                f_z += f[g + 3] * st_applied_z[b]
            st_z_last[b], st_z_rate[b] = body[0], rate
        if moment or heave:
            # the force-level terms' own integrals, so that their anti-windup (attitude.lqr.anti_windup) leaves
            # the position-level attitude's alone: while the clip holds the wrench, a mode's integral does not
            # grow where its error pushes the wrench further into the clip
            hold_z, hold_b, hold_a = False, False, False
            if ip[IP.BODY_ANTI_WINDUP]:
                clip = f[FP.ATTITUDE_MOMENT_FORCE_LIMIT]
                for j in range(n):
                    if abs(_wrench_shift(f, j, n, m_b, m_a, f_z)) > clip:
                        hold_z = (body[0] - st_z_ref[b]) * f_z > 0.0
                        hold_b = body[1] * m_b > 0.0
                        hold_a = body[2] * m_a > 0.0
                        break
            if not hold_z:
                st_body_int_z[b] += T * (body[0] - st_z_ref[b])
            if not hold_b:
                st_body_int_b[b] += T * body[1]
            if not hold_a:
                st_body_int_a[b] += T * body[2]
        attitude = has_body and ip[IP.ATTITUDE_ENABLED]
        c_z, c_b, c_a = 0.0, 0.0, 0.0  # defined on every path: step_with is inlined into loops without a body
        if attitude:
            e_z = body[0] - st_z_ref[b]
            i_z = st_int_z[b] + T * e_z
            i_b = st_int_b[b] + T * body[1]
            i_a = st_int_a[b] + T * body[2]
            c_z = f[FP.ATTITUDE_KP_HEIGHT] * e_z + f[FP.ATTITUDE_KI_HEIGHT] * i_z
            c_b = f[FP.ATTITUDE_KP_ANGLE] * body[1] + f[FP.ATTITUDE_KI_ANGLE] * i_b + f[FP.ATTITUDE_KD_ANGLE] * body[3]
            c_a = f[FP.ATTITUDE_KP_ANGLE] * body[2] + f[FP.ATTITUDE_KI_ANGLE] * i_a + f[FP.ATTITUDE_KD_ANGLE] * body[4]
            st_int_z[b], st_int_b[b], st_int_a[b] = i_z, i_b, i_a
        att_dv = f[FP.ATTITUDE_ACCELERATION_LIMIT] * T
        vlim = f[FP.IMPEDANCE_VELOCITY_LIMIT]
        dv = f[FP.SAFETY_ACCELERATION_LIMIT] * T
        sent_z, sent_b, sent_a = 0.0, 0.0, 0.0  # the wrench the clipped shifts apply (F_z = −ΣΔF, M_β = −Σx·ΔF, …)
        for j in range(n):
            fi = f_di[j]
            ic_law = degraded and _runs_ic_law(st_mode[b, j], lost[j])
            if ic_law:
                fi = f_d_leg[j]  # IC's law; an estimated leg keeps VTFIC's unless IC is required of it
                st_law_weight[b, j] = 0.0
            elif st_law_weight[b, j] < 1.0:  # handed back from IC's law: VTFIC's target blended in
                ramp = f[FP.SAFETY_HANDBACK_RAMP]
                w = min(1.0, st_law_weight[b, j] + T / ramp) if ramp > 0.0 else 1.0
                st_law_weight[b, j] = w
                if w < 1.0:
                    fi = f_d_leg[j] + w * (fi - f_d_leg[j])
            shift = 0.0
            if moment or heave:  # (m_b, m_a: 0 without the moment term; f_z: 0 without heave)
                df = _wrench_shift(f, j, n, m_b, m_a, f_z)
                shift = _clip(df, -f[FP.ATTITUDE_MOMENT_FORCE_LIMIT], f[FP.ATTITUDE_MOMENT_FORCE_LIMIT])
                fi = fi + shift
                if lagged:
                    sent_z -= shift
                    sent_b -= shift * f[FP.LEG_X + j]
                    sent_a -= shift * f[FP.LEG_Y + j]
            # Φ_F⁺ = clip(Φ_F + η·(F^e − F^d − ΔF^att)), held in flight: against the target the attitude
            # moment shifted (docs/controller.md, ic-adaptive)
            if ip[IP.ADAPTIVE_ENABLED]:
                if ic_law:
                    st_adapt[b, j] = 0.0
                else:
                    if force[j] > 0.0:
                        st_adapt[b, j] = _clip(
                            st_adapt[b, j] + f[FP.ADAPTIVE_ETA] * (force[j] - (f_d_leg[j] + shift)),
                            -f[FP.ADAPTIVE_LIMIT],
                            f[FP.ADAPTIVE_LIMIT],
                        )
                    fi = fi - st_adapt[b, j]
            diag[5, b, j] = fi
            # -- 6. impedance law (17), x⁺ = Φx + Γu (impedance.discrete_matrices), with anti-windup: a velocity
            #    beyond the limit is clipped, the position follows the clipped velocity
            u = force[j] - fi
            x0, v0, a0 = st_x[b, j], st_v[b, j], st_a[b, j]
            phi = FP.IMPEDANCE_PHI  # Φ row-major; Φ[1, 0] = Φ[2, 0] = 0: Ẋ and Ẍ do not depend on X
            p0, p1, p2 = f[phi], f[phi + 1], f[phi + 2]
            q1, q2, r1, r2 = f[phi + 4], f[phi + 5], f[phi + 7], f[phi + 8]
            g0, g1, g2 = f[FP.IMPEDANCE_GAMMA], f[FP.IMPEDANCE_GAMMA + 1], f[FP.IMPEDANCE_GAMMA + 2]
            # the law's rows as locals, overwritten for a leg with its own impedance: a kernel call returning
            # the update instead made the built-ins' inlined step about twice as slow (recommended 13 against
            # 7 µs a period, 2-core EPYC, 2026-12-23), though the branch is dead for them
            if level == 4 and not ic_law:  # this leg's own impedance (the euler rows of impedance.py, in order)
                m_d, b_d, k_d = ext[b, j], ext[b, n + j], ext[b, 2 * n + j]
                r1 = -T * k_d / m_d
                r2 = 1.0 - T * b_d / m_d
                q1 = 1.0 + T * r1
                q2 = 0.0 + T * r2
                p0 = 1.0 + T * (0.0 + T * 0.0)
                p1 = 0.0 + T * q1
                p2 = 0.0 + T * q2
                g2 = T / m_d
                g1 = T * g2
                g0 = T * T * g2
            xn = p0 * x0 + p1 * v0 + p2 * a0 + g0 * u
            vn = q1 * v0 + q2 * a0 + g1 * u
            an = r1 * v0 + r2 * a0 + g2 * u
            if level == 2 and not ic_law:  # a velocity-level controller's command replaces the law's
                vn = ext[b, j]
                an = (vn - v0) / T
                xn = x0 + T * vn
            if abs(vn) > vlim:
                v_clip = _clip(vn, -vlim, vlim)
                xn = x0 + 0.5 * T * (v0 + v_clip)
                if an * v_clip > 0:
                    an = 0.0
                vn = v_clip
            fr = frozen[j]
            if degraded and fr:
                xn, vn, an = x0, 0.0, 0.0
            att_old = st_att[b, j]
            att = 0.0
            if attitude:  # ΔX^att: PI(D) on height, pitch and roll, rate- and acceleration-limited
                desired = c_z + f[FP.LEG_X + j] * c_b + f[FP.LEG_Y + j] * c_a
                error = desired - att_old
                reach = min(
                    min(abs(error) / T, f[FP.ATTITUDE_RATE_LIMIT]),
                    math.sqrt(2.0 * f[FP.ATTITUDE_ACCELERATION_LIMIT] * abs(error)),
                )
                sign = 1.0 if error > 0 else (-1.0 if error < 0 else 0.0)
                rate = _clip(sign * reach, st_att_v[b, j] - att_dv, st_att_v[b, j] + att_dv)
                att = att_old if fr else att_old + T * rate
            att_rate = (att - att_old) / T
            v_cand = 0.0 if fr else vn + att_rate
            x_cand = st_x_out[b, j] if fr else xn + att
            # -- 7. output guard (supervisor.guard)
            v_prev, x_prev = st_v_out[b, j], st_x_out[b, j]
            vg, xg = v_cand, x_cand
            bad = not (math.isfinite(vg) and math.isfinite(xg))
            if bad:
                st_non_finite_commands[b] += 1
                vg, xg = 0.0, x_prev
            over = abs(vg) > vlim
            vg = _clip(vg, -vlim, vlim)
            jump = abs(vg - v_prev) > dv * (1 + 1e-12)
            vg = _clip(vg, v_prev - dv, v_prev + dv)
            out = False
            if ip[IP.HAS_STROKE]:
                lo, hi = f[FP.STROKE], f[FP.STROKE + 1]
                braked = False
                braking = f[FP.SAFETY_STROKE_BRAKING]  # NaN (None): no braking
                if braking > 0.0 and vg != 0.0:
                    up = vg > 0.0
                    room = max(hi - x_prev if up else x_prev - lo, 0.0)
                    cap = math.sqrt(2.0 * braking * room)
                    if abs(vg) > cap:  # the acceleration limit still binds: the clip to the end below takes the rest
                        braked = True
                        vg = max(cap, v_prev - dv) if up else min(-cap, v_prev + dv)
                        xg = min(xg, x_prev + T * vg) if up else max(xg, x_prev + T * vg)
                out = braked or xg < lo or xg > hi
                if (xg < lo and vg < 0) or (xg > hi and vg > 0):
                    vg = 0.0
                xg = _clip(xg, lo, hi)
            tripped[j, 0], tripped[j, 1], tripped[j, 2], tripped[j, 3] = bad, over, jump, out
            changed = bad or over or jump or out
            if changed and not fr:
                att = att_old + T * (vg - vn)
                xn = xg - att
            st_x[b, j], st_v[b, j], st_a[b, j], st_att[b, j] = xn, vn, an, att
            st_att_v[b, j] = (att - att_old) / T
            st_x_out[b, j], st_v_out[b, j] = xg, vg
            out_v[b, j], out_x[b, j], out_a[b, j] = vg, xg, an
        if lagged and (moment or heave):  # u_a⁺ = e^{−ω_c·T}·u_a + (1 − e^{−ω_c·T})·u, lqr.mode_model's hold
            lag = f[FP.BODY_LAG]
            st_applied_z[b] = lag * st_applied_z[b] + (1.0 - lag) * sent_z
            st_applied_b[b] = lag * st_applied_b[b] + (1.0 - lag) * sent_b
            st_applied_a[b] = lag * st_applied_a[b] + (1.0 - lag) * sent_a
        _log_trips(st_guard_trips, st_n_guard_log, st_guard_log_buf, b, tripped, time)
        if ip[IP.PREVIEW_ON]:
            st_preview_at[b] = (st_preview_at[b] + 1) % ip[IP.PREVIEW_LENGTH]


@kernel
def repeated_steps(f, ip, s, force, rel, vel, slope, speed, body, target, count, v, x, a, stop, diag):
    """``count`` steps as the compiled loops run them, fresh time stamps and the measurements ``force``,
    ``rel`` (k, B, n) cycled: what ``vtfic bench`` times as the compiled step (``kernel_step_us``)."""
    work = scratch(s.leg_f.shape[2], s.pred_w.shape[2])
    tm = np.empty(speed.shape[0])
    for k in range(count):
        tm[:] = 1e-3 * (k + 1) + s.robot_f[0, RF.LAST_TIME]
        step_with(
            f,
            ip,
            s,
            force[k % force.shape[0]],
            rel[k % rel.shape[0]],
            vel,
            slope,
            speed,
            body,
            tm,
            target,
            True,
            v,
            x,
            a,
            stop,
            diag,
            work,
            NO_EXTERNAL,
            None,
            None,
        )


def events(state: ControllerState, row: int, leg_names: tuple[str, ...]) -> list[dict]:
    """The mode-change log of one robot: time, leg, from, to, reason and the monitor's residuals."""
    out = []
    for t, leg, old, new, why, *res in state.event_log[row, : min(int(state.n_events[row]), EVENT_MAX)]:
        out.append(
            {
                "time": round(float(t), 6),
                "leg": leg_names[int(leg)],
                "from": MODE_NAMES[int(old)],
                "to": MODE_NAMES[int(new)],
                "reason": REASONS[int(why)],
                "residuals": {k: round(float(v), 3) for k, v in zip(rd.RESIDUALS, res)},
            }
        )
    return out


def guard_log(state: ControllerState, row: int, leg_names: tuple[str, ...]) -> list[dict]:
    """The first guard trips of one robot (time, leg, kind)."""
    return [
        {"time": round(float(t), 6), "leg": leg_names[int(leg)], "kind": GUARD_KINDS[int(k)]}
        for t, leg, k in state.guard_log_buf[row, : int(state.n_guard_log[row])]
    ]


def measurement_buffers(batch: int, n: int) -> MeasurementArrays:
    """Kernel measurement arrays for ``batch`` robots of ``n`` legs (the body at zero)."""
    return MeasurementArrays(
        np.empty((batch, n)),
        np.empty((batch, n)),
        np.empty((batch, n)),
        np.zeros((batch, n)),
        np.empty(batch),
        np.zeros((batch, 8)),
        np.empty(batch),
    )


def _per_robot(v):
    """A robot value: a number, or an array of one per robot (any shape with B elements)."""
    return v if isinstance(v, (float, int)) else np.reshape(v, -1)


def load_measurement(m, out: MeasurementArrays) -> bool:
    """Copy a `Measurement` into kernel arrays (legs broadcast to ``(B, n)``, robot
    values to ``(B,)``); returns whether it has a body.  A rate the plant does not report (None) reads as
    0, as in the reference."""
    out.force[...] = m.force
    out.rel[...] = m.foot_height
    out.vel[...] = m.foot_velocity
    if m.terrain_slope is not None:
        out.slope[...] = m.terrain_slope
    else:
        out.slope.fill(0.0)
    out.speed[...] = _per_robot(m.speed)
    out.time.fill(float(m.time))
    has_body = m.body_height is not None and m.pitch is not None and m.roll is not None
    if has_body:
        if out.force.shape[1] != 6:
            raise ValueError(
                f"a measurement with body attitude needs six legs, the controller has {out.force.shape[1]}"
            )
        for k, v in enumerate((m.body_height, m.pitch, m.roll, m.pitch_rate, m.roll_rate)):
            out.body[:, k] = _per_robot(0.0 if v is None else v)
        if m.specific_force is None:
            out.body[:, 5:8] = np.nan
        else:
            out.body[:, 5:8] = np.reshape(m.specific_force, (-1, 3))
    return has_body


def measurement_arrays(m, batch: int, n: int) -> tuple[MeasurementArrays, bool]:
    """A `Measurement` as new kernel arrays; and whether it has a body."""
    out = measurement_buffers(batch, n)
    return out, load_measurement(m, out)


class SlopePredictor:
    """The slope predictor (8) of ``n`` legs on its own: ``update(θ_t)`` [rad] returns θ̂_{t+1} [rad], by the
    step's own `_predict` called from Python (the oracle tests against statsmodels, the benchmark)."""

    def __init__(self, p: PredictorParams, n: int = 1):
        self.n = n
        self.packed = pack(ControllerParams().replace(fdfe={"predictor": p.model_dump()}), n)
        m = measurement_buffers(1, n)
        for a in (m.force, m.rel, m.vel, m.speed, m.time):
            a.fill(0.0)
        self.state = init(self.packed, m, False)
        order = self.state.pred_w.shape[2]
        self._scratch = (np.empty(order), np.empty(order), np.empty((order, order)), np.empty((order, order)))

    def update(self, theta) -> np.ndarray:
        """Feed θ_t [rad] (a number, or one per leg) to every leg's predictor (8); returns θ̂_{t+1} [rad], (n,)."""
        s, (f, ip) = self.state, self.packed
        theta = np.broadcast_to(np.asarray(theta, float), (self.n,))
        return np.array(
            [
                _predict(
                    f,
                    ip,
                    s.pred_started,
                    s.pred_last,
                    s.pred_w,
                    s.pred_lags,
                    s.pred_P,
                    s.pred_level,
                    s.pred_rate,
                    0,
                    j,
                    float(theta[j]),
                    *self._scratch,
                )
                for j in range(self.n)
            ]
        )

    @property
    def weights(self) -> np.ndarray:
        """The ARIMA-RLS coefficients, (n, p)."""
        return self.state.pred_w[0]

    @property
    def covariance(self) -> np.ndarray:
        """The RLS (or Kalman) covariance, (n, q, q)."""
        return self.state.pred_P[0]


class CompiledController:
    """Every built-in controller on the kernels of this module (`VTFICController`
    is this class with default leg names): ``reset(m)``, ``step(m, target_force) -> Command``, the counters,
    ``snapshot``/``restore``; ``shape`` (n_legs,) or (batch, n_legs)."""

    def __init__(self, params: ControllerParams, shape: tuple[int, ...], leg_names: tuple[str, ...]):
        if len(shape) not in (1, 2):
            raise ValueError(f"the controller takes shape (n_legs,) or (batch, n_legs), got {shape}")
        self.params, self.shape, self.leg_names = params, tuple(shape), leg_names
        self.batch, self.n = (1, shape[0]) if len(shape) == 1 else shape
        self.packed = pack(params, self.n)
        fd = params.fdfe
        self.needs_slope = fd.enabled and fd.slope.source == "oracle"
        self.state: ControllerState | None = None
        self.diagnostics: dict[str, np.ndarray] = {}
        self._in = measurement_buffers(self.batch, self.n)  # refilled every step (the kernel copies them)
        self._target = np.empty(self.batch)
        self._step_into = None  # step_into's entry point for these buffers' types (kernels.entry_point)

    def reset(self, m) -> None:
        """Start a run from the first measurement ``m``: the state of `init`, the diagnostics at zero."""
        has_body = load_measurement(m, self._in)
        self.state = init(self.packed, self._in, has_body)
        self.diagnostics = {k: np.zeros(self.shape) for k in DIAGNOSTICS}

    def step(self, m, target_force=None):
        """One control period on the measurement ``m`` for the nominal target F^d(t) ``target_force`` [N]
        (default ``params.target_force``): the state advances in place (`step_into`) and ``diagnostics``
        holds the period's named diagnostics; returns the command (foot velocity [m/s], position [m],
        acceleration [m/s²], each of ``shape``; ``stop`` if any robot stops)."""
        if self.needs_slope and m.terrain_slope is None:
            raise ValueError("fdfe.slope.source = 'oracle' needs Measurement.terrain_slope")
        has_body = load_measurement(m, self._in)
        target = self._target
        target[...] = self.params.target_force if target_force is None else target_force
        v, x, a, stop, diag = new_outputs(self.batch, self.n)  # fresh: a caller may keep the command
        args = (self.packed.f, self.packed.i, self.state, *self._in, target, has_body, v, x, a, stop, diag)
        if self._step_into is None:
            self._step_into = entry_point(step_into, args)
        self._step_into(*args)
        shape = self.shape
        self.diagnostics = named_diagnostics(diag, shape)
        return Command(
            velocity=v.reshape(shape), position=x.reshape(shape), acceleration=a.reshape(shape), stop=bool(stop.any())
        )

    # counters (summed over a batch)
    @property
    def non_finite_commands(self) -> int:
        """Non-finite commands the guard replaced, summed over the batch."""
        return int(cast(ControllerState, self.state).non_finite_commands.sum())  # set by reset()

    @property
    def rejected_samples(self) -> int:
        """Measurement samples the checks rejected, summed over the batch."""
        return int(cast(ControllerState, self.state).rejected_samples.sum())  # set by reset()

    @property
    def guard_trips(self) -> dict[str, int]:
        """The guard's trips by kind (`GUARD_KINDS`), summed over the batch."""
        # self.state: set by reset()
        return {k: int(cast(ControllerState, self.state).guard_trips[:, i].sum()) for i, k in enumerate(GUARD_KINDS)}

    @property
    def mode_changes(self) -> list[dict]:
        """The logged mode changes (`events`) of every robot, one robot after another."""
        # self.state: set by reset()
        return [e for b in range(self.batch) for e in events(cast(ControllerState, self.state), b, self.leg_names)]

    @property
    def monitor(self) -> dict:
        """The body monitor's counters and peak residuals (`vtfic.control.redundancy.summary`)."""
        return rd.summary(cast(ControllerState, self.state).rd)  # set by reset()

    @property
    def guard_log(self) -> list[dict]:
        """The logged guard trips (`guard_log`) of every robot, one robot after another."""
        # self.state: set by reset()
        return [e for b in range(self.batch) for e in guard_log(cast(ControllerState, self.state), b, self.leg_names)]

    def snapshot(self) -> ControllerState:
        """A copy of the state, for `restore`."""
        return copy_state(cast(ControllerState, self.state))  # set by reset()

    def restore(self, snap: ControllerState) -> None:
        """Go back to a `snapshot` (a copy of it: the snapshot stays reusable)."""
        self.state = copy_state(snap)
