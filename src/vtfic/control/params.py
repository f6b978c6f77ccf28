"""Controller parameters: the one source of defaults for every controller option.

Each ambiguity of the paper is a named option here.  The docstring of each
field says what the paper prints, and why the default was chosen; see
``docs/controller.md`` and ``docs/equations.md`` for the derivations.
All values are SI: forces [N], times [s], speeds [m/s], angles [rad].
"""

from __future__ import annotations

from typing import Literal

from pydantic import model_validator

from ..interfaces import DEFAULT_SPACING
from ..validation import Params, field


class ImpedanceParams(Params):
    """Velocity-level impedance law, eq. (1)/(17): ``M·X⃛ + B·Ẍ + K·Ẋ = F^e − F^di``.

    The output is the commanded foot velocity Ẋ^c (Z up).  The paper calls B
    "stiffness" and K "damping"; the names are swapped, the numbers kept.
    """

    M_d: float = field(2.0, unit="kg·s", gt=0, doc="jerk coefficient M^d")
    B_d: float = field(500.0, unit="N·s²/m", gt=0, doc="acceleration coefficient B^d")
    K_d: float = field(8.0, unit="N·s/m", ge=0, doc="velocity coefficient K^d")
    discretisation: Literal["euler", "zoh"] = field(
        "euler",
        doc="'euler': explicit Euler as printed in (17) (stable only for "
        "T < 2M/(B+m^e) ≈ 7 ms); 'zoh': exact zero-order-hold discretisation of the linear law",
    )
    velocity_limit: float = field(1.0, unit="m/s", gt=0, doc="|Ẋ^c| limit (§3.3), with anti-windup")


class SlopeParams(Params):
    """Where the slope angle θ_t of eq. (4)–(7) comes from."""

    source: Literal["foot-path", "terrain-observer", "oracle"] = field(
        "terrain-observer",
        doc="'foot-path': eq. (7) as printed, the slope of the foot's own path "
        "(tanθ = ΔX^a/(v0·T)) — positive velocity feedback, the paper's flaw; "
        "'terrain-observer': invert the contact model from the measured force "
        "(δ̂ from F^e, X̂^e = X^a + δ̂; across flight see observer_flight); "
        "'oracle': the true terrain slope from the measurement (analysis only)",
    )
    observer_model: Literal["P1", "P2"] = field(
        "P1",
        doc="contact model the terrain observer inverts: 'P1' m^e·δ̈ + b^e·δ̇ + k^e·δ = F^e "
        "(the paper's eq. 2), 'P2' without the mass term; match it to the terrain",
    )
    observer_flight: Literal["coast", "reset"] = field(
        "coast",
        doc="terrain observer across a flight phase: 'coast' (default) — the filter runs on through the "
        "flight with F^e = 0, so δ̂ relaxes as an unloaded spring-damper does (a compliance that keeps its "
        "deflection through a short bounce, as the MuJoCo robot's wheel suspension); 'reset' — a touchdown "
        "starts from δ̂ = 0 (a ground without memory, the reduced plants' contact; the earlier default). On "
        "MuJoCo 'reset' read each stone's bounce as a 0.2 m drop and then a climb (θ ≈ +11° on average, the "
        "muddy road pitched the body 9°); 'coast' is as good or better on every paper scenario on both plants",
    )
    contact_threshold: float = field(0.0, unit="N", ge=0, doc="q^f = 1 when F^e > this (eq. 6 prints > 0)")
    max_angle: float = field(
        1.4, unit="rad", gt=0, le=1.5607, doc="|θ| is limited to this below π/2 so tanθ and 1/cosθ stay finite"
    )


class PredictorParams(Params):
    """One-step-ahead slope prediction θ̂_{t+1}, eq. (8) ("ARIMA", order not given)."""

    kind: Literal["arima-rls", "kalman", "hold", "linear"] = field(
        "arima-rls",
        doc="'arima-rls': AR(p) on the differenced series fitted online by "
        "recursive least squares (an online ARIMA(p,1,0)); 'kalman': level+rate Kalman "
        "filter (≈ ARIMA(0,2,2)); 'hold': θ̂ = θ_t; 'linear': θ̂ = 2θ_t − θ_{t−1}",
    )
    ar_order: int = field(2, unit="", ge=1, le=8, doc="p of the AR part (arima-rls)")
    forgetting: float = field(0.995, unit="", gt=0.5, le=1.0, doc="RLS forgetting factor λ")
    initial_covariance: float = field(1e3, unit="", gt=0, doc="RLS P(0) = this·I")
    covariance_trace_cap: float = field(
        1e6, unit="", gt=0, doc="tr(P) is scaled back to this (guards the wind-up on a constant series)"
    )
    coefficient_bound: float = field(
        2.0, unit="", gt=0, doc="|AR coefficient| bound; a larger estimate is rejected for this step"
    )
    kalman_q_level: float = field(1e-8, unit="rad²", ge=0, doc="Kalman process noise on the level")
    kalman_q_rate: float = field(1e-8, unit="rad²", ge=0, doc="Kalman process noise on the per-step rate")
    kalman_r: float = field(1e-6, unit="rad²", gt=0, doc="Kalman measurement noise")


