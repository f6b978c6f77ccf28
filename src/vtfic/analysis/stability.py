"""Stability of the in-contact force loop: continuous poles, Popov/circle check, sampled loop.

Permanent contact on flat ground, constant F^df, no velocity saturation
(docs/equations.md §2 (19)–(22)).  With x = (Ẋ^a, Ẍ^a, F^e − F^df) the loop is

    ẋ1 = x2,  ẋ2 = (−K^d·x1 − B^d·x2 + x3 + φ(x3))/M^d,
    ẋ3 = −m^e·ẋ2 − b^e·x2 − k^e·x1            (P1; P2 drops m^e),

with the FCAC nonlinearity φ(x3) = K·x3³ (m = 3) in the sector [0, ∞).  The paper's
Lyapunov argument (22) is invalid (V̇ is indefinite); the conclusion holds in
continuous time — every frozen gain g = 1 + 3K·x3² gives a Hurwitz matrix and
the Popov criterion holds — and the real limit is the sampling: the discrete
loop ``s⁺ = (Φ + g·γ·c)·s`` with the impedance discretisation (Φ, γ) of
`vtfic.control.impedance` and F^e = c·s, c = [−k^e, −b^e, −m^e] on the
state s = (X, Ẋ, Ẍ) (deviations from equilibrium).
"""

from __future__ import annotations

from typing import cast

import numpy as np

from ..control.fcac import feed_slope
from ..control.fdfe import TerrainObserver
from ..control.impedance import discrete_matrices
from ..control.params import ContactModelParams, ControllerParams, ImpedanceParams
from .tables.single_leg import PopovCheck, SampledLoop, StabilityTable


def _mass(contact: ContactModelParams, model: str) -> float:
    if model not in ("P1", "P2"):
        raise ValueError(f"contact model = {model!r}: must be 'P1' or 'P2'")
    return contact.m_e if model == "P1" else 0.0


def continuous_matrix(
    imp: ImpedanceParams, contact: ContactModelParams, gain: float = 1.0, model: str = "P1"
) -> np.ndarray:
    """A of the linearised loop (19)–(21) at frozen gain ``gain`` = d(F^e − F^di)/dF^e."""
    M, B, K = imp.M_d, imp.B_d, imp.K_d
    m, b, k = _mass(contact, model), contact.b_e, contact.k_e
    row2 = np.array([-K / M, -B / M, gain / M])
    row3 = -m * row2 + np.array([-k, -b, 0.0])
    return np.vstack([[0.0, 1.0, 0.0], row2, row3])


def continuous_poles(imp, contact, gain: float = 1.0, model: str = "P1") -> np.ndarray:
    """Poles [1/s] sorted by real part (most negative first)."""
    ev = np.linalg.eigvals(continuous_matrix(imp, contact, gain, model))
    return ev[np.argsort(ev.real)]


def popov(imp, contact, model: str = "P1", q_grid=None, w_grid=None) -> dict:
    """Popov criterion for the feed-forward φ in the sector [0, ∞).

    Standard form ẋ = A·x − b·u, u = φ(y), y = x3: holds if A is Hurwitz and, for some
    q ≥ 0, Re[(1 + jωq)·G(jω)] ≥ 0 for all ω, G(s) = c(sI − A)⁻¹b.  q = 0 is the
    circle criterion.  Checked on a log frequency grid (1e-3 … 1e5 rad/s).
    """
    a = continuous_matrix(imp, contact, 1.0, model)
    m = _mass(contact, model)
    b_in = -np.array([0.0, 1.0 / imp.M_d, -m / imp.M_d])  # φ enters as +b·φ, written as −b_in·φ
    c = np.array([0.0, 0.0, 1.0])
    w = np.logspace(-3, 5, 4000) if w_grid is None else np.asarray(w_grid)
    qs = np.concatenate([[0.0], np.logspace(-4, 2, 61)]) if q_grid is None else np.asarray(q_grid)
    eye = np.eye(3)
    G = np.array([c @ np.linalg.solve(1j * wi * eye - a, b_in) for wi in w])
    hurwitz = bool(np.all(np.linalg.eigvals(a).real < 0))
    best: tuple[float, float] | None = None  # (q, its margin): the best so far
    for q in qs:
        margin = float(np.min(((1 + 1j * w * q) * G).real))
        if best is None or margin > best[1]:
            best = (float(q), margin)
        if margin >= -1e-12 and hurwitz:
            return {
                "holds": True,
                "hurwitz": hurwitz,
                "q": float(q),
                "min_real": margin,
                "circle_holds": bool(hurwitz and float(np.min(G.real)) >= -1e-12),
            }
    # best: set by the loop for any non-empty q grid (the default has 62 values; an empty q_grid fails here)
    return {
        "holds": False,
        "hurwitz": hurwitz,
        "q": cast(tuple[float, float], best)[0],
        "min_real": cast(tuple[float, float], best)[1],
        "circle_holds": bool(hurwitz and float(np.min(G.real)) >= -1e-12),
    }


