"""The MuJoCo bound's rollouts: the commands' way to MuJoCo's controls, candidates rolled out on every core, and one
window's search (the method and its checks: `vtfic.bound`, docs/bound.md)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..interfaces import Command, Measurement
from .compiled import drive
from .engine import mujoco, rollout
from .plant import MujocoPlant


@dataclass
class Chain:
    """The commands' way to MuJoCo's controls from the plant's state now: the guard's limits, the lag, the depth
    range and the servos' set-points (`MujocoPlant.step`), vectorised over candidates."""

    plant: MujocoPlant
    velocity_limit: float  # [m/s] the guard's |Ẋ^c| limit
    step_limit: float  # [m/s] the guard's |ΔẊ^c| per period (acceleration limit × T)
    period: float  # [s]

    def project(self, u: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """``u`` (..., periods, 6) [m/s] within the guard's velocity and acceleration limits, period by period
        from the command ``previous`` (6,) before it: the guard leaves the result unchanged."""
        out = np.empty_like(u)
        prev = np.broadcast_to(previous, u[..., 0, :].shape)
        for k in range(u.shape[-2]):
            v = np.clip(u[..., k, :], -self.velocity_limit, self.velocity_limit)
            prev = out[..., k, :] = np.clip(v, prev - self.step_limit, prev + self.step_limit)
        return out

    def controls(self, u: np.ndarray) -> np.ndarray:
        """MuJoCo's ``ctrl`` (candidates, periods, nu) for the commands ``u`` (candidates, periods, 6) [m/s]
        applied from the plant's state now, exactly as ``plant.step`` sets it (`drive`, the ``pd`` servos)."""
        p, lay = self.plant, self.plant.layout
        n, periods = u.shape[:2]
        ctrl = np.broadcast_to(p.data.ctrl, (n, periods, p.model.nu)).copy()
        ctrl[:, :, lay.wheel_actuators] = p.speed_ref / p.r
        limited = np.clip(u, -p.velocity_limit, p.velocity_limit)
        constants, free = p.drive_constants(self.period), np.zeros(6, bool)
        for c in range(n):
            foot, rate, lengths = p.ref_foot.copy(), p.ref_rate.copy(), p.servo_lengths.copy()
            for k in range(periods):
                drive(
                    foot,
                    rate,
                    lengths,
                    limited[c, k],
                    free,
                    self.period,
                    *constants,
                    ctrl[c, k],
                    lay.strut_actuators,
                    True,
                )
        return ctrl


def contact_forces(plant: MujocoPlant, sensordata: np.ndarray) -> np.ndarray:
    """The legs' measured foot forces F^e [N], (..., 6), from MuJoCo sensor rows (..., nsensordata): each wheel's
    contact force along the body's z axis (the IMU quaternion's third column), as `MujocoPlant` measures it."""
    lay = plant.layout
    w, x, y, z = (sensordata[..., lay.quat_adr + i] for i in range(4))
    axis = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    force = sensordata[..., lay.force_adr[:, None] + np.arange(3)]  # (..., 6, 3) the ground's push
    return np.einsum("...lc,...c->...l", force, axis)


def attitude_deg(plant: MujocoPlant, sensordata: np.ndarray) -> np.ndarray:
    """The body's (pitch, roll) [deg], (..., 2), from MuJoCo sensor rows (..., nsensordata): asin of the IMU
    rotation's third row, as `MujocoPlant` measures them."""
    lay = plant.layout
    w, x, y, z = (sensordata[..., lay.quat_adr + i] for i in range(4))
    third_row = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x)], axis=-1)
    return np.degrees(np.arcsin(np.clip(third_row, -1.0, 1.0)))