class ContactModelParams(Params):
    """The controller's model of the foot-terrain contact, eq. (2) and (9)–(11)."""

    m_e: float = field(66.7, unit="kg", ge=0, doc="m^e (robot mass per leg)")
    b_e: float = field(4000.0, unit="N·s/m", gt=0, doc="terrain damping b^e")
    k_e: float = field(5000.0, unit="N/m", gt=0, doc="terrain stiffness k^e")


class ImpactParams(Params):
    """Impact force F^incline = y(ΔT) of eq. (9)–(11), closed form."""

    v_hit: Literal["normal", "paper", "relative"] = field(
        "normal",
        doc="v_hit0: 'normal' v0·sinθ (the normal velocity component); "
        "'paper' v0/sinθ as printed (singular at θ = 0: guarded by min_sin); "
        "'relative' v0·sinθ − Ẋ^a·cosθ (normal approach speed of a moving foot)",
    )
    gravity_feedthrough: bool = field(
        False,
        doc="add the printed [0 m]·u = m^e·g·cosθ of eq. (10) (≈ 640 N even on flat "
        "ground: the weight is already in F^d, so off by default)",
    )
    min_sin: float = field(
        1e-6,
        unit="",
        gt=0,
        lt=0.1,
        doc="'paper' v_hit: |sinθ| below this gives v_hit0 = 0, so v0/sinθ is never inf/NaN",
    )
    horizon: float | None = field(None, unit="s", gt=0, doc="ΔT at which y(ΔT) is evaluated; None = the control period")


class TriggerParams(Params):
    """Event trigger Γ, eq. (16), made causal: a past window (t − W, t]."""

    enabled: bool = field(True, doc="off: Γ = 1 always")
    delta_f_max: float = field(150.0, unit="N", gt=0, doc="ΔF_max")
    window: float | None = field(
        0.02,
        unit="s",
        gt=0,
        doc="W: Γ_t = 1 if |F^e − F^d| ≥ ΔF_max or |F^dis| ≥ ΔF_max at any sample in "
        "(t − W, t]. None = one control period (the instantaneous test). The printed "
        "window (t, t+ΔT) is non-causal.",
    )


class DobParams(Params):
    """Disturbance observer of the terrain's motion under the foot (force form ``'dob'``).

    The terrain observer's X̂^e (the foot's height plus the contact deflection the force implies) passes
    a second-order Q filter Q(s) = ω_q²/(s² + 2ζω_q·s + ω_q²) in state-variable form, whose states give
    the terrain's velocity v̂ and acceleration â directly (no difference quotient), each saturated;
    F^dis = K^d·v̂ + B^d·â.  It is the filtered form of what ``'ff'`` attempts with v0·tanθ̂ and a
    one-period difference (Ohnishi's DOB; Q sets the bandwidth against the noise it passes)."""

    omega: float = field(
        250.0,
        unit="rad/s",
        gt=0,
        le=1900,
        doc="ω_q, the Q filter's natural frequency (ω_q·T < 2 keeps the filter stable at T = 1 ms)",
    )
    zeta: float = field(0.7, unit="", gt=0, le=5, doc="ζ, its damping ratio")
    velocity_max: float = field(1.0, unit="m/s", gt=0, doc="|v̂| saturation (the leg's velocity limit)")
    acceleration_max: float = field(200.0, unit="m/s²", gt=0, doc="|â| saturation (the output guard's limit)")
    lead: float = field(
        0.0, unit="s", ge=0, le=0.05, doc="τ: the velocity fed forward is v̂ + τ·â, a lead over the actuator's lag"
    )


