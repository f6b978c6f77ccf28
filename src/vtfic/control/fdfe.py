"""Foot-end disturbance force estimator (FDFE), §3.2: slope, impact, disturbance force, trigger.

Pure functions on leg arrays (any shape, elementwise).  Equation numbers refer
to the paper; the corrections are derived in ``shared/spec/reconstruction.md``.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from ..interfaces import GRAVITY
from .impedance import expm as _expm
from .params import ContactModelParams, FDFEParams


def impact_coefficient(contact: ContactModelParams, horizon: float) -> float:
    """y(ΔT)/v_hit0 [N·s/m] of the impact model (9)–(11), closed form.

    ``m·d̈ + b·ḋ + k·d = 0``, d(0) = 0, ḋ(0) = v_hit0, ``y = k·d + b·ḋ = −m·d̈``.  With
    roots λ1,2 = (−b ± √(b² − 4mk))/(2m):
    ``y(ΔT) = m·v_hit0·(λ2²·e^{λ2ΔT} − λ1²·e^{λ1ΔT})/(λ1 − λ2)``; y(0+) = b·v_hit0.
    The printed A-matrix has +b/m (an unstable sign error); this is the stable model.
    With m = 0 the response is an instantaneous spike: y(ΔT > 0) = 0.
    """
    m, b, k = contact.m_e, contact.b_e, contact.k_e
    if m == 0.0:
        return 0.0
    disc = b * b - 4.0 * m * k
    if abs(disc) <= 1e-12 * b * b:  # critically damped: h(t) = t·e^{λt}
        lam = -b / (2.0 * m)
        return -m * (2.0 * lam + lam * lam * horizon) * math.exp(lam * horizon)
    root = cmath.sqrt(disc)
    l1, l2 = (-b + root) / (2.0 * m), (-b - root) / (2.0 * m)
    y = m * (l2 * l2 * cmath.exp(l2 * horizon) - l1 * l1 * cmath.exp(l1 * horizon)) / (l1 - l2)
    return float(y.real)


def contact_flag(force: np.ndarray, threshold: float) -> np.ndarray:
    """q^f of eq. (6): 1 where F^e > threshold [N]."""
    return force > threshold


def slope_from_increment(increment: np.ndarray, speed: np.ndarray, period: float,
                         max_angle: float) -> np.ndarray:
    """θ = arctan(ΔZ/(v0·T)) of eq. (4)/(7) [rad]; 0 where v0·T is not positive."""
    run = np.asarray(speed) * period
    safe = run > 1e-9
    tan = np.where(safe, increment / np.where(safe, run, 1.0), 0.0)
    return np.clip(np.arctan(tan), -max_angle, max_angle)


class TerrainObserver:
    """Deflection δ̂ = X̂^e − X^a from the measured force, by inverting the contact model (2).

    In contact ``m·δ̈ + b·δ̇ + k·δ = F^e`` (P1; m = 0 gives the P2 model
    ``b·δ̇ + k·δ = F^e``) holds whatever the terrain does, so δ is the output of
    a stable filter driven by F^e.  The filter is discretised exactly (zero-order
    hold on the mean of the two force samples of the period).  Across a flight
    phase (``slope.observer_flight``) the filter either coasts on with F = 0
    (default) or restarts at touchdown from δ = 0, δ̇ = F/b; a leg in contact at
    reset starts from the static deflection F/k.
    """

    def __init__(self, contact: ContactModelParams, model: str, period: float):
        m, b, k = (contact.m_e if model == "P1" else 0.0), contact.b_e, contact.k_e
        self.k, self.b = k, b
        if m > 0:
            a = np.array([[0.0, 1.0, 0.0], [-k / m, -b / m, 1.0 / m], [0.0, 0.0, 0.0]])
        else:  # first order: δ̇ = (F − kδ)/b; the velocity row is carried as a derived value
            a = np.array([[-k / b, 0.0, 1.0 / b], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        e = _expm(a * period)
        self.phi, self.gamma = e[:2, :2], e[:2, 2]
        self.first_order = m == 0

    def touchdown_rate(self, force):
        return force / self.b

    def update(self, defl, rate, force_mean):
        """One period: returns (δ̂⁺, δ̂̇⁺)."""
        f, g = self.phi, self.gamma
        d_new = f[0, 0] * defl + f[0, 1] * rate + g[0] * force_mean
        if self.first_order:
            return d_new, (force_mean - self.k * d_new) / self.b
        return d_new, f[1, 0] * defl + f[1, 1] * rate + g[1] * force_mean


def hit_speed(kind: str, theta: np.ndarray, speed: np.ndarray, foot_velocity: np.ndarray,
              min_sin: float) -> np.ndarray:
    """v_hit0 [m/s]: 'normal' v0·sinθ, 'paper' v0/sinθ (0 where |sinθ| < min_sin), 'relative'."""
    s = np.sin(theta)
    if kind == "normal":
        return speed * s
    if kind == "relative":
        return speed * s - foot_velocity * np.cos(theta)
    if kind == "paper":
        big = np.abs(s) >= min_sin
        return np.where(big, speed / np.where(big, s, 1.0), 0.0)
    raise ValueError(f"fdfe.impact.v_hit = {kind!r}: must be 'normal', 'paper' or 'relative'")


def disturbance_force(p: FDFEParams, impedance_B: float, impedance_K: float, coeff: float,
                      theta: np.ndarray, theta_hat: np.ndarray, speed: np.ndarray,
                      foot_velocity: np.ndarray, period: float) -> np.ndarray:
    """F^dis [N] in the chosen ``force_form`` (see :class:`FDFEParams`), before gating.

    ``theta`` is θ_t, ``theta_hat`` is θ̂_{t+1}; ``coeff`` is :func:`impact_coefficient`.
    (14) ``f^imp/sinθ`` is never formed: (15) multiplies by sinθ again.
    """
    if p.force_form == "ff":
        v_hat = speed * np.tan(theta_hat)
        a_hat = (v_hat - speed * np.tan(theta)) / period
        return impedance_K * v_hat + impedance_B * a_hat
    cos = np.cos(theta_hat)
    sin = np.sin(theta_hat)
    kind = "relative" if p.force_form == "relative-impact" else p.impact.v_hit
    incline = coeff * hit_speed(kind, theta_hat, speed, foot_velocity, p.impact.min_sin)
    if p.impact.gravity_feedthrough:
        incline = incline + p.contact.m_e * GRAVITY * cos
    speed_difference = impedance_B * (speed / cos - speed * cos) * sin  # (12)–(13)
    force = incline * cos + speed_difference
    if p.force_form == "printed":
        force = force + impedance_K * foot_velocity  # (17): K^d·Ẋ^a
    return force


def dob_filter(p, y: np.ndarray, v: np.ndarray, terrain: np.ndarray, period: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One period of the Q filter of :class:`~vtfic.control.params.DobParams` on the terrain estimate X̂^e:
    ÿ = ω_q²·(X̂^e − y) − 2ζω_q·ẏ, then ẏ⁺ = ẏ + T·ÿ, y⁺ = y + T·ẏ⁺ (semi-implicit Euler, stable for
    ω_q·T < 2).  Returns (y⁺, ẏ⁺, ÿ): the filtered terrain [m], its velocity [m/s], its acceleration [m/s²]."""
    w = p.omega
    acc = w * w * (terrain - y) - 2.0 * p.zeta * w * v
    v_new = v + period * acc
    return y + period * v_new, v_new, acc


def dob_force(p, impedance_K: float, impedance_B: float, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """F^dis = K^d·(v̂ + τ·â) + B^d·â [N] with v̂, â the Q filter's velocity and acceleration, saturated,
    and τ the lead (``DobParams.lead``)."""
    a = np.clip(a, -p.acceleration_max, p.acceleration_max)
    return impedance_K * (np.clip(v, -p.velocity_max, p.velocity_max) + p.lead * a) + impedance_B * a


def trigger(counter: np.ndarray, force_error: np.ndarray, dis: np.ndarray, delta_f_max: float,
            window_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Event trigger (16) on the past window: returns (Γ, new counter).

    The counter is set to the window length at every exceedance of ΔF_max by
    |F^e − F^d| or |F^dis| and counts down otherwise; Γ = 1 while it is positive,
    i.e. when an exceedance happened at a sample in (t − W, t].
    """
    hit = (np.abs(force_error) >= delta_f_max) | (np.abs(dis) >= delta_f_max)
    new = np.where(hit, window_steps, np.maximum(counter - 1, 0))
    return new > 0, new
