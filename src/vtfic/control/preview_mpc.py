"""``preview-mpc``: a model-predictive controller of each leg's foot, which reads the terrain map ahead and
solves one quadratic program per control period with OSQP (the ``mpc`` extra).

A controller of the API (`vtfic.control.api`) at the ``"velocity"`` level: it commands each leg's foot
velocity [m/s], and the safety stack wraps it as every controller (checks, modes, envelope, guard).

**The model**, per leg, over the nodes t_1 = T (one control period, the one the command is applied for), then
every Δ = ``node_spacing`` up to ``horizon`` (`node_times`).  The decision variables are the foot's velocity
commands w_k [m/s] (hip-relative, Z up), each held over the interval that ends at node k; the foot follows
them through a first-order lag of ``actuator_lag`` τ (`PlantFacts.actuator_lag`; τ = 0: within the period).
Its deviation from moving on at its present velocity v0 is linear in w and v0 (`foot_matrices`, exact):
f = F_w·w + F_v·v0 [m], ḟ = V_w·w + V_v·v0 [m/s], and its acceleration at each node a = A_w·w + A_v·v0.

The ground under the wheel follows the map's wheel-centre path c(s) at s = v0·t (`TerrainPreview`); its
deviation from moving on at its present velocity is g_j = c(v0·t_j) − c(0) − v0·c'(0)·t_j, ġ_j = v0·(c'(v0·t_j)
− c'(0)), with the path's slopes c' from the same weighted quadratic fit as ``map-preview``'s
(`vtfic.control.map_preview.fit_motion`, over ±``window``) and the heights integrated from them (the
trapezoid rule over the nodes).  The contact is the controller's model of the ground, eq. 2:
F = k^e·δ + b^e·δ̇ + m^e·δ̈ (`PlantFacts.ground_stiffness`, ``ground_damping``, ``ground_mass``: m^e only
under the single leg's P1 contact), δ the compression.  So the force at t_j is

    F_j = F_0 + k^e·(δ̂̇_0·t_j + g_j − f_j) + b^e·(ġ_j − ḟ_j) − m^e·(a_j − a_0)  =  φ_j − (M·w)_j,

with F_0 the measured (checked) force, a_0 the foot's acceleration over the last period (measured), and δ̂̇_0
the compression rate of a built-in chain's disturbance estimator (FDFE, ``estimator``'s: eqs. 5–10), which
sees the same observations.  The ground's own acceleration under a P1 contact is left out.  So is the body's
motion beyond its present velocity: a per-leg model, in which the other legs' effect on the body is a
disturbance that the next period's measurement corrects (the receding horizon).

**The program** (each leg's independent; the six in one block-diagonal program):

    min  Σ_j (F_j − F^d)² + Σ_k (``acceleration_cost``·(w_k − w_k−1)/h_k)² + ``slack_cost``·Σ (s + s')
    s.t. |w_k| ≤ the guard's velocity limit;  |w_k − w_k−1| ≤ its acceleration limit × h_k (w_−1: the last
         command);  the foot's position at each node within the stroke (when the plant has one);
         F_j ≥ ``min_force`` − s_j (a minimum contact force, so that the wheel does not lift);
         |F_j − F^d| ≤ ``force_band`` + s'_j (the per-leg clip of the built-ins' body terms);  s, s' ≥ 0,

h_k the intervals' lengths.  The contact constraints are soft (slacks with an exact L1 penalty), and the
stroke's bounds are moved, where the limits cannot meet them, to the nearest positions the limits reach (the
command turned at the acceleration limit from the last, which is itself kept within the velocity limit), so
the program is always feasible: a foot already beyond its stroke, or too fast to stop before its end (a
fault, a narrowed stroke), is asked to do its best, not the impossible.  Its Hessian and constraint matrix
do not depend on the measurement or the map: they are factorised once when a run starts, and each period
only the linear cost and the bounds change (OSQP's ``update``), warm-started from the last solution.  The
command is the plan's first, w_0.  Where OSQP does not return a solution (``diag.solved`` 0: unsolved, or an
iterate it calls infeasible), every leg holds its last command, clipped to the guard's limits; so a command
is never NaN and never beyond the limits, whatever the solver does.

**Where the map is not used.**  A leg plans on flat ground ahead (g = ġ = 0: the ground moving on at its
present velocity, a reactive MPC) when a sample of its fit is missing, the fit's σ on the slope gives a
force σ b^e·v0·σ(c') above ``max_force_std``, the registration's σ is above ``max_shift``, v0 is below
``min_speed``, or the map is distrusted (the same checks as ``map-preview``'s,
`vtfic.control.map_preview.check_map`).  ``diag.preview_used`` says which legs read the map;
``diag.solve_us`` the program's solve time [µs] (OSQP's own); ``diag.iterations`` its iterations;
``diag.solved`` whether OSQP solved it (one program for every leg); ``diag.planned_force`` the force the plan
expects at t_1 [N].
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from ..validation import ConfigError, field
from .api import BuiltinTargets, Observation, PlantFacts
from .map_preview import MapReadParams, check_map, check_state, fit_motion, read_window, registration_std


def _osqp() -> Any:
    try:
        import osqp
    except ImportError:
        raise ConfigError(
            "control.controller = preview-mpc needs OSQP: pip install 'vtfic[mpc]' (allowed: with the mpc extra)"
        ) from None
    return osqp


def node_times(period: float, horizon: float, spacing: float) -> np.ndarray:
    """The plan's nodes t_1 … t_N [s]: one control ``period`` T, then every ``spacing`` Δ up to ``horizon``
    (the first interval is the period the command is applied for; the rest are coarser)."""
    return period + spacing * np.arange(max(1, 1 + round((horizon - period) / spacing)))


def foot_matrices(times: np.ndarray, lag: float) -> tuple[np.ndarray, ...]:
    """The foot's response at the nodes ``times`` (N,) [s] to commanded velocities w (N,) [m/s], each held
    over the interval that ends at its node, through a first-order lag of time constant ``lag`` [s] (0: the
    velocity ramps to the command within the interval's first ``times[0]``, the control period, as the plants'
    ideal actuator does).  Returns (F_w, F_v, V_w, V_v, A_w, A_v): the deviation of its position f = F_w·w +
    F_v·v0 [m] and velocity ḟ = V_w·w + V_v·v0 [m/s] from moving on at its present velocity v0, and its
    acceleration at each node a = A_w·w + A_v·v0 [m/s²] (with a lag: (w_j − v_j)/τ; without: the ramp's, in the
    period that ends at the node)."""
    big_n = times.size
    lengths = np.diff(np.concatenate([[0.0], times]))
    # columns: w_0 … w_N−1, then v0; exact over each interval: v⁺ = e·v + (1 − e)·w, u⁺ = u + w·h + (v − w)·τ(1 − e)
    u, v = np.zeros(big_n + 1), np.zeros(big_n + 1)
    v[big_n] = 1.0
    pos, vel, acc = (np.zeros((big_n, big_n + 1)) for _ in range(3))
    for k, h in enumerate(lengths):
        w = np.zeros(big_n + 1)
        w[k] = 1.0
        e = np.exp(-h / lag) if lag > 0 else 0.0
        before = v
        u = u + w * h + (v - w) * (lag * (1.0 - e) if lag > 0 else 0.0)
        v = e * v + (1.0 - e) * w
        pos[k], vel[k] = u, v
        if lag > 0:
            acc[k] = (w - v) / lag
        elif k == 0 or abs(h - lengths[0]) <= 1e-12 * h:  # the ramp fills the interval: its last period's
            acc[k] = (v - before) / lengths[0]
    pos[:, big_n] -= times  # less the present velocity's own motion
    vel[:, big_n] -= 1.0
    return pos[:, :big_n], pos[:, big_n], vel[:, :big_n], vel[:, big_n], acc[:, :big_n], acc[:, big_n]


def ground_deviation(slopes: np.ndarray, speed: float, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(g, ġ), each (n, N): the ground's deviation [m], [m/s] at the nodes from moving on at its present
    velocity, given the path's slopes c' (N + 1, n) at s = 0 and s = v0·t_1 … v0·t_N (heights by the trapezoid
    rule)."""
    s = speed * np.concatenate([[0.0], times])[:, None]
    heights = np.concatenate(
        [np.zeros((1, slopes.shape[1])), np.cumsum(0.5 * np.diff(s, axis=0) * (slopes[1:] + slopes[:-1]), 0)]
    )
    g = heights - slopes[0] * s
    g_rate = speed * (slopes - slopes[0])
    return g[1:].T, g_rate[1:].T