def sampled_matrix(
    imp, contact, period: float, gain: float = 1.0, model: str = "P1", discretisation: str = "euler"
) -> np.ndarray:
    """The sampled loop's 3×3 matrix Φ + g·γ·c on s = (X, Ẋ, Ẍ) (module docstring): the impedance's (Φ, γ)
    (`vtfic.control.impedance.discrete_matrices`) at control period ``period`` [s], frozen gain ``gain``,
    and c = (−k^e, −b^e, −m^e) [N/m, N·s/m, kg] (m^e = 0 for P2)."""
    phi, gamma = discrete_matrices(imp, period, discretisation)
    c = np.array([-contact.k_e, -contact.b_e, -_mass(contact, model)])
    return phi + gain * np.outer(gamma, c)


def spectral_radius(
    imp, contact, period: float, gain: float = 1.0, model: str = "P1", discretisation: str = "euler"
) -> float:
    """Spectral radius of the sampled loop (< 1: stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(sampled_matrix(imp, contact, period, gain, model, discretisation)))))


def max_stable_gain(
    imp, contact, period: float, model: str = "P1", discretisation: str = "euler", g_hi: float = 1e7
) -> float:
    """Largest frozen gain g ≥ 1 with spectral radius < 1 (bisection in log g); 0 if g = 1 is unstable."""

    def stable(g):
        return spectral_radius(imp, contact, period, g, model, discretisation) < 1.0

    if not stable(1.0):
        return 0.0
    if stable(g_hi):
        return float("inf")
    lo, hi = 0.0, np.log(g_hi)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if stable(np.exp(mid)):
            lo = mid
        else:
            hi = mid
    return float(np.exp(lo))


def k_max(
    imp, contact, period: float, error: float, power: float = 3.0, model: str = "P1", discretisation: str = "euler"
) -> float:
    """Largest FCAC gain K for which the frozen loop at |e| = ``error`` [N] stays stable.

    g = 1 + m·K·|e|^{m−1}  ⇒  K_max = (g_max − 1)/(m·|e|^{m−1}).
    """
    g = max_stable_gain(imp, contact, period, model, discretisation)
    if g <= 1.0:
        return 0.0
    if power == 0:
        return float("inf")
    return (g - 1.0) / (power * error ** (power - 1.0))


def ic_loop(
    imp: ImpedanceParams, k_e: float, b_e: float, period: float, discretisation: str = "euler"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the sampled IC loop as the single-leg simulation runs it: flat ground in permanent
    contact, Kelvin–Voigt contact (P2), the ideal actuator (the foot velocity ramps over each period to
    the command, so the foot moves by T·(Ẋ^a + Ẋ^c)/2), no limit reached.

    State (X^c, Ẋ^c, Ẍ^c, X^a, Ẋ^a) [m, m/s, m/s², m, m/s]; inputs (F^d [N], ground height h [m]);
    output F^e = k^e·(h − X^a) − b^e·Ẋ^a [N] at the sample.  The oracle of ``tests/test_oracles.py``
    (python-control's ``forced_response`` against the simulation) and of the bench's peer."""
    return force_loop(
        ControllerParams(impedance=imp.model_copy(update={"discretisation": discretisation}), period=period), k_e, b_e
    )


#: the states `force_loop` adds to `ic_loop`'s five, in order, where the controller has them
LOOP_STATES = (
    "X_c",
    "V_c",
    "A_c",
    "X_a",
    "V_a",
    "deflection",
    "deflection_rate",
    "F_prev",
    "dob_y",
    "dob_v",
    "phi_force",
)


def fcac_error_bound(cp) -> float:
    """The largest FCAC error [N] the loop sees: its saturation, or 10·F^d where it has none."""
    fc = cp.fcac
    return fc.error_saturation if fc.error_saturation is not None else 10 * cp.target_force