class PreviewParams(Params):
    """Wheelbase preview (the ``lqr-preview`` preset; `vtfic.control.preview`): a leg with a leg ahead on
    its track takes the terrain that leg's observer has seen (X̂^e), delayed by their x offset at the measured
    speed less a lead, and differentiates it by a zero-phase quadratic fit over a window of the past.

    On the hexagon RF→RH and LF→LH share tracks (Δx = l); RM and LM have no leg ahead and keep their own
    estimate.  The window's centre is d = round((Δx/v0 − lead)/T) periods old.  The leg falls back to its
    own F^dis when a sample of the window was not valid (the leg ahead off the ground, its estimate
    invalid, or that leg not in VTFIC mode), when v0 < ``min_speed``, or when the window does not fit in
    the buffer's past.  It needs the terrain observer's estimate: force form ``'dob'``."""

    enabled: bool = field(False, doc="off: every leg uses its own estimate")
    lead: float = field(
        0.003,
        unit="s",
        ge=0,
        le=0.2,
        doc="how much earlier than the leg's own arrival the terrain is taken: the force chain's "
        "lag (actuator, impedance law); tuned on the reduced robot (docs/controller.md)",
    )
    smoothing: float = field(
        0.02,
        unit="s",
        gt=0,
        le=0.2,
        doc="half-width of the quadratic fit's window (w = smoothing/T periods, at least 1): "
        "the wheel's own bounce in the force is averaged out at no phase cost",
    )
    horizon: float = field(
        4.0,
        unit="s",
        gt=0,
        le=20,
        doc="the longest delay kept (the buffer's length): Δx/v0 above it falls back "
        "(at l = 1.2 m: speeds below 0.3 m/s)",
    )
    min_speed: float = field(0.2, unit="m/s", ge=0, le=10, doc="below this the delay is not trusted: own estimate")


class FDFEParams(Params):
    """Foot-end disturbance force estimator (§3.2): F^df = F^d ∓ Γ·q^f·F^dis."""

    enabled: bool = field(False, doc="off: F^df = F^d")
    slope: SlopeParams = SlopeParams()
    predictor: PredictorParams = PredictorParams()
    contact: ContactModelParams = ContactModelParams()
    impact: ImpactParams = ImpactParams()
    trigger: TriggerParams = TriggerParams()
    dob: DobParams = DobParams()
    preview: PreviewParams = PreviewParams()
    force_form: Literal["printed", "relative-impact", "ff", "dob"] = field(
        "relative-impact",
        doc="'printed' (15)/(17): F^inc·cosθ + B^d(v0/cosθ − v0·cosθ)·sinθ + K^d·Ẋ^a; "
        "'relative-impact': F^inc(v0·sinθ − Ẋ^a·cosθ)·cosθ + B^d(v0/cosθ − v0·cosθ)·sinθ "
        "(the foot's own motion enters only through the approach speed); "
        "'ff': K^d·v̂_z + B^d·â_z with v̂_z = v0·tanθ̂_{t+1}, â_z = (v̂_z − v0·tanθ_t)/T, "
        "the force the impedance law needs to move the foot along the terrain; "
        "'dob': K^d·v̂ + B^d·â from the Q-filtered terrain estimate (DobParams; needs the terrain observer)",
    )
    target_sign: Literal["minus", "plus"] = field(
        "minus", doc="F^df = F^d − F^dis as in (17) ('minus'), or F^d + F^dis as in §3.1 ('plus')"
    )
    gate_on_contact: bool = field(True, doc="multiply the whole F^dis by q^f (not only θ)")

    @model_validator(mode="after")
    def _dob_needs_the_terrain(self):
        if self.force_form == "dob" and self.slope.source != "terrain-observer":
            raise ValueError(
                f"force_form = 'dob' filters the terrain observer's estimate: slope.source must be "
                f"'terrain-observer', not {self.slope.source!r}"
            )
        if self.preview.enabled and self.force_form != "dob":
            raise ValueError(
                f"preview.enabled hands the terrain observer's estimate to the leg behind: force_form "
                f"must be 'dob', not {self.force_form!r}"
            )
        return self


class FCACParams(Params):
    """Force convergence acceleration controller, eq. (18): F^di = F^df + feed(e)."""

    enabled: bool = field(False, doc="off: F^di = F^df")
    form: Literal["power", "log", "linear"] = field(
        "power",
        doc="'power' K·sign(e)·|e|^m (eq. 18 for any real m ≥ 0; m = 0 is a relay); "
        "'log' K·sign(e)·ln(1+|e|) (Fig. 10); 'linear' K·e",
    )
    K: float = field(4.5e-5, unit="N^(1−m)", ge=0, doc="feed-forward gain K")
    m: float = field(3.0, unit="", ge=0, le=8, doc="power m")
    error_saturation: float | None = field(
        500.0, unit="N", gt=0, doc="|e| is saturated at this before the power; None = no saturation"
    )
    error: Literal["df", "d"] = field(
        "df", doc="e = F^df − F^e (paper) or F^d − F^e (needed with the sustained 'ff' form)"
    )