#: OSQP's statuses whose iterate is taken: solved, and solved to a looser tolerance
SOLVED = (1, 2)

#: the program's units (its conditioning): forces in 100 N, positions in mm; OSQP's own equilibration could
#: not make up for N against m (near a stroke end it found the program infeasible, x = 0 being feasible)
FORCE_UNIT, POSITION_UNIT = 100.0, 1e-3


class ProgramLayout:
    """The block-diagonal program of n legs (module docstring), in `FORCE_UNIT` and `POSITION_UNIT`.
    Variables per leg: [w (N) [m/s], s (N), s' (N) [FORCE_UNIT]].  Rows per leg: command (N), its change (N),
    stroke (N, with a stroke), min force (N), the band's upper and lower sides (N each), the slacks (2N).
    ``P`` and ``A`` are scipy CSC matrices, fixed for a run; ``force_rows`` (N, N) [N per m/s] is M in
    F_j = φ_j − (M·w)_j.  ``ground``: the contact model's (k^e [N/m], b^e [N·s/m], m^e [kg]); ``limits``: the
    guard's (velocity [m/s], acceleration [m/s²], stroke low, high [m]), the stroke ±inf where there is none."""

    def __init__(
        self, n: int, times: np.ndarray, lag: float, ground: tuple[float, float, float], params, limits: tuple
    ):
        n_nodes = times.size
        vlim, alim, lo, hi = limits
        has_stroke = bool(np.isfinite(lo) or np.isfinite(hi))
        self.n, self.N, self.has_stroke, self.times, self.stroke = n, n_nodes, has_stroke, times, (lo, hi)
        k_e, b_e, m_e = ground
        self.pos_w, self.pos_v, self.vel_w, self.vel_v, acc_w, acc_v = foot_matrices(times, lag)
        self.force_rows = k_e * self.pos_w + b_e * self.vel_w + m_e * acc_w
        self.force_v = k_e * self.pos_v + b_e * self.vel_v + m_e * acc_v  # the force's part from v0 [N per m/s]
        m = self.force_rows / FORCE_UNIT
        eye, zero = np.eye(n_nodes), np.zeros((n_nodes, n_nodes))
        change = eye - np.eye(n_nodes, k=-1)  # w_k − w_k−1 (w_−1: the last command, in the bounds)
        self.lengths = np.diff(np.concatenate([[0.0], times]))  # [s]
        rate = change / self.lengths[:, None]  # [1/s]: the command's acceleration
        self.rate_weight = (params.acceleration_cost / FORCE_UNIT) ** 2
        hessian = m.T @ m + self.rate_weight * (rate.T @ rate)
        leg_p = np.block([[hessian, zero, zero], [zero, zero, zero], [zero, zero, zero]])
        rows = [[eye, zero, zero], [change, zero, zero]]
        if has_stroke:
            rows.append([self.pos_w / POSITION_UNIT, zero, zero])
        # F_j ≥ F_min − s_j: −M·w + s ≥ F_min − φ;
        # |F_j − F^d| ≤ band + s'_j: M·w + s' ≥ e − band and −M·w + s' ≥ −band − e (e = φ − F^d)
        rows += [[-m, eye, zero], [m, zero, eye], [-m, zero, eye], [zero, eye, zero], [zero, zero, eye]]
        self.P = sp.block_diag([sp.csc_matrix(np.triu(2.0 * leg_p))] * n, format="csc")
        self.A = sp.block_diag([sp.csc_matrix(np.block(rows))] * n, format="csc")
        self.min_force, self.band = params.min_force, params.force_band
        # the buffers of `vectors`, their constant parts filled here: rows as blocks (n, block, N)
        blocks = len(rows)
        self._m = m
        self._first_weight = 2.0 * self.rate_weight * rate[0, 0] ** 2
        self.acceleration_step = alim * self.lengths[0]  # the guard's largest change of the command in a period
        self._drift_v = times + self.pos_v  # u0 + v0·(t + F_v): where the foot goes without a command
        self._pos_rows = (self.pos_w / POSITION_UNIT).T  # commands (n, N) @ this: the stroke rows' values
        self._reach = alim * np.cumsum(self.lengths)  # the largest change of the command by each interval [m/s]
        self.velocity_limit = vlim
        self._q = np.empty((n, 3 * n_nodes))
        self._q[:, n_nodes:] = params.slack_cost / FORCE_UNIT  # slack_cost per N, in FORCE_UNIT²
        self._low = np.zeros((n, blocks, n_nodes))
        self._up = np.full((n, blocks, n_nodes), np.inf)
        self._low[:, 0], self._up[:, 0] = -vlim, vlim
        self._low[:, 1], self._up[:, 1] = -alim * self.lengths, alim * self.lengths

    def vectors(self, phi: np.ndarray, target: float, last: np.ndarray, v0: np.ndarray, u0: np.ndarray):
        """(q, l, u) for the forces predicted without a command φ (n, N) [N] (the foot's own present velocity
        included), the target F^d [N], each leg's last command ``last`` (within the velocity limit), foot
        velocity v0 [m/s] and position u0 [m] (n,): the only parts of the program that change from period to
        period (written into buffers whose constant parts `__init__` filled; OSQP copies them)."""
        big_n = self.N
        error = (phi - target) / FORCE_UNIT  # (n, N): the force error without a command
        q, low, up = self._q, self._low, self._up
        q[:, :big_n] = -2.0 * error @ self._m  # ∂/∂w of Σ(e − M·w)²: −2·Mᵀe
        # the first change is from the last command: its cost's linear part, of (rate·(w_0 − last))²
        q[:, 0] -= self._first_weight * last
        low[:, 1, 0] = last - self.acceleration_step
        up[:, 1, 0] = last + self.acceleration_step
        at = 2
        if self.has_stroke:
            drift = u0[:, None] + v0[:, None] * self._drift_v
            # the lowest and highest positions the limits allow (the command turned at the acceleration limit
            # from the last, within the velocity limit; a node's position rises with every command): a bound
            # beyond them is moved to them, so that the program stays feasible (module docstring)
            reach = self._reach[None, :]
            lowest = np.clip(last[:, None] - reach, -self.velocity_limit, self.velocity_limit) @ self._pos_rows
            highest = np.clip(last[:, None] + reach, -self.velocity_limit, self.velocity_limit) @ self._pos_rows
            low[:, 2] = np.minimum((self.stroke[0] - drift) / POSITION_UNIT, highest)
            up[:, 2] = np.maximum((self.stroke[1] - drift) / POSITION_UNIT, lowest)
            at = 3
        low[:, at] = (self.min_force - phi) / FORCE_UNIT
        low[:, at + 1] = error - self.band / FORCE_UNIT
        low[:, at + 2] = -self.band / FORCE_UNIT - error
        return q.reshape(-1), low.reshape(-1), up.reshape(-1)