def is_linear(cp) -> bool:
    """Whether `force_loop` covers the controller: FDFE off, or the ``'dob'`` form without the event
    trigger (the other forms switch on the slope estimate and the trigger)."""
    fd = cp.fdfe
    return not fd.enabled or (fd.force_form == "dob" and not fd.trigger.enabled)


def force_loop(
    cp, k_e: float, b_e: float, fcac_error: float = 0.0, actuator_hz: float | None = None, substep: float = 5e-4
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the sampled loop of a controller (`ControllerParams` ``cp``) on the single leg
    of `ic_loop` (flat ground, P2 contact k^e, b^e), linearised in contact with no limit reached.
    The actuator is ideal (the single leg's), or with ``actuator_hz`` the reduced robot's: the foot
    velocity follows the command through a first-order lag, integrated on ``substep`` [s] as
    `HexapodPlant` does (its hip held still: the body is 6 legs' mass).

    Beyond IC it carries what closes a loop through the measured force: the ``'dob'`` form's terrain
    observer (δ̂, its rate and the previous force sample) and Q filter (y, ẏ), F^dis = K^d·(v̂ + τ·â) + B^d·â;
    FCAC frozen at the error ``fcac_error`` [N] (slope m·K·|e|^{m−1} for the power form, K for ``linear``;
    at e = 0 the cubic power form adds nothing); and the adaptive force tracking's Φ_F.  The other FDFE
    forms switch on through the slope estimate and the event trigger and are not linear: refused.
    States: those of `LOOP_STATES` that apply, in that order; inputs (F^d, h); output F^e."""
    fd, T = cp.fdfe, cp.period
    dob = fd.enabled
    if not is_linear(cp):
        raise ValueError(
            f"fdfe.force_form = {fd.force_form!r}, trigger.enabled = {fd.trigger.enabled}: the linear "
            "loop covers IC, FCAC, the adaptive tracking and the 'dob' form without the event trigger"
        )
    names = [
        n
        for n in LOOP_STATES
        if n in LOOP_STATES[:5] or (dob and n in LOOP_STATES[5:10]) or (cp.adaptive.enabled and n == "phi_force")
    ]
    idx = {n: k for k, n in enumerate(names)}
    ns = len(names)
    width = ns + 2  # a row over (state, F^d, h)
    F_D, H = ns, ns + 1

    columns = {**idx, "f_d": F_D, "h": H}

    def row(**terms) -> np.ndarray:
        r = np.zeros(width)
        for key, value in terms.items():
            r[columns[key]] += value
        return r

    force = row(X_a=-k_e, V_a=-b_e, h=k_e)  # F^e at the sample
    nxt = {n: row(**{n: 1.0}) for n in names}  # the next state, filled below
    f_df = row(f_d=1.0)
    if dob:
        obs = TerrainObserver(fd.contact, fd.slope.observer_model, T)
        mean = 0.5 * (row(F_prev=1.0) + force)
        defl = obs.phi[0, 0] * row(deflection=1.0) + obs.phi[0, 1] * row(deflection_rate=1.0) + obs.gamma[0] * mean
        rate = (
            (mean - obs.k * defl) / obs.b
            if obs.first_order
            else obs.phi[1, 0] * row(deflection=1.0) + obs.phi[1, 1] * row(deflection_rate=1.0) + obs.gamma[1] * mean
        )
        terrain = row(X_a=1.0) + defl  # X̂^e = X^a + δ̂ (one leg: no body)
        w, z = fd.dob.omega, fd.dob.zeta
        acc = w * w * (terrain - row(dob_y=1.0)) - 2.0 * z * w * row(dob_v=1.0)
        vel = row(dob_v=1.0) + T * acc
        nxt.update(deflection=defl, deflection_rate=rate, F_prev=force, dob_v=vel, dob_y=row(dob_y=1.0) + T * vel)
        f_df = f_df - (cp.impedance.K_d * (vel + fd.dob.lead * acc) + cp.impedance.B_d * acc)
    f_di = f_df
    fc = cp.fcac
    if fc.enabled:
        f_di = f_di + feed_slope(fc, fcac_error) * ((f_df if fc.error == "df" else row(f_d=1.0)) - force)
    if cp.adaptive.enabled:
        nxt["phi_force"] = row(phi_force=1.0) + cp.adaptive.eta * (force - row(f_d=1.0))
        f_di = f_di - nxt["phi_force"]
    phi, gamma = discrete_matrices(cp.impedance, T)
    chain = np.stack([row(X_c=1.0), row(V_c=1.0), row(A_c=1.0)])
    new_chain = phi @ chain + np.outer(gamma, force - f_di)
    nxt.update(X_c=new_chain[0], V_c=new_chain[1], A_c=new_chain[2])
    if actuator_hz is None:  # the velocity ramps to the command within the period
        nxt.update(V_a=new_chain[1], X_a=row(X_a=1.0) + 0.5 * T * (row(V_a=1.0) + new_chain[1]))
    else:
        steps = max(1, int(round(T / substep)))
        dt = T / steps
        alpha = 1.0 - np.exp(-2 * np.pi * actuator_hz * dt)
        vel, pos = row(V_a=1.0), row(X_a=1.0)
        for _ in range(steps):
            vel = vel + alpha * (new_chain[1] - vel)
            pos = pos + dt * vel
        nxt.update(V_a=vel, X_a=pos)
    M = np.stack([nxt[n] for n in names])
    return M[:, :ns], M[:, ns:], force[None, :ns], force[None, ns:]


def loop_radius(cp, k_e: float, b_e: float, fcac_error: float = 0.0, actuator_hz: float | None = None) -> float:
    """Spectral radius of `force_loop`'s A (< 1: the sampled loop is stable), without the chain's
    position X^c: nothing feeds it back (the law commands velocity), so its eigenvalue 1 says nothing."""
    A = force_loop(cp, k_e, b_e, fcac_error, actuator_hz)[0][1:, 1:]
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def preset_loops(cp, k_e: float = 5000.0, b_e: float = 4000.0) -> list[dict]:
    """The spectral radius of a preset's whole loop (`loop_radius`) on both actuators, at the nominal
    ground and at k^e, b^e × 0.5 and × 2, with FCAC frozen at e = 0 and at its error saturation.  With the
    wheelbase preview the leg behind, while it takes the leg ahead's terrain, has no observer in its loop:
    those rows (``legs``: 'preview (leg behind)') are the loop without FDFE; the rest are 'own estimate'."""
    sat = fcac_error_bound(cp)
    loops = [("own estimate", cp)]
    if cp.fdfe.enabled and cp.fdfe.preview.enabled:  # a leg on the preview takes F^dis from outside its loop
        loops.append(("preview (leg behind)", cp.replace(fdfe={"enabled": False})))
    out = []
    for legs, loop in loops:
        for actuator, hz in (("ideal (single leg)", None), ("50 Hz lag (reduced robot)", 50.0)):
            for scale in (0.5, 1.0, 2.0):
                for e in (0.0, sat):
                    out.append(
                        {
                            "legs": legs,
                            "actuator": actuator,
                            "k_e": k_e * scale,
                            "b_e": b_e * scale,
                            "fcac_error": e,
                            "rho": loop_radius(loop, k_e * scale, b_e * scale, e, hz),
                        }
                    )
    return out


def analysis_table(imp, contact, periods, gains, error: float, power: float) -> StabilityTable:
    """Everything the ``vtfic stability`` command prints: per contact model the continuous poles [1/s] and
    the Popov check, and per model, discretisation and control period in ``periods`` [s] the spectral
    radius at each frozen gain in ``gains`` [-], g_max, and K_max at FCAC error ``error`` [N] and power
    ``power`` [-] (both recorded in the table)."""
    continuous: dict[str, list[float | str]] = {}
    checks: dict[str, PopovCheck] = {}
    for model in ("P1", "P2"):
        # a complex pole has no JSON number: it is stored as its text
        continuous[model] = [
            complex(p).real if abs(complex(p).imag) < 1e-9 else str(p)
            for p in continuous_poles(imp, contact, 1.0, model)
        ]
        checks[model] = PopovCheck(**popov(imp, contact, model))
    sampled = [
        SampledLoop(
            model=model,
            discretisation=disc,
            period_s=T,
            rho={g: spectral_radius(imp, contact, T, g, model, disc) for g in gains},
            g_max=max_stable_gain(imp, contact, T, model, disc),
            K_max=k_max(imp, contact, T, error, power, model, disc),
        )
        for model in ("P1", "P2")
        for disc in ("euler", "zoh")
        for T in periods
    ]
    return StabilityTable(continuous=continuous, popov=checks, sampled=sampled, error_N=error, power=power)