class AdaptiveParams(Params):
    """Adaptive force tracking (Jung, Hsia & Bonitz 2004; ``docs/controller.md``, baseline ``ic-adaptive``):
    F^di = F^df − Φ_F with Φ_F⁺ = Φ_F + η·(F^e − F^d) in contact, |Φ_F| ≤ ``limit``."""

    enabled: bool = field(False, doc="off: Φ_F = 0")
    eta: float = field(
        0.05,
        unit="-",
        gt=0,
        le=1,
        doc="η: the fraction of each period's force error added to Φ_F "
        "(per period; the sampled loop's bound: vtfic stability --preset ic-adaptive)",
    )
    limit: float = field(300.0, unit="N", gt=0, le=1e5, doc="|Φ_F| bound (anti-windup)")


class GeometryParams(Params):
    """Leg geometry used by the slope model (4)–(7) and the attitude controller (six legs)."""

    spacing: float = field(DEFAULT_SPACING, unit="m", gt=0, le=10, doc="front–hind leg spacing l of the hexagon")
    q_alpha: Literal["geometric", "printed"] = field(
        "geometric",
        doc="Q^α of the slope model: 'geometric' [1,2,1,−1,−2,−1] (consistent with the "
        "paper's distances) or 'printed' [1,3,1,−1,−3,−1]; the attitude controller always uses the geometry",
    )


class BodyLQRParams(Params):
    """Full-body LQR with integral action for the force-level body terms (the ``lqr-preview`` preset;
    `vtfic.control.lqr`).

    Each body mode — heave z, pitch β, roll α — is a mass (or inertia) driven by the wrench the six target
    shifts give, I·q̈ = −u + k_tip·q (u opposes q), with state [q, q̇, ∫q], sampled at the control period
    (zero-order hold on u, the integral summed as the controller sums it).  The gain minimises Σ xᵀQx + uᵀRu
    with Bryson's weights Q = diag(1/q_max², 1/q̇_max², 1/∫q_max²), R = 1/u_max²
    (``scipy.linalg.solve_discrete_are``; python-control's ``dlqr`` is the oracle in the tests).  The wrench is
    delivered through the per-leg force loops, which ``force_loop`` models: 'lag' (the default) as a first-order
    lag at their bandwidth, so the state gains the applied wrench u_a and the law is u = G·[q, q̇, ∫q, u_a];
    'ideal' takes them as instantaneous (as before 2026-12-25; at the default impedance its pitch and roll loops
    are then unstable once the 1.5 Hz loops are put back, `vtfic.control.lqr`).  With equal weight on each leg's
    force the optimal allocation of the wrench over the legs is the least-squares one the moment and heave terms
    use, so the six-input LQR is these three modal problems.  It replaces the moment_*/heave_* gains.

    The per-leg clip is modelled twice: the applied wrench u_a is built from the clipped shifts, and
    ``anti_windup`` keeps the integral action from winding up while the clip holds the wrench
    (docs/controller.md, "lqr-preview")."""

    enabled: bool = field(False, doc="on: the moment and heave gains come from the LQR")
    mass: float = field(400.0, unit="kg", gt=0, le=1e5, doc="body mass (the reduced robot's)")
    pitch_inertia: float = field(125.0, unit="kg·m²", gt=0, le=1e5)
    roll_inertia: float = field(70.0, unit="kg·m²", gt=0, le=1e5)
    com_height: float = field(
        0.0,
        unit="m",
        ge=0,
        le=5,
        doc="h: the centre of mass above the feet; tipping adds k_tip = m·g·h to pitch and "
        "roll (0 on the reduced robot, whose legs are vertical forces at the body)",
    )
    max_height: float = field(0.01, unit="m", gt=0, le=1, doc="Bryson weight: z − z_ref")
    max_heave_rate: float = field(0.1, unit="m/s", gt=0, le=10)
    max_height_integral: float = field(0.005, unit="m·s", gt=0, le=10)
    max_angle: float = field(0.005, unit="rad", gt=0, le=1, doc="Bryson weight: pitch and roll")
    max_angle_rate: float = field(0.05, unit="rad/s", gt=0, le=10)
    max_angle_integral: float = field(0.002, unit="rad·s", gt=0, le=10)
    max_force: float = field(300.0, unit="N", gt=0, le=1e5, doc="Bryson weight: the heave force F_z")
    max_moment: float = field(300.0, unit="N·m", gt=0, le=1e5, doc="Bryson weight: the moments M_β, M_α")
    anti_windup: bool = field(
        True,
        doc="conditional integration: while the wrench's shifts exceed the per-leg clip "
        "(``moment_force_limit``), a mode's ∫q does not grow in the direction that pushes its wrench further "
        "into the clip (off: the integral runs on, as before 2026-12-24; on MuJoCo's class E roads it then "
        "winds up and rolls the body past 20°)",
    )
    force_loop: Literal["ideal", "lag"] = field(
        "lag",
        doc="the legs' force loops in the LQR's model: 'lag', a first-order lag at ``force_loop_bandwidth``; "
        "'ideal', instantaneous (the design before 2026-12-25)",
    )
    force_loop_bandwidth: float | None = field(
        None,
        unit="Hz",
        gt=0,
        le=1000,
        doc="the force loops' bandwidth in the 'lag' model; null (the default): the −3 dB frequency of a "
        "leg's force loop, the impedance law on the contact model k^e, b^e (`vtfic.control.lqr."
        "force_loop_bandwidth`; 1.5 Hz at the defaults)",
    )


