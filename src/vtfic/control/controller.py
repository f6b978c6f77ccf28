"""The composed VTFIC-family controller: checks → FDFE → FCAC → impedance law (eq. 17) → guard.

``VTFICController(params, shape)`` keeps its state as a dict of arrays shaped
``shape`` (batch axes first, legs last).  ``reset(measurement)`` starts it from
a measurement; ``step(measurement, target_force)`` returns a :class:`Command`.
Every step builds new arrays (nothing is modified in place), so
``snapshot()``/``restore()`` are cheap and a returned array never aliases the
controller's state.  ``diagnostics`` holds θ, θ̂, F^dis, Γ, F^df, F^di, q^f, the
mode and the rejected-sample flags of the last step.

Order within one period t (the paper's (17), with the target computed from the
current sample so the law sees it without an extra period of delay):

0. measurement checks (:mod:`vtfic.control.supervisor`): a non-finite or
   out-of-range sample is rejected and the last good value stands in;
1. contact q^f (6); slope θ_t from the chosen source (4)/(7), gated by q^f;
2. θ̂_{t+1} from the predictor (8);
3. F^dis (9)–(15) or the 'ff'/'dob' form (with ``fdfe.preview``, a leg behind another on its track
   fits it from that leg's terrain estimate instead: :mod:`.preview`); gated by q^f; event trigger Γ (16);
4. F^df = F^d ∓ Γ·F^dis; F^di = F^df + Feed(e) (18);
5. degraded modes: a leg in ``ic`` uses F^di = F^d, a leg in ``hold`` (or the
   robot in ``stop``) holds its position;
6. impedance update with u = F^e − F^di, velocity limit with anti-windup;
   attitude/height correction ΔX^att and the attitude moment's target forces ΔF^att (six legs);
7. output guard: finite, |Ẋ^c| ≤ limit, |ΔẊ^c| ≤ a_max·T, within the stroke.
   The step never raises on bad data; what the guard changed is counted.
"""

from __future__ import annotations

import numpy as np

from ..interfaces import ESTIMATED, HOLD, IC, LEGS, MODE_NAMES, STOP, VTFIC, Command, Measurement, leg_positions
from . import adaptive, fcac, fdfe, predictors, preview, redundancy
from .impedance import ImpedanceLaw
from .lqr import body_gains
from .params import ControllerParams
from .supervisor import Supervisor

DIAGNOSTICS = ("theta", "theta_hat", "F_dis", "gamma", "F_df", "F_di", "contact", "mode", "rejected")