class PreviewMPC:
    """Each leg's foot planned over the map's ground ahead by a constrained quadratic program, solved by OSQP
    every period (module docstring; docs/preview.md)."""

    level = "velocity"
    reads_preview = True
    preview_optional = True  # without a sensor mounted, every leg plans on flat ground ahead
    #: the stack's attitude correction (a PI on the body's height, pitch and roll, added to every foot's
    #: command) stays on: each leg's plan tracks its force and leaves the body to it; without it the legs drift
    #: wherever the body's weight is not shared equally (on MuJoCo, 0.1 m/s within 2 s)
    attitude_correction = True

    class Params(MapReadParams):
        """The MPC's options; the safety stack's are ``ic``'s, set beside them in ``control.options``."""

        estimator: str = field(
            "recommended", doc="the built-in preset whose disturbance estimator (FDFE) gives each leg's δ̂̇"
        )
        horizon: float = field(
            0.05, unit="s", ge=0.05, le=0.3, doc="the plan's length: one period, then node_spacing steps"
        )
        node_spacing: float = field(0.01, unit="s", ge=0.001, le=0.05, doc="Δ: the plan's step")
        acceleration_cost: float | None = field(
            None,
            unit="N/(m/s²)",
            ge=0,
            le=1e4,
            doc="the weight of the command's change per unit of time (its acceleration) against the force error; "
            "None: 2 on a point contact (the reduced plants), 5 under a wheel (MuJoCo, whose legs' own dynamics "
            "the model leaves out: below 4 its loop rings at about 50 Hz); from a scan of 2–8 on the single slope at "
            "1 and 2 m/s (docs/preview.md)",
        )
        actuator_lag: float | None = field(
            None,
            unit="s",
            ge=0,
            le=0.2,
            doc="the time constant of the foot's first-order lag behind the command in the plan's model; None: "
            "the plant's (PlantFacts.actuator_lag)",
        )
        min_force: float = field(50.0, unit="N", ge=0, le=1e5, doc="the contact force the plan keeps (soft)")
        force_band: float | None = field(
            None, unit="N", gt=0, le=1e5, doc="|F − F^d| the plan allows (soft); None: the stack's per-leg clip"
        )
        slack_cost: float = field(
            1e3, unit="N", gt=0, le=1e9, doc="the L1 weight of a soft constraint's violation, per newton of it"
        )
        max_iterations: int = field(200, unit="", ge=10, le=100000, doc="OSQP's iteration limit per period")

    @staticmethod
    def init(params, plant: PlantFacts, obs: Observation):
        """The program, factorised once, and the estimator's chain."""
        stack = plant.stack_params
        assert stack is not None  # the wrapper always gives the resolved stack
        resolved = {
            "window": read_window(params, plant),
            "force_band": params.force_band if params.force_band is not None else stack.attitude.moment_force_limit,
            "acceleration_cost": (
                params.acceleration_cost
                if params.acceleration_cost is not None
                else (5.0 if plant.contact_radius > 0 else 2.0)
            ),
        }
        params = params.model_copy(update=resolved)
        times = node_times(plant.period, params.horizon, params.node_spacing)
        lag = params.actuator_lag if params.actuator_lag is not None else plant.actuator_lag
        ground = (plant.ground_stiffness, plant.ground_damping, plant.ground_mass)
        layout = ProgramLayout(plant.n_legs, times, lag, ground, params, _limits(plant))
        solver = _osqp().OSQP()
        v0 = np.asarray(obs.foot_velocity, float)
        still = np.full((plant.n_legs, times.size), plant.target_force)
        start = np.clip(v0, -plant.velocity_limit, plant.velocity_limit)
        q, low, up = layout.vectors(still, plant.target_force, start, v0, np.asarray(obs.foot_height, float))
        solver.setup(
            layout.P,
            q,
            layout.A,
            low,
            up,
            verbose=False,
            warm_starting=True,
            polishing=False,
            eps_abs=1e-3,
            eps_rel=1e-4,
            max_iter=params.max_iterations,
            # warm-started from the last period, it converges in about 10 iterations: checked every 5 (OSQP's
            # default, 25, made every solve run 25; the plans are the same, the solve half as long)
            check_termination=5,
        )
        chain = BuiltinTargets(params.estimator, plant)
        if not chain.controller.params.fdfe.enabled:
            raise ConfigError(
                f"control.options.estimator = {params.estimator!r}: its disturbance estimator (FDFE) is off, so "
                "it gives no compression rate (allowed: a preset with fdfe.enabled, such as recommended, dob, vtfic)"
            )
        return {
            "params": params,
            "layout": layout,
            "solver": solver,
            "chain": chain,
            "last": start,  # the last velocity command [m/s]
            "velocity": v0.copy(),  # the foot's velocity a period ago [m/s], for its acceleration
            "period": plant.period,
            "ground": ground,  # the model's k^e [N/m], b^e [N·s/m], m^e [kg]
            "nodes": np.concatenate([[0.0], times]),  # t_0 = 0, t_1 … t_N [s]
        } | check_state(params, plant)

    @staticmethod
    def step(params, state, obs: Observation):
        """The first period of each leg's plan: a foot velocity [m/s] per leg."""
        params, layout = state["params"], state["layout"]
        chain = state["chain"]
        chain.targets(obs)
        n = layout.n
        speed = float(np.mean(obs.speed))
        normal = obs.modes == 0 if obs.modes is not None else np.ones(n, dtype=bool)
        v0 = np.asarray(obs.foot_velocity, float)
        # a leg the stack ran on its own law last period starts its plan from where its foot moves
        vlim = layout.velocity_limit
        last = np.clip(np.where(normal, state["last"], v0), -vlim, vlim)
        g = g_rate = np.zeros((n, layout.N))
        used = np.zeros(n)
        fault = np.zeros(n)
        view = obs.preview
        if view is not None:
            fault = check_map(params, state, view, chain, obs.time)
        if view is not None and speed >= params.min_speed:
            centres = speed * state["nodes"][:, None] + np.zeros(n)  # (N + 1, n) [m] ahead of each hub
            slopes, _, slope_std, _ = fit_motion(view.offsets, view.height, view.std, centres, params.window)
            # each leg's worst force σ [N] over its nodes from the fitted slopes' σ: b^e·v0·σ(c')
            noise = state["ground"][1] * speed * np.max(np.nan_to_num(slope_std, nan=np.inf), axis=0)
            # the registration: the ground at the plan's far end may lie σ_x = odometry_std·travel off
            sigma_x = registration_std(state, view, centres[-1, 0])
            ok = np.all(np.isfinite(slopes), axis=0) & (noise <= params.max_force_std) & (fault == 0)
            ok &= sigma_x <= params.max_shift
            if ok.any():
                g_all, rate_all = ground_deviation(np.where(ok, slopes, 0.0), speed, layout.times)
                g, g_rate = np.where(ok[:, None], g_all, 0.0), np.where(ok[:, None], rate_all, 0.0)
            used = ok.astype(float)
        rate = chain.controller.state.deflection_rate[0]  # δ̂̇_0 [m/s]
        k_e, b_e, m_e = state["ground"]
        times = layout.times[None, :]
        force = np.asarray(obs.force, float)[:, None]
        phi = force + k_e * (rate[:, None] * times + g) + b_e * g_rate - layout.force_v * v0[:, None]
        if m_e > 0:  # the foot's acceleration now is in F_0: the plan's is counted from it
            phi += m_e * ((v0 - state["velocity"]) / state["period"])[:, None]
        state["velocity"] = v0.copy()
        q, low, up = layout.vectors(phi, obs.target_force, last, v0, np.asarray(obs.foot_height, float))
        solver = state["solver"]
        solver.update(q=q, l=low, u=up)
        result = solver.solve(raise_error=False)  # an unsolved program is reported (diag.solved), not raised
        solved = result.info.status_val in SOLVED
        if solved and result.x is not None and np.all(np.isfinite(result.x)):
            x = result.x.reshape(n, 3 * layout.N)
        else:  # hold the last command (module docstring)
            x = np.zeros((n, 3 * layout.N))
            x[:, : layout.N] = last[:, None]
            solved = False
        step = layout.acceleration_step
        command = np.clip(x[:, 0], np.maximum(last - step, -vlim), np.minimum(last + step, vlim))
        state["last"] = command
        return (
            state,
            command,
            {
                "preview_used": used,
                "preview_fault": fault,
                "solve_us": 1e6 * result.info.solve_time,
                "iterations": float(result.info.iter),
                "solved": float(solved),
                "planned_force": phi[:, 0] - x[:, : layout.N] @ layout.force_rows[0],  # F at t_1 [N]
            },
        )


def _limits(plant: PlantFacts) -> tuple[float, float, float, float]:
    """(velocity [m/s], acceleration [m/s²], stroke low, high [m]) of the guard, which the plan respects."""
    lo, hi = plant.stroke if plant.stroke is not None else (-np.inf, np.inf)
    return plant.velocity_limit, plant.acceleration_limit, lo, hi