class AttitudeParams(Params):
    """Body roll, pitch and height controller (six legs), distributed through the leg positions.

    ΔX^att_i = c_z + x_i·c_β + y_i·c_α with c = kp·e + ki·∫e (+ kd·ė for the angles), e the
    measured roll α, pitch β [rad] and height z − z_ref [m] (z_ref: height at reset).
    The leg's command is X^c_i + ΔX^att_i; its velocity adds ΔẊ^att_i.  The integral
    action is what holds the neutral body modes (docs/equations.md §3): a
    proportional term alone only divides the drift by 1 + kp.  Active only when the
    measurement carries the body's attitude and height.

    Position corrections alone cannot hold a *moment*: under force control a leg
    yields until its force is back at target (the impedance law turns a lasting
    force error into a ramp).  A robot whose centre of mass sits h above the
    ground (the MuJoCo robot: ≈ 0.9 m) tips like an inverted pendulum with
    stiffness m·g·h once tilted, so the target forces also get
    ΔF_i = −M_β·x_i/Σx² − M_α·y_i/Σy² with M = K·angle + D·rate (+ K_I·∫angle)
    (Σ ΔF = 0, the weight is unchanged), |ΔF_i| ≤ ``moment_force_limit``.  With heave gains the
    targets also carry −F_z/n, F_z = K_z·(z − z_ref) + D_z·ż + K_Iz·∫(z − z_ref): together the body
    wrench (F_z, M_β, M_α) of modal skyhook control, allocated over the legs by least squares
    (the ``skyhook`` preset, docs/controller.md).
    """

    enabled: bool = field(True, doc="off: ΔX^att = 0 (the body pose is then neutral)")
    kp_height: float = field(0.5, unit="-", ge=0, le=100)
    ki_height: float = field(2.0, unit="1/s", ge=0, le=1000)
    kp_angle: float = field(0.5, unit="1/rad", ge=0, le=100, doc="per metre of lever arm")
    ki_angle: float = field(2.0, unit="1/(rad·s)", ge=0, le=1000)
    kd_angle: float = field(
        0.0, unit="s/rad", ge=0, le=10, doc="rate term (through the tyre damper with a period of delay: keep small)"
    )
    rate_limit: float = field(
        0.2, unit="m/s", gt=0, le=10, doc="|dΔX^att/dt| limit: the correction ramps, it never steps the command"
    )
    acceleration_limit: float = field(
        50.0,
        unit="m/s²",
        gt=0,
        le=1e4,
        doc="|d²ΔX^att/dt²| limit: the correction's velocity ramps too, and it brakes "
        "in time (|ΔẊ^att| ≤ √(2·a·|e|)) so it does not overshoot; without it the "
        "first period of a correction asks 0.2 m/s in 1 ms, beyond the output "
        "guard's 200 m/s² (safety.acceleration_limit)",
    )
    moment_stiffness: float = field(
        6000.0,
        unit="N·m/rad",
        ge=0,
        le=1e7,
        doc="force-level attitude term: target forces shifted to give the moment "
        "−(K·angle + D·rate) (0: off); must exceed m·g·h_CoM to hold a body whose "
        "centre of mass is h_CoM above the ground",
    )
    moment_damping: float = field(1500.0, unit="N·m·s/rad", ge=0, le=1e7)
    moment_integral: float = field(
        0.0,
        unit="N·m/(rad·s)",
        ge=0,
        le=1e7,
        doc="K_I: the moment also gets K_I·∫angle (the skyhook preset's attitude PI)",
    )
    heave_stiffness: float = field(
        0.0,
        unit="N/m",
        ge=0,
        le=1e7,
        doc="K_z of the heave force F_z = K_z·(z − z_ref) + D_z·ż + K_Iz·∫(z − z_ref), "
        "taken off every leg's target as F_z/n (0 with D_z and K_Iz: off)",
    )
    heave_damping: float = field(0.0, unit="N·s/m", ge=0, le=1e7, doc="D_z: skyhook damping of the heave")
    heave_integral: float = field(0.0, unit="N/(m·s)", ge=0, le=1e8, doc="K_Iz")
    heave_rate_filter: float = field(
        0.005,
        unit="s",
        gt=0,
        le=1.0,
        doc="τ of the first-order low-pass on the body height's one-period difference "
        "that gives ż (the measurement has no heave rate)",
    )
    moment_force_limit: float = field(
        150.0,
        unit="N",
        gt=0,
        le=1e5,
        doc="|ΔF| per leg of the force-level terms (moment and heave): every target stays ≥ F^d − this",
    )
    lqr: BodyLQRParams = BodyLQRParams()

    @property
    def moment_on(self) -> bool:
        """Whether the force-level moment term runs (``moment_stiffness: 0`` is the position-only controller)."""
        return self.enabled and (self.moment_stiffness > 0 or self.lqr.enabled)

    @property
    def heave_on(self) -> bool:
        """Whether the force-level heave term runs (any heave gain > 0)."""
        gains = self.heave_stiffness + self.heave_damping + self.heave_integral
        return self.enabled and (gains > 0 or self.lqr.enabled)