class VTFICController:
    """IC, FCAC and every VTFIC variant, chosen by :class:`ControllerParams`."""

    def __init__(self, params: ControllerParams, shape: tuple[int, ...] = (1,),
                 leg_names: tuple[str, ...] | None = None, backend: str = "numpy"):
        self.params = params
        self.shape = tuple(shape)
        if backend not in ("numpy", "numba"):
            raise ValueError(f"backend = {backend!r}: must be 'numpy' or 'numba'")
        self.backend = backend
        self.law = ImpedanceLaw(params.impedance, params.period)
        fd = params.fdfe
        horizon = fd.impact.horizon or params.period
        self.impact_coeff = fdfe.impact_coefficient(fd.contact, horizon)
        self.observer = fdfe.TerrainObserver(fd.contact, fd.slope.observer_model, params.period)
        window = fd.trigger.window if fd.trigger.window is not None else params.period
        self.window_steps = max(1, int(round(window / params.period)))
        geo = params.geometry
        self.leg_x, self.leg_y = leg_positions(geo.spacing)          # [LF, LM, LH, RH, RM, RF]
        self.slope_y = leg_positions(geo.spacing, geo.q_alpha)[1]
        self._sum_x2, self._sum_y2 = float(self.leg_x @ self.leg_x), float(self.leg_y @ self.leg_y)
        self.body_gains = body_gains(params.attitude, params.period)   # heave / pitch / roll (lqr.body_gains)
        n = self.shape[-1]
        names = leg_names or (LEGS if n == 6 else ("RM",) if n == 1 else tuple(f"leg{i}" for i in range(n)))
        self.supervisor = Supervisor(params.safety, self.shape, params.period, names,
                                     redundancy.pack(params, n) if n == 6 else None)
        self.state: dict[str, np.ndarray | dict] = {}
        self.diagnostics: dict[str, np.ndarray] = {}
        self.compiled = None
        if backend == "numba":   # the compiled core does the work; this class keeps the documented API
            from .compiled import CompiledController
            self.compiled = CompiledController(params, self.shape, names)

    # -- counters (the supervisor's) ---------------------------------------------
    @property
    def non_finite_commands(self) -> int:
        """Non-finite commands caught by the output guard (before it acted)."""
        return (self.compiled or self.supervisor).non_finite_commands

    @property
    def rejected_samples(self) -> int:
        return (self.compiled or self.supervisor).rejected_samples

    @property
    def mode_changes(self) -> list[dict]:
        """Every mode change: time, leg, from, to, reason."""
        return self.compiled.mode_changes if self.compiled else list(self.supervisor.events)

    @property
    def monitor(self) -> dict:
        """The body monitor's counters (detections, envelope activations, legs isolated) and peak residuals."""
        return self.compiled.monitor if self.compiled else redundancy.summary(self.supervisor.rd)

    @property
    def guard_trips(self) -> dict[str, int]:
        return self.compiled.guard_trips if self.compiled else dict(self.supervisor.guard_trips)

    @property
    def guard_log(self) -> list[dict]:
        """The first guard trips (time, leg, kind); the counts cover all of them."""
        return self.compiled.guard_log if self.compiled else list(self.supervisor.guard_log)

    # -- body terms (six legs) -------------------------------------------------
    def _body(self, m: Measurement):
        if m.body_height is None or m.pitch is None or m.roll is None:
            return None
        if self.shape[-1] != 6:
            raise ValueError(f"a measurement with body attitude needs six legs, the controller has {self.shape[-1]}")
        arrs = [np.asarray(0.0 if v is None else v, dtype=float)
                for v in (m.body_height, m.pitch, m.roll, m.pitch_rate, m.roll_rate)]
        f = np.full(3, np.nan) if m.specific_force is None else np.asarray(m.specific_force, float)   # NaN: none
        arrs += [f[..., k] for k in range(3)]
        return tuple(a[..., None] if a.ndim else a for a in arrs)   # batch values broadcast over the legs

    def _world_height(self, body, rel: np.ndarray) -> np.ndarray:
        """Foot world height for the slope model (4)–(7): Δz + x·Δsinβ + y·Δsinα + ΔX^a (+ΔX^att)."""
        if body is None:
            return rel
        z, b, a = body[:3]
        return rel + z + self.leg_x * np.sin(b) + self.slope_y * np.sin(a)

    def _attitude(self, body, st: dict, frozen: np.ndarray) -> tuple[np.ndarray, dict]:
        """ΔX^att per leg [m] and the new integrator state (legs in hold keep theirs)."""
        p = self.params.attitude
        if not (p.enabled and body is not None):
            return np.zeros(self.shape), {}
        T = self.params.period
        z, b, a, rb, ra = body[:5]
        e_z = z - st["z_ref"]
        i_z, i_b, i_a = st["int_z"] + T * e_z, st["int_b"] + T * b, st["int_a"] + T * a
        c_z = p.kp_height * e_z + p.ki_height * i_z
        c_b = p.kp_angle * b + p.ki_angle * i_b + p.kd_angle * rb
        c_a = p.kp_angle * a + p.ki_angle * i_a + p.kd_angle * ra
        desired = c_z + self.leg_x * c_b + self.leg_y * c_a
        error = desired - st["att"]
        # the fastest approach that can still brake within the acceleration limit, then that limit on its change
        reach = np.minimum(np.minimum(np.abs(error) / T, p.rate_limit),
                           np.sqrt(2.0 * p.acceleration_limit * np.abs(error)))
        dv = p.acceleration_limit * T
        rate = np.clip(np.sign(error) * reach, st["att_v"] - dv, st["att_v"] + dv)
        att = np.where(frozen, st["att"], st["att"] + T * rate)
        return att, {"int_z": i_z, "int_b": i_b, "int_a": i_a}

    def _body_forces(self, body, st: dict) -> tuple[np.ndarray, dict]:
        """ΔF^att per leg [N], the force-level attitude and heave terms (AttitudeParams), and the heave-rate
        filter's new state.  The integrals are the attitude controller's, as they stood before this period."""
        p = self.params.attitude
        moment, heave = p.moment_on, p.heave_on
        if not ((moment or heave) and body is not None):
            return 0.0, {}
        z, b, a, rb, ra = body[:5]
        gains = self.body_gains
        df = 0.0
        if moment:
            m_b = gains[1, 0] * b + gains[1, 1] * rb + gains[1, 2] * st["int_b"]
            m_a = gains[2, 0] * a + gains[2, 1] * ra + gains[2, 2] * st["int_a"]
            df = -m_b * self.leg_x / self._sum_x2 - m_a * self.leg_y / self._sum_y2
        new = {}
        if heave:
            T = self.params.period
            rate = st["z_rate"] + T / (p.heave_rate_filter + T) * ((z - st["z_last"]) / T - st["z_rate"])
            f_z = gains[0, 0] * (z - st["z_ref"]) + gains[0, 1] * rate + gains[0, 2] * st["int_z"]
            df = df - f_z / self.shape[-1]
            new = {"z_last": z, "z_rate": rate}
        return np.clip(df, -p.moment_force_limit, p.moment_force_limit), new

    # -- lifecycle -------------------------------------------------------------
    def reset(self, m: Measurement) -> None:
        if self.compiled:
            self.compiled.reset(m)
            self.diagnostics = self.compiled.diagnostics
            return
        z = np.zeros(self.shape)
        force = np.broadcast_to(np.nan_to_num(np.asarray(m.force, float)), self.shape).copy()
        rel = np.broadcast_to(np.nan_to_num(np.asarray(m.foot_height, float)), self.shape).copy()
        vel = np.broadcast_to(np.nan_to_num(np.asarray(m.foot_velocity, float)), self.shape).copy()
        body = self._body(m)
        if body is not None:
            body = tuple(np.broadcast_to(np.nan_to_num(v), self.shape[:-1] + (1,)).copy() for v in body)
        height = np.broadcast_to(self._world_height(body, rel), self.shape).copy()
        batch = self.shape[:-1] + (1,)
        z_ref = body[0].copy() if body is not None else np.zeros(batch)
        k_e = self.params.fdfe.contact.k_e
        ring = self.shape + (preview.preview_length(self.params),)   # control.preview's buffers
        self.state = {
            "x": rel.copy(), "v": z.copy(), "a": z.copy(), "x_out": rel.copy(), "v_out": z.copy(),
            "force": force, "height": height,
            # a leg already in contact starts from the static deflection F^e/k^e
            "deflection": force / k_e, "deflection_rate": z.copy(), "terrain_est": height + force / k_e,
            "dob_y": height + force / k_e, "dob_v": z.copy(),   # the Q filter starts on the terrain, at rest
            "adapt": z.copy(),   # Φ_F of the adaptive force tracking [N]
            "contact": force > self.params.fdfe.slope.contact_threshold,
            "theta": z.copy(), "counter": np.zeros(self.shape, dtype=int),
            "predictor": predictors.init_state(self.params.fdfe.predictor, self.shape),
            "att": z.copy(), "att_v": z.copy(), "z_ref": z_ref, "int_z": np.zeros(batch), "int_b": np.zeros(batch),
            "int_a": np.zeros(batch),
            "z_last": z_ref.copy(), "z_rate": np.zeros(batch),   # the heave-rate filter (force-level heave term)
            "preview_terrain": np.zeros(ring), "preview_ok": np.zeros(ring, dtype=bool), "preview_at": 0,
        }
        speed = np.nan_to_num(np.asarray(m.speed, float))
        self.supervisor.reset(force, rel, vel, body, speed[..., None] if speed.ndim else speed, m.time)
        self.diagnostics = {k: z.copy() for k in DIAGNOSTICS}

    def snapshot(self) -> dict:
        """A copy of the state that :meth:`restore` can bring back (arrays are never mutated)."""
        import copy
        if self.compiled:
            return {"compiled": self.compiled.snapshot()}
        return {"state": {**self.state, "predictor": dict(self.state["predictor"])},
                "supervisor": copy.deepcopy(self.supervisor.__dict__)}

    def restore(self, snap: dict) -> None:
        import copy
        if self.compiled:
            self.compiled.restore(snap["compiled"])
            return
        self.state = {**snap["state"], "predictor": dict(snap["state"]["predictor"])}
        self.supervisor.__dict__.update(copy.deepcopy(snap["supervisor"]))

    # -- one control period ----------------------------------------------------
    def step(self, m: Measurement, target_force=None) -> Command:
        if self.compiled:
            cmd = self.compiled.step(m, target_force)
            self.diagnostics = self.compiled.diagnostics
            return cmd
        # overflow to inf is possible in the paper-literal options; the output guard catches it
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._step(m, target_force)

    def _estimate(self, m, st, force, height, foot_vel, speed, f_d):
        """FDFE (steps 1–4): returns (θ, θ̂, F^dis, Γ, F^df, new state entries, estimator ok)."""
        p, fd, T = self.params, self.params.fdfe, self.params.period
        new = {}
        contact = fdfe.contact_flag(force, fd.slope.contact_threshold)
        was = st["contact"]
        if fd.slope.source == "foot-path":
            increment = height - st["height"]
        elif fd.slope.source == "terrain-observer":
            obs = self.observer
            if fd.slope.observer_flight == "coast":   # one filter through contact and flight
                defl, rate = obs.update(st["deflection"], st["deflection_rate"], 0.5 * (st["force"] + force))
                terrain = height + defl
                increment = terrain - st["terrain_est"]
            else:
                prev_defl = np.where(was, st["deflection"], 0.0)
                prev_rate = np.where(was, st["deflection_rate"], obs.touchdown_rate(force))
                prev_force = np.where(was, st["force"], 0.0)
                defl, rate = obs.update(prev_defl, prev_rate, 0.5 * (prev_force + force))
                defl, rate = np.where(contact, defl, 0.0), np.where(contact, rate, 0.0)
                terrain = height + defl
                # re-initialised after flight: the first contact sample has no previous estimate
                increment = np.where(was, terrain - st["terrain_est"], 0.0)
            new.update(deflection=defl, deflection_rate=rate, terrain_est=terrain)
            if fd.force_form == "dob":   # the Q filter on X̂^e, restarted at touchdown unless it coasts
                fresh = ~was if fd.slope.observer_flight != "coast" else np.zeros(self.shape, dtype=bool)
                dob_y, dob_v, dob_a = fdfe.dob_filter(fd.dob, np.where(fresh, terrain, st["dob_y"]),
                                                      np.where(fresh, 0.0, st["dob_v"]), terrain, T)
                new.update(dob_y=dob_y, dob_v=dob_v)
        else:  # oracle
            if m.terrain_slope is None:
                raise ValueError("fdfe.slope.source = 'oracle' needs Measurement.terrain_slope")
            increment = np.broadcast_to(np.asarray(m.terrain_slope, float), self.shape) * speed * T
        theta = np.where(contact, fdfe.slope_from_increment(increment, speed, T, fd.slope.max_angle), 0.0)
        pstate = dict(st["predictor"])
        theta_hat = predictors.update(fd.predictor, pstate, theta)
        ok = np.isfinite(theta_hat) & np.isfinite(theta)
        if not ok.all():  # a broken predictor is re-initialised for that leg
            fresh = predictors.init_state(fd.predictor, self.shape)
            for key, val in pstate.items():
                mask = ok.reshape(ok.shape + (1,) * (val.ndim - ok.ndim))
                pstate[key] = np.where(mask, val, fresh[key])
            theta_hat = np.where(ok, theta_hat, 0.0)
            theta = np.where(ok, theta, 0.0)
        theta_hat = np.clip(theta_hat, -fd.slope.max_angle, fd.slope.max_angle)
        if fd.force_form == "dob":
            dis = fdfe.dob_force(fd.dob, p.impedance.K_d, p.impedance.B_d, dob_v, dob_a)
        else:
            dis = fdfe.disturbance_force(fd, p.impedance.B_d, p.impedance.K_d, self.impact_coeff,
                                         theta, theta_hat, speed, foot_vel, T)
        if fd.preview.enabled:   # the leg ahead's terrain for the leg behind it on the track (control.preview)
            valid = contact & ok & np.isfinite(terrain) & (self.supervisor.mode == VTFIC)
            dis, buf, buf_ok = preview.take(p, dis, terrain, valid, st["preview_terrain"], st["preview_ok"],
                                            st["preview_at"], speed)
            new.update(preview_terrain=buf, preview_ok=buf_ok, preview_at=(st["preview_at"] + 1) % buf.shape[-1])
        if fd.gate_on_contact:
            dis = np.where(contact, dis, 0.0)
        ok &= np.isfinite(dis)
        dis = np.where(np.isfinite(dis), dis, 0.0)
        if fd.trigger.enabled:
            gamma, counter = fdfe.trigger(st["counter"], force - f_d, dis, fd.trigger.delta_f_max, self.window_steps)
        else:
            gamma, counter = np.ones(self.shape, dtype=bool), st["counter"]
        applied = np.where(gamma, dis, 0.0)
        f_df = f_d - applied if fd.target_sign == "minus" else f_d + applied
        new.update(contact=contact, theta=theta, counter=counter, predictor=pstate)
        return theta, theta_hat, dis, gamma, f_df, new, ok

    def _step(self, m: Measurement, target_force) -> Command:
        p = self.params
        st = self.state
        T = p.period
        sup = self.supervisor
        f_d = np.broadcast_to(np.asarray(p.target_force if target_force is None else target_force,
                                         dtype=float), self.shape)
        raw_speed = np.asarray(m.speed, dtype=float)
        inp = sup.inputs(np.broadcast_to(np.asarray(m.force, float), self.shape),
                         np.broadcast_to(np.asarray(m.foot_height, float), self.shape),
                         np.broadcast_to(np.asarray(m.foot_velocity, float), self.shape),
                         self._body(m), raw_speed[..., None] if raw_speed.ndim else raw_speed, m.time)
        force, rel, foot_vel, body = inp.force, inp.rel, inp.foot_velocity, inp.body
        speed = inp.speed if raw_speed.ndim else float(np.asarray(inp.speed).reshape(-1)[0])
        height = self._world_height(body, rel)
        new = {"force": force, "height": height}
        z = np.zeros(self.shape)
        if p.fdfe.enabled:
            theta, theta_hat, dis, gamma, f_df, est, ok = self._estimate(m, st, force, height, foot_vel, speed, f_d)
            new.update(est)
        else:
            theta, theta_hat, dis, gamma, f_df, ok = z, z, z, z, f_d, np.ones(self.shape, dtype=bool)
            contact = force > 0.0
        if p.fcac.enabled:
            ref = f_df if p.fcac.error == "df" else f_d
            f_di = f_df + fcac.feed(p.fcac, ref - force)
        else:
            f_di = f_df
        was_vtfic = sup.mode == VTFIC
        mode = sup.update_modes(m.time, ok)
        degraded = mode.any()
        law_v, law_a = st["v"], st["a"]
        if degraded:
            # a leg in IC (or worse) runs plain IC; an estimated leg keeps VTFIC's law unless IC is required
            vtfic_law = (mode == VTFIC) | ((mode == ESTIMATED) & ~sup.ic_required)
            f_di = np.where(vtfic_law, f_di, f_d)
            # the fallback law starts at rest: it does not inherit the failed law's momentum
            handed = was_vtfic & ~vtfic_law
            law_v, law_a = np.where(handed, 0.0, law_v), np.where(handed, 0.0, law_a)
        shift, heave_state = self._body_forces(body, st)
        new.update(heave_state)
        f_di = f_di + shift
        if p.adaptive.enabled:   # against the target the attitude moment shifted, or it would undo the moment
            phi_force = adaptive.update(p.adaptive, st["adapt"], force - (f_d + shift), force > 0.0)
            if degraded:
                phi_force = np.where(vtfic_law, phi_force, 0.0)
            f_di = f_di - phi_force
            new["adapt"] = phi_force
        x, v, a, _ = self.law.step(st["x"], law_v, law_a, force - f_di)
        frozen = mode >= HOLD
        if degraded:
            x, v, a = np.where(frozen, st["x"], x), np.where(frozen, 0.0, v), np.where(frozen, 0.0, a)
        att, integrators = self._attitude(body, st, frozen)
        att_rate = (att - st["att"]) / T
        v_cand = np.where(frozen, 0.0, v + att_rate)
        x_cand = np.where(frozen, st["x_out"], x + att)
        v_out, x_out, changed = sup.guard(v_cand, x_cand, st["v_out"], st["x_out"], p.impedance.velocity_limit,
                                          m.time)
        # what the guard removed is taken from the attitude correction actually delivered (the
        # impedance chain has its own anti-windup); a stroke clamp moves the chain's position
        fix = changed & ~frozen
        if fix.any():
            att = np.where(fix, st["att"] + T * (v_out - v), att)
            x = np.where(fix, x_out - att, x)
        new.update(x=x, v=v, a=a, att=att, att_v=(att - st["att"]) / T, x_out=x_out, v_out=v_out, **integrators)
        self.state = {**st, **new}
        contact = self.state["contact"] if p.fdfe.enabled else force > 0.0
        self.diagnostics = {"theta": theta, "theta_hat": theta_hat, "F_dis": dis,
                            "gamma": np.asarray(gamma, dtype=float), "F_df": f_df, "F_di": f_di,
                            "contact": np.asarray(contact, dtype=float), "mode": mode.astype(float),
                            "rejected": inp.rejected.astype(float)}
        stop = bool(np.any(mode == STOP))
        return Command(velocity=v_out.copy(), position=x_out.copy(), acceleration=a.copy(), stop=stop)


__all__ = ["Command", "Measurement", "VTFICController", "DIAGNOSTICS", "MODE_NAMES", "VTFIC", "IC", "ESTIMATED", "HOLD",
           "STOP"]
