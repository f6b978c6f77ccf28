"""Supervisor: per-cycle measurement checks, degraded modes with hysteresis, and the output guard.

Pure numpy on leg arrays (batch axes first).  :class:`Supervisor` keeps its
counters in plain arrays; the controller calls :meth:`Supervisor.inputs` first in
every cycle and :meth:`Supervisor.guard` last.  Nothing here raises during a
step: every problem becomes a substituted value, a mode change (logged with its
reason) or a guard trip (counted).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..interfaces import ESTIMATED, HOLD, IC, MODE_NAMES, STOP
from . import redundancy
from .params import SafetyParams

GUARD_LOG_MAX = 200


@dataclass
class Inputs:
    """Checked measurement values (finite, in range) and what was rejected this cycle."""

    force: np.ndarray
    rel: np.ndarray
    foot_velocity: np.ndarray
    body: tuple | None          # (z, pitch, roll, pitch_rate, roll_rate, f_x, f_y, f_z) with shape (..., 1), or None
    speed: np.ndarray
    rejected: np.ndarray        # bool per leg: a sample of this leg was rejected this cycle
    fresh: bool


class Supervisor:
    """``monitor``: the body monitor's parameters (:func:`vtfic.control.redundancy.pack`), or None for none."""

    def __init__(self, p: SafetyParams, shape: tuple[int, ...], period: float, leg_names: tuple[str, ...],
                 monitor: np.ndarray | None = None):
        self.p, self.shape, self.period = p, shape, period
        self.monitor = monitor
        self.leg_names = leg_names
        self.recovery_cycles = max(1, int(round(p.recovery_time / period)))
        self.stall_cycles = max(1, int(round(p.stall_time / period)))

    # -- state ---------------------------------------------------------------
    def reset(self, force, rel, foot_velocity, body, speed, time: float) -> None:
        b = self.shape[:-1] + (1,)
        z = np.zeros(self.shape, dtype=int)
        self.last = {"force": force.copy(), "rel": rel.copy(), "foot_velocity": foot_velocity.copy(),
                     "body": body, "speed": np.broadcast_to(speed, b).copy()}
        self.bad = {"force": z.copy(), "foot": z.copy(), "body": np.zeros(b, dtype=int),
                    "speed": np.zeros(b, dtype=int)}
        self.same = z.copy()
        self.motion = np.zeros(self.shape)
        self.stuck = np.zeros(self.shape, dtype=bool)
        self.drop = np.zeros(self.shape)
        self.dead = np.zeros(self.shape, dtype=bool)
        self.mode = np.zeros(self.shape, dtype=int)
        self.good_run = z.copy()
        self.stale = 0
        self.last_time = -np.inf  # the reset sample itself is the first fresh one
        self.events: list[dict] = []
        self.guard_trips = {"non_finite": 0, "velocity": 0, "acceleration": 0, "stroke": 0}
        self.guard_log: list[dict] = []   # the first GUARD_LOG_MAX trips: time, leg, kind
        self.non_finite_commands = 0
        self.rejected_samples = 0
        rows = int(np.prod(self.shape[:-1], dtype=int))
        self.rd = redundancy.init_state(rows, self.shape[-1])
        self.estimable = np.zeros(self.shape[:-1] + (1,), dtype=bool)
        self.ic_required = np.zeros(self.shape, dtype=bool)

    # -- inputs -------------------------------------------------------------------
    def _take(self, key: str, value: np.ndarray, bad: np.ndarray) -> np.ndarray:
        out = np.where(bad, self.last[key], value) if bad.any() else value
        self.last[key] = out
        return out

    def _count(self, counter: str, bad: np.ndarray) -> None:
        if bad.any():
            self.bad[counter] = np.where(bad, self.bad[counter] + 1, 0)
            self.rejected_samples += int(np.count_nonzero(bad))
        elif self.bad[counter].any():
            self.bad[counter] = np.zeros_like(self.bad[counter])

    def inputs(self, force, rel, foot_velocity, body, speed, time: float) -> Inputs:
        """Reject bad samples (same cycle) and stand in the last good value."""
        p = self.p
        fresh = time > self.last_time
        self.stale = 0 if fresh else self.stale + 1
        self.last_time = max(self.last_time, time)
        with np.errstate(invalid="ignore"):
            f_bad = ~np.isfinite(force) | (force < p.force_min) | (force > p.force_max)
            f_bad |= np.abs(force - self.last["force"]) > p.force_jump_max
            foot_bad = ~(np.isfinite(rel) & np.isfinite(foot_velocity)) | (np.abs(rel) > p.foot_limit)
            foot_bad |= np.abs(foot_velocity) > p.foot_velocity_limit
        if not fresh:  # a repeated (lost or delayed) packet carries no new information
            f_bad = foot_bad = np.ones(self.shape, dtype=bool)
        with np.errstate(invalid="ignore"):
            # stuck force sensor: identical readings while the foot keeps moving
            step = np.where(foot_bad, 0.0, rel - self.last["rel"])
            same = (force == self.last["force"]) & ~f_bad & (force > p.stuck_min_force)
            self.same = np.where(same, self.same + 1, 0)
            self.motion = np.where(same, self.motion + np.abs(step), 0.0)
            self.stuck = ((self.same >= p.stuck_cycles) & (self.motion > p.stuck_motion)) | (self.stuck & same)
            # dead sensor: "no contact" for longer than the foot can fall before it meets the ground
            airborne = ~f_bad & (force <= p.stuck_min_force)
            self.drop = np.where(airborne, self.drop + np.maximum(-step, 0.0), 0.0)
            self.dead = (self.drop > p.dead_drop) | (self.dead & airborne)
        f_bad = f_bad | self.stuck | self.dead
        lost = f_bad
        rej = f_bad | foot_bad
        self._count("force", f_bad)
        self._count("foot", foot_bad)
        force = self._take("force", force, f_bad)
        rel = self._take("rel", rel, foot_bad)
        foot_velocity = self._take("foot_velocity", foot_velocity, foot_bad)
        sp = np.broadcast_to(np.asarray(speed, float), self.shape[:-1] + (1,))
        with np.errstate(invalid="ignore"):
            s_bad = ~np.isfinite(sp) | (sp < 0) | (sp > p.speed_max) | (not fresh)
        self._count("speed", s_bad)
        speed = self._take("speed", sp, s_bad)
        if body is not None:
            bshape = self.shape[:-1] + (1,)
            arrs = [np.broadcast_to(np.asarray(v, float), bshape) for v in body]
            z, pitch, roll = arrs[:3]
            with np.errstate(invalid="ignore"):
                b_ok = np.isfinite(arrs[0] + arrs[1] + arrs[2] + arrs[3] + arrs[4])
                b_ok &= (np.abs(pitch) <= p.attitude_limit) & (np.abs(roll) <= p.attitude_limit)
                b_ok &= np.abs(z) <= p.body_height_limit
            b_bad = ~b_ok | (not fresh)
            self._count("body", b_bad)
            last = self.last["body"]
            body = tuple(np.where(b_bad, lv, a) for lv, a in zip(last, arrs)) if last is not None else tuple(arrs)
            self.last["body"] = body
            rej = rej | b_bad
            if self.monitor is not None:
                force, body = self._monitor(force, rel, foot_velocity, body, fresh & ~b_bad, lost)
        return Inputs(force, rel, foot_velocity, body, speed, rej, fresh)

    def _monitor(self, force, rel, vel, body, usable, lost):
        """The body monitor (:func:`vtfic.control.redundancy.monitor`): estimates for the legs in U, and the
        attitude from the legs while the IMU is judged wrong."""
        n = self.shape[-1]
        rows = self.rd.started.shape[0]
        f2 = np.ascontiguousarray(np.reshape(force, (rows, n)), dtype=float)
        b2 = np.ascontiguousarray(np.concatenate([np.reshape(v, (rows, 1)) for v in body], axis=1), dtype=float)
        est = np.empty((rows, n))
        ok = np.empty(rows, dtype=np.bool_)
        legs = [np.ascontiguousarray(np.reshape(v, (rows, n)), float) for v in (rel, vel)]
        # (batch..., 1) in a batch, a scalar for one robot: one flag per robot's row
        usable = np.ascontiguousarray(np.broadcast_to(usable, self.shape[:-1] + (1,)).reshape(rows))
        redundancy.monitor_batch(self.monitor, self.rd, f2, *legs, b2, usable,
                                 np.ascontiguousarray(np.reshape(lost, (rows, n))), est, ok)
        bshape = self.shape[:-1] + (1,)
        self.estimable = ok.reshape(bshape)
        force = np.where(self.estimable, est.reshape(self.shape), force)
        body = tuple(b2[:, k].reshape(bshape) for k in range(b2.shape[1]))
        return force, body

    # -- modes -----------------------------------------------------------------
    def update_modes(self, time: float, estimator_ok: np.ndarray) -> np.ndarray:
        """Required mode from the budgets, degrade at once, recover one step after ``recovery_time``."""
        p, h = self.p, self.p.hold_cycles
        rd, bshape = self.rd, self.shape[:-1] + (1,)
        quiet = (self.stale == 0 and not self.mode.any() and estimator_ok.all() and not self.stuck.any()
                 and not self.dead.any() and not any(b.any() for b in self.bad.values())
                 and not (rd.imu.any() or rd.env.any() or rd.alarm.any() or rd.wrong.any()))
        if quiet:  # the common case: nothing wrong, nothing degraded
            self.ic_required = np.zeros(self.shape, dtype=bool)
            return self.mode
        req = np.zeros(self.shape, dtype=int)
        reason = np.full(self.shape, "", dtype=object)

        def need(level, cond, why):
            nonlocal req
            hit = cond & (level > req)
            reason[hit] = why
            req = np.where(hit, level, req)

        need(IC, ~estimator_ok, "estimator invalid")
        need(IC, np.broadcast_to(self.bad["speed"] > h, self.shape), "speed measurement lost")
        need(IC, np.broadcast_to(self.bad["body"] > h, self.shape), "attitude sensor lost")

        def robot(flag):
            return np.broadcast_to(flag.reshape(bshape), self.shape)
        need(IC, robot(rd.imu), "IMU judged wrong (attitude from the legs)")
        need(IC, robot(rd.env), "attitude envelope")
        need(IC, robot(rd.alarm), "body residual alarm, no candidate isolated")
        self.ic_required = req == IC   # such a leg runs IC's law even while its force is estimated
        # a wrong or lost force reading: estimated from the body equations where they can be, else hold
        lose = np.where(np.broadcast_to(self.estimable, self.shape), ESTIMATED, HOLD)
        need(lose, rd.wrong.reshape(self.shape), "force reading wrong (body residuals)")
        need(HOLD, self.bad["foot"] > h, "foot position lost")
        need(lose, (self.bad["force"] > h) & ~self.stuck & ~self.dead, "force sensor lost")
        need(lose, self.stuck, "force sensor stuck")
        need(lose, self.dead, "force sensor dead (reads no contact while the foot descends)")
        need(HOLD, np.full(self.shape, self.stale > h), "measurements stale (link)")
        n_hold = np.sum(np.maximum(req, self.mode) >= HOLD, axis=-1, keepdims=True)
        need(STOP, np.broadcast_to(n_hold > p.max_legs_in_hold, self.shape), "too many legs in hold")
        need(STOP, np.full(self.shape, self.stale > self.stall_cycles), "supervisor stalled: no fresh data")
        need(STOP, np.broadcast_to(np.any(self.mode == STOP, axis=-1, keepdims=True), self.shape), "stop latched")
        old = self.mode
        self.good_run = np.where(req < old, self.good_run + 1, 0)
        up = (self.good_run >= self.recovery_cycles) & (old != STOP)
        new = np.where(req > old, req, np.where(up, old - 1, old))
        # a held leg whose reading is good again has nothing to estimate
        new = np.where((new == ESTIMATED) & (req < ESTIMATED) & (old > ESTIMATED), IC, new)
        self.good_run = np.where(new != old, 0, self.good_run)
        for idx in zip(*np.nonzero(new != old)):
            why = reason[idx] if new[idx] > old[idx] else "inputs good again"
            row = int(np.ravel_multi_index(idx[:-1], self.shape[:-1])) if len(idx) > 1 else 0
            self.events.append({"time": round(float(time), 6), "leg": self._leg(idx), "from": MODE_NAMES[old[idx]],
                                "to": MODE_NAMES[new[idx]], "reason": why,
                                "residuals": {k: round(float(v), 3) for k, v in zip(redundancy.RESIDUALS,
                                                                                   rd.res[row])}})
        self.mode = new
        return new

    def _leg(self, idx: tuple) -> str:
        name = self.leg_names[idx[-1]] if idx[-1] < len(self.leg_names) else f"leg{idx[-1]}"
        return name if len(idx) == 1 else f"{list(idx[:-1])}:{name}"

    # -- output guard ------------------------------------------------------------------
    def _log_trips(self, kind: str, mask: np.ndarray, time: float) -> None:
        n = int(np.count_nonzero(mask))
        self.guard_trips[kind] += n
        if n and len(self.guard_log) < GUARD_LOG_MAX:
            for idx in zip(*np.nonzero(mask)):
                self.guard_log.append({"time": round(float(time), 6), "leg": self._leg(idx), "kind": kind})

    def guard(self, v: np.ndarray, x: np.ndarray, v_prev: np.ndarray, x_prev: np.ndarray, v_limit: float,
              time: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Last check of every command: finite, |v| ≤ limit, |Δv| ≤ a_max·T, inside the stroke.

        A non-finite command becomes "hold" (v → 0 within the acceleration limit, last
        position).  At a stroke end the position is clamped and an outward velocity
        zeroed, even where that exceeds the acceleration limit: the end stop is the
        harder limit.  Returns (velocity, position, modified) — ``modified`` marks the
        legs it changed.
        """
        p = self.p
        bad = ~(np.isfinite(v) & np.isfinite(x))
        self.non_finite_commands += int(np.count_nonzero(bad))
        self._log_trips("non_finite", bad, time)
        v = np.where(bad, 0.0, v)
        x = np.where(bad, x_prev, x)
        over = np.abs(v) > v_limit
        self._log_trips("velocity", over, time)
        v = np.clip(v, -v_limit, v_limit)
        dv = p.acceleration_limit * self.period
        jump = np.abs(v - v_prev) > dv * (1 + 1e-12)
        self._log_trips("acceleration", jump, time)
        v = np.clip(v, v_prev - dv, v_prev + dv)
        out = np.zeros(self.shape, dtype=bool)
        if p.stroke is not None:
            lo, hi = p.stroke
            out = (x < lo) | (x > hi)
            self._log_trips("stroke", out, time)
            outward = ((x < lo) & (v < 0)) | ((x > hi) & (v > 0))
            v = np.where(outward, 0.0, v)
            x = np.clip(x, lo, hi)
        return v, x, bad | over | jump | out