class SafetyParams(Params):
    """Measurement checks, degraded modes and the output guard (the compiled step, ``vtfic.control.compiled``).

    Every cycle, per leg: a non-finite or out-of-range sample is rejected before
    anything else uses it (clamping would not remove NaN); the last good value
    stands in for at most ``hold_cycles``, then the leg degrades:
    VTFIC → IC (estimator inputs lost: attitude, speed; or a target beyond ``target_limit``) → hold position (force or
    foot position lost) → controlled stop of the robot (more than
    ``max_legs_in_hold`` legs in hold, or no fresh measurement for ``stall_time``).
    A leg steps back up one mode after its inputs are good for ``recovery_time``;
    the stop is latched.
    """

    force_min: float = field(-500.0, unit="N", le=0, doc="a reading below this is invalid")
    force_max: float = field(20000.0, unit="N", gt=0, doc="a reading above this is invalid")
    force_jump_max: float = field(5000.0, unit="N", gt=0, doc="a change larger than this in one cycle is a spike")
    foot_limit: float = field(5.0, unit="m", gt=0, doc="|foot position| above this is invalid")
    foot_velocity_limit: float = field(20.0, unit="m/s", gt=0)
    attitude_limit: float = field(0.7, unit="rad", gt=0, le=1.5, doc="|roll|, |pitch| above this is invalid")
    body_height_limit: float = field(10.0, unit="m", gt=0)
    speed_max: float = field(10.0, unit="m/s", gt=0)
    stuck_cycles: int = field(
        50,
        unit="cycles",
        ge=2,
        doc="identical force readings while the foot moves more than stuck_motion mean a stuck sensor",
    )
    stuck_motion: float = field(1e-3, unit="m")
    stuck_min_force: float = field(
        5.0, unit="N", ge=0, doc="readings at or below this (foot in the air) are never called stuck"
    )
    dead_drop: float = field(
        0.1,
        unit="m",
        gt=0,
        doc="a reading of no contact while the foot descends more "
        "than this is a dead sensor (56 fault-free runs of every scenario never exceeded 0.08 m)",
    )
    target_limit: float | None = field(
        1e6,
        unit="N",
        gt=0,
        doc="a target force F^di beyond ±this is a runaway law, not a demand: the leg runs IC's law from that "
        "period until its targets are plausible for recovery_time (null: no check).  The default lies far "
        "above what a working law asks for (the built-ins' transients in flight peak at 4.2e5 N, vtfic-ff's "
        "on one leg over the single slope, P1, 1 m/s) and far below a runaway (vtfic-paper's 1e9 N within a period)",
    )
    hold_cycles: int = field(20, unit="cycles", ge=0, doc="how long the last good value may stand in")
    recovery_time: float = field(0.2, unit="s", ge=0)
    handback_ramp: float = field(
        0.0,
        unit="s",
        ge=0,
        le=5,
        doc="a leg handed back from IC's law to VTFIC's blends its target from F^d to "
        "VTFIC's F^di over this time, so the other legs feel no step (0: at once)",
    )
    max_legs_in_hold: int = field(2, unit="legs", ge=0)
    stall_time: float = field(0.05, unit="s", gt=0, doc="no fresh measurement for this long: stop")
    acceleration_limit: float = field(200.0, unit="m/s²", gt=0, doc="|ΔẊ^c|/T limit of the output guard")
    stroke_braking: float | None = field(
        None,
        unit="m/s²",
        gt=0,
        le=1e4,
        doc="the output guard brakes a leg into either end of its stroke at this deceleration: a command "
        "towards an end is at most √(2·a·room), the room being what is left of the stroke.  null (the "
        "default): no braking, a leg that meets its end stops there within a period.  Off by default because "
        "its effect on MuJoCo was mixed (docs/faults.md): at 4.9 m/s² (g/2) it keeps force-step's robot on "
        "its wheels and its body monitor quiet, but on the leaderboard's softest and stiffest grounds it "
        "costs recommended and raises alarms of its own",
    )
    stroke: tuple[float, float] | None = field(
        None, unit="m", doc="commanded foot position range (leg frame); null: unlimited. Set from the plant"
    )