class Rollouts:
    """Candidates rolled out from the plant's state now with ``mujoco.rollout`` on ``threads`` threads; each
    candidate's cost Σ (F^e − F^d)² [N²] over its periods."""

    def __init__(self, plant: MujocoPlant, target_force: float, threads: int):
        self.plant, self.target = plant, target_force
        self.datas = [mujoco.MjData(plant.model) for _ in range(threads)]
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state = np.empty(mujoco.mj_stateSize(plant.model, self.spec))

    def costs(
        self, ctrl: np.ndarray, tail: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For each candidate's controls ``ctrl`` (candidates, periods, nu), one plant step a period: its
        Σ (F^e − F^d)² [N²] per leg (candidates, 6), its Σ (pitch² + roll²) [deg²] and its peak |pitch|, |roll|
        [deg] (candidates,), and the same two sums' means over the last ``tail`` periods (the state it ends in)."""
        p = self.plant
        mujoco.mj_getState(p.model, p.data, self.state, self.spec)
        _, sensordata = rollout.rollout(
            p.model,
            self.datas,
            self.state[None],
            ctrl,
            initial_warmstart=p.data.qacc_warmstart[None],
            persistent_pool=True,
        )
        att = attitude_deg(p, sensordata)
        square = (contact_forces(p, sensordata) - self.target) ** 2  # (candidates, periods, 6)
        tilt = np.sum(att * att, axis=2)  # (candidates, periods)
        end = (np.mean(square[:, -tail:], axis=1), np.mean(tilt[:, -tail:], axis=1))
        return np.sum(square, axis=1), np.sum(tilt, axis=1), np.max(np.abs(att), axis=(1, 2)), *end


def perturbations(rng: np.random.Generator, samples: int, periods: int, knot: int, sigma: float) -> np.ndarray:
    """(samples, periods, 6) [m/s]: independent N(0, sigma²) values at knots every ``knot`` periods (the first at
    period 0, the last at or after the end), linear between them; sample 0 is zero (the incumbent)."""
    knots = np.arange(0, periods + knot, knot)
    values = rng.normal(0.0, sigma, (samples, knots.size, 6))
    values[0] = 0.0
    k = np.arange(periods)
    i = np.minimum(k // knot, knots.size - 2)
    frac = ((k - knots[i]) / knot)[None, :, None]
    return values[:, i] * (1 - frac) + values[:, i + 1] * frac


@dataclass
class Search:
    """One pass's receding-horizon search (`vtfic.bound`) on ``plant``, through ``chain`` and ``rollouts``: each
    window ``iterations`` rounds of ``samples`` candidates, perturbed by N(0, ``sigma``²) [m/s] at knots every
    ``knot`` periods over ``horizon`` periods, ``sigma`` times ``shrink`` from one round to the next, drawn from
    the stream ``seed`` and the window's first period.  A period's cost: the legs' weighted squared force
    errors [N²] and ``attitude_weight`` [N²/deg²] × (pitch² + roll²) [deg²]; a candidate whose |pitch| or |roll|
    exceeds ``attitude_limit`` [deg] is taken only where every one does."""

    plant: MujocoPlant
    chain: Chain
    rollouts: Rollouts
    target_force: float  # [N]
    horizon: int  # [periods]
    knot: int  # [periods]
    samples: int
    iterations: int
    sigma: float  # [m/s]
    shrink: float
    seed: int
    attitude_weight: float  # [N²/deg²]
    attitude_limit: float  # [deg]
    terminal: float  # [periods] how long the terminal cost holds a window's end state
    #: the warm-start controller run closed-loop from the plant's state now: its commands (h, 6) [m/s] for the
    #: next h periods (None: the incumbent alone)
    proposal: Callable[[int], np.ndarray] | None = None
    #: told of each committed period's measurement (the warm-start controller follows the committed run)
    observe: Callable[[Measurement], None] | None = None

    def _total(self, costs: tuple[np.ndarray, ...], weights: np.ndarray) -> np.ndarray:
        forces, attitude, peak, end_forces, end_attitude = costs
        stage = forces @ weights + self.attitude_weight * attitude
        # the terminal cost: the state the window ends in, held for `terminal` periods (an offset the horizon
        # cannot see the end of, a leg left too long or the body left tilted, is paid for as it persists)
        terminal = self.terminal * (end_forces @ weights + self.attitude_weight * end_attitude)
        return stage + terminal + np.where(peak > self.attitude_limit, 1e30, 0.0)

    def _costs(self, u: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(total cost, per-leg force sums) of candidates ``u`` (candidates, periods, 6)."""
        found = self.rollouts.costs(self.chain.controls(u), max(1, u.shape[1] // 10))
        return self._total(found, weights), found[0]

    def window(self, u: np.ndarray, t0: int, steps: int, weights: np.ndarray) -> np.ndarray:
        """The best plan found for the periods from ``t0`` (at most the horizon, within ``steps``), from the
        incumbent ``u[t0:]``, with the plant at period ``t0``."""
        h = min(self.horizon, steps - t0)
        previous = u[t0 - 1] if t0 else np.zeros(6)
        plan = self.chain.project(u[t0 : t0 + h][None], previous)[0]
        best = float(self._costs(plan[None], weights)[0][0])
        if self.proposal is not None:  # an open-loop incumbent drifts once the state has left its run: feedback
            alt = self.chain.project(self.proposal(h)[None], previous)[0]
            cost = float(self._costs(alt[None], weights)[0][0])
            if cost < best:
                plan, best = alt, cost
        rng = np.random.default_rng((self.seed, t0))
        sigma = self.sigma
        for _ in range(self.iterations):
            cands = self.chain.project(plan[None] + perturbations(rng, self.samples, h, self.knot, sigma), previous)
            costs, per_leg = self._costs(cands, weights)
            # the legs interact only through the body, weakly: each leg's best perturbation, from whichever
            # candidate it came, makes one more candidate (so a round searches each leg's space, not only the
            # product space's few samples)
            mixed = self.chain.project(cands[np.argmin(per_leg, axis=0), :, np.arange(6)].T[None], previous)
            cands = np.concatenate([cands, mixed])
            costs = np.concatenate([costs, self._costs(mixed, weights)[0]])
            i = int(np.argmin(costs))
            if costs[i] < best:
                plan, best = cands[i], float(costs[i])
            sigma *= self.shrink
        return plan

    def commit(self, u: np.ndarray, start: int, stop: int, weights: np.ndarray) -> float:
        """Step the plant through ``u[start:stop]``; the periods' weighted cost (`stage_cost`)."""
        forces, angles = np.empty((stop - start, 6)), np.empty((stop - start, 2))
        for k in range(start, stop):
            m = self.plant.step(Command.of_velocity(u[k]), self.chain.period)
            if self.observe is not None:
                self.observe(m)
            forces[k - start], angles[k - start] = m.force, (m.pitch, m.roll)
        return stage_cost(forces, np.degrees(angles), self.target_force, weights, self.attitude_weight)


def stage_cost(
    forces: np.ndarray, angles: np.ndarray, target_force: float, weights: np.ndarray, attitude_weight: float
) -> float:
    """The search's cost of measured periods: Σ over periods of the legs' weighted (F^e − F^d)² [N²], from
    ``forces`` (periods, 6) [N], plus ``attitude_weight`` [N²/deg²] × (pitch² + roll²) from ``angles``
    (periods, 2) [deg] (`Search`; the terminal cost is the search's alone, not a period's)."""
    return float(np.sum(((forces - target_force) ** 2) @ weights) + attitude_weight * np.sum(angles * angles))
