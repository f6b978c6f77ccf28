"""The composed VTFIC-family controller: FDFE → FCAC → impedance law (eq. 17).

``VTFICController(params, shape)`` keeps its state as a dict of arrays shaped
``shape`` (batch axes first, legs last).  ``reset(measurement)`` starts it from
a measurement; ``step(measurement, target_force)`` returns a :class:`Command`.
Every step builds new arrays (nothing is modified in place), so
``snapshot()``/``restore()`` are cheap and a returned array never aliases the
controller's state.  ``diagnostics`` holds θ, θ̂, F^dis, Γ, F^df, F^di, q^f of
the last step.

Order within one period t (the paper's (17), with the target computed from the
current sample so the law sees it without an extra period of delay):

1. contact q^f (6); slope θ_t from the chosen source (4)/(7), gated by q^f;
2. θ̂_{t+1} from the predictor (8);
3. F^dis (9)–(15) or the 'ff' form; gated by q^f; event trigger Γ (16);
4. F^df = F^d ∓ Γ·F^dis; F^di = F^df + Feed(e) (18);
5. impedance update with u = F^e − F^di, velocity limit with anti-windup.

Non-finite measurement values are replaced by the last good value of that
leg (and counted); a non-finite command never leaves: the leg holds (Ẋ^c = 0)
and the event is counted in ``non_finite_commands``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import fcac, fdfe, predictors
from .impedance import ImpedanceLaw
from .params import ControllerParams

_Q_BETA = np.array([1.0, 0.0, -1.0, -1.0, 0.0, 1.0])
_Q_ALPHA = {"geometric": np.array([1.0, 2.0, 1.0, -1.0, -2.0, -1.0]),
            "printed": np.array([1.0, 3.0, 1.0, -1.0, -3.0, -1.0])}


@dataclass(frozen=True)
class Measurement:
    """What a plant reports each control period (SI; leg arrays ``(..., n_legs)``).

    ``foot_height`` is the foot's height relative to the body (the hip plane, Z up)
    where the body moves; on the single-leg plant, whose body does not move, it is
    the world height.  With ``body_height``, ``pitch`` and ``roll`` given (six legs),
    the foot's world height is ``z + x_i·sinβ + y_i·sinα + foot_height`` (eq. 7).
    ``terrain_slope`` (dh/dx under the foot) is read only by the 'oracle' slope
    source; a real robot leaves it None.
    """

    force: np.ndarray                   # F^e [N], compressive > 0
    foot_height: np.ndarray             # X^a [m], world Z up
    foot_velocity: np.ndarray           # Ẋ^a [m/s]
    speed: np.ndarray | float           # v0 [m/s], forward speed (batch-broadcastable)
    time: float = 0.0                   # [s]
    terrain_slope: Optional[np.ndarray] = None  # dh/dx [-] (analysis only)
    body_height: Optional[np.ndarray | float] = None  # z [m], six-leg plants (batch-broadcastable)
    pitch: Optional[np.ndarray | float] = None        # β [rad], nose up
    roll: Optional[np.ndarray | float] = None         # α [rad], left side up
    pitch_rate: Optional[np.ndarray | float] = None   # [rad/s]
    roll_rate: Optional[np.ndarray | float] = None    # [rad/s]


@dataclass(frozen=True)
class Command:
    """Commanded foot motion for one period (Z up)."""

    velocity: np.ndarray                # Ẋ^c [m/s], |·| ≤ velocity limit
    position: np.ndarray                # X^c [m]
    acceleration: np.ndarray            # Ẍ^c [m/s²]


DIAGNOSTICS = ("theta", "theta_hat", "F_dis", "gamma", "F_df", "F_di", "contact")


class VTFICController:
    """IC, FCAC and every VTFIC variant, chosen by :class:`ControllerParams`."""

    def __init__(self, params: ControllerParams, shape: tuple[int, ...] = (1,)):
        self.params = params
        self.shape = tuple(shape)
        self.law = ImpedanceLaw(params.impedance, params.period)
        fd = params.fdfe
        horizon = fd.impact.horizon or params.period
        self.impact_coeff = fdfe.impact_coefficient(fd.contact, horizon)
        self.observer = fdfe.TerrainObserver(fd.contact, fd.slope.observer_model, params.period)
        window = fd.trigger.window if fd.trigger.window is not None else params.period
        self.window_steps = max(1, int(round(window / params.period)))
        geo = params.geometry
        self.leg_x = 0.5 * geo.spacing * _Q_BETA                       # [LF, LM, LH, RH, RM, RF]
        self.leg_y = np.sqrt(3.0) * geo.spacing / 6.0 * _Q_ALPHA["geometric"]
        self.slope_y = np.sqrt(3.0) * geo.spacing / 6.0 * _Q_ALPHA[geo.q_alpha]
        self.state: dict[str, np.ndarray | dict] = {}
        self.diagnostics: dict[str, np.ndarray] = {}
        self.non_finite_commands = 0
        self.rejected_samples = 0

    # -- body terms (six legs) ---------------------------------------------
    def _has_body(self, m: Measurement) -> bool:
        if m.body_height is None or m.pitch is None or m.roll is None:
            return False
        if self.shape[-1] != 6:
            raise ValueError(f"a measurement with body attitude needs six legs, the controller has {self.shape[-1]}")
        return True

    @staticmethod
    def _batch(value) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        return arr[..., None] if arr.ndim else arr

    def _world_height(self, m: Measurement, rel: np.ndarray) -> np.ndarray:
        """Foot world height for the slope model (4)–(7): Δz + x·Δsinβ + y·Δsinα + ΔX^a (+ΔX^att)."""
        if not self._has_body(m):
            return rel
        z, b, a = (np.nan_to_num(self._batch(v)) for v in (m.body_height, m.pitch, m.roll))
        return rel + z + self.leg_x * np.sin(b) + self.slope_y * np.sin(a)

    def _attitude(self, m: Measurement, st: dict) -> tuple[np.ndarray, dict]:
        """ΔX^att per leg [m] and the new integrator state."""
        p = self.params.attitude
        if not (p.enabled and self._has_body(m)):
            return np.zeros(self.shape), {}
        T = self.params.period
        z, b, a = (np.nan_to_num(self._batch(v)) for v in (m.body_height, m.pitch, m.roll))
        e_z = z - st["z_ref"]
        i_z, i_b, i_a = st["int_z"] + T * e_z, st["int_b"] + T * b, st["int_a"] + T * a
        rb = np.nan_to_num(self._batch(m.pitch_rate)) if m.pitch_rate is not None else 0.0
        ra = np.nan_to_num(self._batch(m.roll_rate)) if m.roll_rate is not None else 0.0
        c_z = p.kp_height * e_z + p.ki_height * i_z
        c_b = p.kp_angle * b + p.ki_angle * i_b + p.kd_angle * rb
        c_a = p.kp_angle * a + p.ki_angle * i_a + p.kd_angle * ra
        att = c_z + self.leg_x * c_b + self.leg_y * c_a
        return att, {"int_z": i_z, "int_b": i_b, "int_a": i_a}

    # -- lifecycle -------------------------------------------------------
    def reset(self, m: Measurement) -> None:
        z = np.zeros(self.shape)
        force = np.broadcast_to(np.nan_to_num(np.asarray(m.force, float)), self.shape).copy()
        rel = np.broadcast_to(np.nan_to_num(np.asarray(m.foot_height, float)), self.shape).copy()
        height = np.broadcast_to(self._world_height(m, rel), self.shape).copy()
        batch = self.shape[:-1] + (1,)
        z_ref = np.broadcast_to(np.nan_to_num(self._batch(m.body_height)), batch).copy() \
            if m.body_height is not None else np.zeros(batch)
        self.state = {
            "x": rel.copy(), "v": z.copy(), "a": z.copy(), "rel": rel,
            "force": force, "height": height, "foot_velocity": z.copy(),
            "att": z.copy(), "z_ref": z_ref, "int_z": np.zeros(batch), "int_b": np.zeros(batch),
            "int_a": np.zeros(batch),
            # a leg already in contact starts from the static deflection F^e/k^e
            "deflection": force / self.params.fdfe.contact.k_e, "deflection_rate": z.copy(),
            "terrain_est": height + force / self.params.fdfe.contact.k_e,
            "contact": force > self.params.fdfe.slope.contact_threshold,
            "theta": z.copy(), "counter": np.zeros(self.shape, dtype=int),
            "predictor": predictors.init_state(self.params.fdfe.predictor, self.shape),
        }
        self.non_finite_commands = 0
        self.rejected_samples = 0
        self.diagnostics = {k: z.copy() for k in DIAGNOSTICS}

    def snapshot(self) -> dict:
        """A copy of the state that :meth:`restore` can bring back (arrays are never mutated)."""
        return {**self.state, "predictor": dict(self.state["predictor"]),
                "_counts": (self.non_finite_commands, self.rejected_samples)}

    def restore(self, snap: dict) -> None:
        snap = dict(snap)
        self.non_finite_commands, self.rejected_samples = snap.pop("_counts")
        self.state = {**snap, "predictor": dict(snap["predictor"])}

    # -- one control period ----------------------------------------------
    def _sanitise(self, value, key: str) -> np.ndarray:
        arr = np.broadcast_to(np.asarray(value, dtype=float), self.shape)
        bad = ~np.isfinite(arr)
        if bad.any():
            self.rejected_samples += int(bad.sum())
            return np.where(bad, self.state[key], arr)
        return arr

    def step(self, m: Measurement, target_force=None) -> Command:
        # overflow to inf is possible in the paper-literal options; the output guard below catches it
        with np.errstate(over="ignore", invalid="ignore"):
            return self._step(m, target_force)

    def _step(self, m: Measurement, target_force) -> Command:
        p = self.params
        fd = p.fdfe
        st = self.state
        T = p.period
        f_d = np.broadcast_to(np.asarray(p.target_force if target_force is None else target_force,
                                         dtype=float), self.shape)
        force = self._sanitise(m.force, "force")
        rel = self._sanitise(m.foot_height, "rel")
        height = self._world_height(m, rel)
        foot_vel = self._sanitise(m.foot_velocity, "foot_velocity")
        speed = np.asarray(m.speed, dtype=float)
        if speed.ndim:
            speed = speed[..., None]  # one speed per batch element, shared by its legs

        new = {"force": force, "height": height, "rel": rel, "foot_velocity": foot_vel}
        z = np.zeros(self.shape)
        if fd.enabled:
            contact = fdfe.contact_flag(force, fd.slope.contact_threshold)
            was = st["contact"]
            if fd.slope.source == "foot-path":
                increment = height - st["height"]
            elif fd.slope.source == "terrain-observer":
                obs = self.observer
                prev_defl = np.where(was, st["deflection"], 0.0)
                prev_rate = np.where(was, st["deflection_rate"], obs.touchdown_rate(force))
                prev_force = np.where(was, st["force"], 0.0)
                defl, rate = obs.update(prev_defl, prev_rate, 0.5 * (prev_force + force))
                defl, rate = np.where(contact, defl, 0.0), np.where(contact, rate, 0.0)
                terrain = height + defl
                # re-initialised after flight: the first contact sample has no previous estimate
                increment = np.where(was, terrain - st["terrain_est"], 0.0)
                new.update(deflection=defl, deflection_rate=rate, terrain_est=terrain)
            else:  # oracle
                if m.terrain_slope is None:
                    raise ValueError("fdfe.slope.source = 'oracle' needs Measurement.terrain_slope")
                increment = np.broadcast_to(np.asarray(m.terrain_slope, float), self.shape) * speed * T
            theta = np.where(contact, fdfe.slope_from_increment(increment, speed, T, fd.slope.max_angle), 0.0)
            pstate = dict(st["predictor"])
            theta_hat = np.clip(predictors.update(fd.predictor, pstate, theta),
                                -fd.slope.max_angle, fd.slope.max_angle)
            dis = fdfe.disturbance_force(fd, p.impedance.B_d, p.impedance.K_d, self.impact_coeff,
                                         theta, theta_hat, speed, foot_vel, T)
            if fd.gate_on_contact:
                dis = np.where(contact, dis, 0.0)
            if fd.trigger.enabled:
                gamma, counter = fdfe.trigger(st["counter"], force - f_d, dis,
                                              fd.trigger.delta_f_max, self.window_steps)
            else:
                gamma, counter = np.ones(self.shape, dtype=bool), st["counter"]
            applied = np.where(gamma, dis, 0.0)
            f_df = f_d - applied if fd.target_sign == "minus" else f_d + applied
            new.update(contact=contact, theta=theta, counter=counter, predictor=pstate)
        else:
            contact, theta, theta_hat, dis, gamma, f_df = (force > 0.0), z, z, z, z, f_d

        if p.fcac.enabled:
            ref = f_df if p.fcac.error == "df" else f_d
            f_di = f_df + fcac.feed(p.fcac, ref - force)
        else:
            f_di = f_df

        x, v, a, _ = self.law.step(st["x"], st["v"], st["a"], force - f_di)
        bad = ~(np.isfinite(x) & np.isfinite(v) & np.isfinite(a))
        if bad.any():
            self.non_finite_commands += int(bad.sum())
            x = np.where(bad, st["x"], x)
            v = np.where(bad, 0.0, v)
            a = np.where(bad, 0.0, a)
        att, integrators = self._attitude(m, st)
        new.update(x=x, v=v, a=a, att=att, **integrators)
        self.state = {**st, **new}
        lim = p.impedance.velocity_limit
        v_out = np.clip(v + (att - st["att"]) / T, -lim, lim)
        self.diagnostics = {"theta": theta, "theta_hat": theta_hat, "F_dis": dis,
                            "gamma": np.asarray(gamma, dtype=float), "F_df": f_df, "F_di": f_di,
                            "contact": np.asarray(contact, dtype=float)}
        return Command(velocity=v_out, position=x + att, acceleration=a.copy())