class RedundancyParams(Params):
    """Analytical redundancy: the six forces, the IMU and the body's equations as one sensor.

    The body (mass m, inertias I_β, I_α; legs at x_i, y_i) obeys
    ``Σ F_i = m·f_z``, ``Σ x_i·F_i = I_β·β̈`` and ``Σ y_i·F_i = I_α·α̈`` (f_z: the
    accelerometer's specific force along body z).  The three residuals, low-passed
    at ``filter_hz`` and divided by their noise levels, feed a two-sided CUSUM
    each; the IMU's angles against its own integrated rates give two more.  An
    alarm is isolated to the leg whose signature (1, x_i, y_i) fits the residual
    best and clearly better than the next (``isolation_ratio``), or to the IMU.
    Details and the derivation: ``docs/redundancy.md``; code: `vtfic.control.redundancy`.

    The noise levels are the peak residuals of fault-free motion on a plant, not a
    per-scenario tuning: a scenario sets them, and the filter, from its plant kind
    (``vtfic.sim.scenario.REDUNDANCY``); the defaults here are the six-leg
    reduced plant's.  ``mass`` null: m = 6·F^d/g (what the plant uses unless told).
    """

    enabled: bool = field(True, doc="off: no residuals, a lost force sensor holds its leg as before")
    mass: float | None = field(None, unit="kg", gt=0, le=1e5, doc="body mass m; null: 6·F^d/g")
    inertia_roll: float = field(70.0, unit="kg·m²", gt=0, le=1e5, doc="I_α about the body's x axis")
    inertia_pitch: float = field(125.0, unit="kg·m²", gt=0, le=1e5, doc="I_β about the body's y axis")
    contact_depth: float = field(
        0.0,
        unit="m",
        ge=0,
        le=100,
        doc="h: the wheel contacts' depth below the "
        "centre of mass, the lever of the horizontal contact forces (from the plant)",
    )
    leg_mass: float = field(
        0.0,
        unit="kg",
        ge=0,
        le=1e4,
        doc="m_l: mass that moves with each foot relative to the body (set from the plant: 0 for massless legs)",
    )
    filter_hz: float = field(20.0, unit="Hz", gt=0, le=500, doc="first-order low-pass of every residual")
    sampling_slack: float = field(
        0.5,
        unit="-",
        ge=0,
        le=10,
        doc="κ: a residual within κ·(filtered Σ|a_i|·|ΔF_i| per period) of zero is no "
        "evidence (a force that jumps within a period reaches the rates only in part)",
    )
    noise_heave: float = field(6.0, unit="N", gt=0, le=1e5, doc="noise level of Σ F − m·f_z")
    noise_pitch: float = field(4.0, unit="N·m", gt=0, le=1e5, doc="noise level of Σ x·F − I_β·β̈")
    noise_roll: float = field(4.0, unit="N·m", gt=0, le=1e5, doc="noise level of Σ y·F − I_α·α̈")
    noise_attitude: float = field(
        0.005, unit="rad", gt=0, le=0.5, doc="noise level of the IMU's angle against its integrated rate"
    )
    cusum_drift: float = field(
        1.5, unit="noise levels", gt=0, le=100, doc="ν: a residual below ν noise levels never accumulates"
    )
    cusum_threshold: float = field(
        5.0, unit="noise levels·periods", gt=0, le=1e6, doc="h: the CUSUM alarms when Σ(|r|/σ − ν) exceeds it"
    )
    isolation_ratio: float = field(
        0.25,
        unit="-",
        gt=0,
        lt=1,
        doc="a fault is named when its misfit is below this fraction of the next candidate's",
    )
    isolation_time: float = field(
        0.05,
        unit="s",
        gt=0,
        le=10,
        doc="how long an alarm may wait for one candidate to stand out before it counts as not isolated",
    )
    attitude_leak_time: float = field(
        1.0, unit="s", gt=0, le=100, doc="τ of the gyro-integrated attitude's pull towards the IMU's angle"
    )
    imu_fault_law: Literal["ic", "vtfic"] = field(
        "ic",
        doc="the legs' law while the IMU is judged wrong: 'ic' (the default), every leg runs IC's law; 'vtfic', "
        "every leg goes to `estimated` and keeps the law it had on the legs' attitude (the plane through the "
        "feet through the gyro's integral).  'vtfic' costs the legs far less on the single slope (a 2° roll "
        "bias on the upslope: RM's dev_f 65 against 204 N) but, with the attitude envelope held while the IMU "
        "is wrong, tipped MuJoCo's robot to a peak attitude of 5.65° on a class E road where 'ic' stays at 3.73° "
        "(docs/redundancy.md)",
    )
    dead_share: float | None = field(
        0.5,
        unit="-",
        gt=0,
        le=1,
        doc="a reading that falls to no contact (≤ safety.stuck_min_force) within one period while the heave "
        "equation, unfiltered, still puts more than this share of a leg's share of the weight (m·g/6) on the "
        "leg is suspect: the equation's share stands in for it while both hold, until the CUSUM judges it "
        "(null: the reading is used until then)",
    )


class EnvelopeParams(Params):
    """Attitude envelope: every leg falls back to IC (attitude controller on) near a roll or pitch bound.

    Fires when |angle| > ``bound`` or the angle projected ``horizon`` ahead from its rate and angular
    acceleration exceeds ``bound`` (roll or pitch): the largest angle for t ≤ h of angle + rate·t + ½·acc·t²,
    the acceleration kept for ``acceleration_horizon`` and the rate it reached after that;
    clears once both angles stay below ``recover_bound`` for ``recover_time``.  The acceleration term is what
    makes it act before the bound rather than after: a tilt that is still speeding up is caught while its rate
    is small.  The legs it hands to IC start IC's law at rest (the controller's step: the fallback does not
    inherit the failed law's momentum).
    """

    enabled: bool = field(True)
    bound: float = field(0.0873, unit="rad", gt=0, le=1.0, doc="5°")
    recover_bound: float = field(0.0524, unit="rad", gt=0, le=1.0, doc="3°")
    horizon: float = field(0.2, unit="s", ge=0, le=5, doc="how far ahead the attitude is projected")
    acceleration_filter: float = field(
        0.02,
        unit="s",
        ge=0,
        le=1,
        doc="τ of the first-order low-pass on the gyro rates' difference quotient "
        "that gives the angular acceleration of the projection (0: the rate only)",
    )
    acceleration_horizon: float = field(
        0.03,
        unit="s",
        ge=0,
        le=5,
        doc="how long the projection keeps the angular acceleration (at most "
        "``horizon``; after it, the rate it reached): an impact's short spike "
        "is not extrapolated over the whole horizon",
    )
    recover_time: float = field(0.5, unit="s", ge=0, le=60)

    @model_validator(mode="after")
    def _hysteresis(self):
        if self.recover_bound >= self.bound:
            raise ValueError(f"recover_bound = {self.recover_bound}: must be < bound = {self.bound} [rad]")
        return self


class ControllerParams(Params):
    """Everything a VTFIC-family controller needs.  Presets live in `vtfic.control.presets`."""

    target_force: float = field(600.0, unit="N", gt=0, doc="nominal target F^d")
    period: float = field(1e-3, unit="s", gt=0, le=0.1, doc="control period T")
    impedance: ImpedanceParams = ImpedanceParams()
    fdfe: FDFEParams = FDFEParams()
    fcac: FCACParams = FCACParams()
    adaptive: AdaptiveParams = AdaptiveParams()
    geometry: GeometryParams = GeometryParams()
    attitude: AttitudeParams = AttitudeParams()
    safety: SafetyParams = SafetyParams()
    redundancy: RedundancyParams = RedundancyParams()
    envelope: EnvelopeParams = EnvelopeParams()
