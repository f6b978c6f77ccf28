"""The robots behind vtfic's environments: B robots stepped a few control periods at a time, with a policy's
per-leg output entering the controller of each (its safety layer included) at one of the API's levels.

* `ReducedBatch`: B reduced robots (six legs or one) in one compiled call per step
  (`vtfic.sim.compiled.hex_batch` / ``leg_batch``), shared across ``threads`` threads, each robot with
  its own scenario (terrain, speed, ground) and one controller parameter set for all;
* `PlantLoop`: one robot on any plant object (MuJoCo, or a reduced plant with a fault injector),
  the plant in Python and the controller's compiled step called once a period.

Both are built from the `Built` simulations of their robots, so an episode runs
exactly what ``vtfic run`` builds for its scenario; both expose the same batch arrays (``force``, ``rel``,
``vel``, ``body``, ``speed``, ``modes``, ``target``, …) that `vtfic.gym.config.Layout` reads, and can
log an episode as a run does (`_Batch.result`).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..control import compiled as core
from ..interfaces import Command
from ..kernels import entry_point
from ..sim import compiled as sc_mod
from ..sim.runner import run_counters
from ..sim.scenario import Built
from ..terrain.compiled import ROAD_INTERP, ROAD_SAMPLER, sample, terrain_tables
from ..terrain.field import TrackProfile
from ..trajectory import SIGNALS, Result
from ..validation import ConfigError, flat
from .config import ACTION_LEVEL, Layout

#: the info's entries that are arrays for one robot (per leg, per guard kind); the others are numbers
_ROW_ARRAYS = frozenset(("modes", "guard_trips"))


def _rows(dst: Any, src: Any, rows: np.ndarray) -> None:
    """Copy a one-robot state ``src`` into ``rows`` of a batch state ``dst`` (nested tuples of arrays)."""
    if isinstance(dst, tuple):
        for d, s in zip(dst, src):
            _rows(d, s, rows)
    else:
        dst[rows] = src[0]


def _shard(state: Any, lo: int, hi: int) -> Any:
    """Rows lo…hi−1 of a batch state, as views (the same memory)."""
    if isinstance(state, tuple):
        return type(state)(*(_shard(s, lo, hi) for s in state))
    return state[lo:hi]


class _Batch:
    """The controller side of B robots: one parameter set, the batch state, its buffers and the step."""

    def __init__(self, builts: list[Built], layout: Layout):
        first = builts[0]
        self.layout = layout
        self.level = ACTION_LEVEL[layout.cfg.action]
        self.op = layout.outcome_parameters()
        self.low, self.high = layout.bounds
        self.params = first.resolved.params
        self.leg_names = tuple(first.plant.leg_names)
        self.B, self.n = len(builts), len(self.leg_names)
        self.packed = core.pack(self.params, self.n)
        self.period = float(self.params.period)
        self.ahead = np.asarray(layout.cfg.ahead if layout.cfg.privileged else (), float)
        B, n = self.B, self.n
        self.m = core.measurement_buffers(B, n)
        self.out = core.new_outputs(B, n)
        self.work: tuple = ()  # the step's work buffers, once the state's predictor order is known
        self.ext = np.zeros((B, layout.action_space.shape[0]))  # (B, n), or (B, 3n) for the impedance
        self.target = np.empty(B)  # F^d over the step [N]
        self.obs_target = np.empty(B)  # F^d at the time the step ends at (the observation's) [N]
        self.sig = np.zeros((B, 3, n))
        # what a robot's first observation shows of the diagnostics: no step yet, F^di at the target
        self.reset_diag = np.zeros((len(core.DIAGNOSTICS), B, n))
        self.sums = np.zeros((B, 3))
        self.obs = np.zeros((B, layout.size), np.float32)
        self.reward = np.zeros(B)
        self.done = np.zeros(B, bool)
        self.view = np.zeros((B, n, len(self.ahead)))
        self.rel0, self.z0 = np.zeros((B, n)), np.zeros(B)
        self.k_e, self.b_e = np.zeros(B), np.zeros(B)
        self.f0 = np.zeros(B)  # [N] each robot's nominal target
        self.stepped = np.zeros(0, int)  # the robots whose scenario steps its target
        self.builts: list[Built] = list(builts)
        self.cs: core.ControllerState | None = None
        self.log: dict[str, list] | None = None

    if TYPE_CHECKING:  # what each engine (ReducedBatch, PlantLoop) provides: its plants' state, its view ahead

        @property
        def time(self) -> np.ndarray:
            """Each robot's plant time [s], ``(B,)``."""

        @property
        def speed(self) -> np.ndarray:
            """Each robot's forward speed [m/s], ``(B,)``."""

        @property
        def force(self) -> np.ndarray:
            """Contact forces F^e [N], ``(B, n)``."""

        @property
        def rel(self) -> np.ndarray:
            """Foot heights [m], ``(B, n)``."""

        @property
        def vel(self) -> np.ndarray:
            """Foot velocities [m/s], ``(B, n)``."""

        @property
        def body(self) -> np.ndarray:
            """Body state ``(B, 5)``: height [m], pitch and roll [rad], pitch and roll rates [rad/s]."""

        def look_ahead(self, row: int) -> None:
            """Robot ``row``'s privileged view: the terrain ``ahead`` of each foot, relative to the terrain under it."""

    def check_params(self, built: Built) -> None:
        """Every robot of a batch shares one controller parameter set: refuse a scenario that changes it."""
        if built.resolved.params != self.params:
            mine, theirs = flat(self.params.model_dump()), flat(built.resolved.params.model_dump())
            key = next(k for k in mine if mine[k] != theirs.get(k))
            raise ConfigError(
                f"randomize: scenario {built.scenario.name!r} gives the controller {key} = {theirs[key]} "
                f"where the batch's is {mine[key]}; every robot of a batch shares one controller "
                "parameter set (draw plant, terrain and speed keys)"
            )

    def init_rows(self, rows: np.ndarray, measurements: list) -> None:
        """Each row's controller state from its plant's first measurement (``VTFICController.reset``)."""
        one = core.measurement_buffers(1, self.n)
        for row, m in zip(rows, measurements):
            has_body = core.load_measurement(m, one)
            state = core.init(self.packed, one, has_body)
            if self.cs is None:  # the first reset: the batch's state, every row then set below
                self.cs = core.init(self.packed, core.measurement_buffers(self.B, self.n), has_body)
                self.work = core.scratch(self.n, self.cs.pred_w.shape[2])
            _rows(self.cs, state, np.array([row]))
            self.rel0[row] = np.asarray(m.foot_height, float).reshape(self.n)
            self.z0[row] = float(m.body_height) if m.body_height is not None else 0.0
            resolved = self.builts[row].resolved
            self.k_e[row], self.b_e[row] = resolved.k_e, resolved.b_e
            self.f0[row] = resolved.params.target_force
            self.target[row] = self.obs_target[row] = self.f0[row]
        self.stepped = np.array([b for b, built in enumerate(self.builts) if built.resolved.target_steps], int)
        self.set_targets()
        self.sums[rows] = 0.0
        for row in rows:  # the first observation of each restarted robot, and its view ahead
            self.reset_diag[:, row] = 0.0
            self.reset_diag[core.DIAGNOSTICS.index("F_di"), row] = self.obs_target[row]
            self.outcome(row, 1, self.reset_diag)
            if len(self.ahead):
                self.look_ahead(row)

    def outcome(self, row: int, periods: int, diag: np.ndarray) -> None:
        """Robot ``row``'s observation, reward and end from its plant's measurement now (the compiled
        `vtfic.sim.compiled.outcome`)."""
        body = self.body[row] if self.n == 6 else np.empty(0)
        sc_mod.outcome(
            row,
            self.op,
            np.ascontiguousarray(self.force[row]),
            np.ascontiguousarray(self.rel[row]),
            self.rel0[row],
            np.ascontiguousarray(self.vel[row]),
            cast(core.ControllerState, self.cs).mode[row],  # init_rows set it (every constructor runs it)
            np.ascontiguousarray(body),
            self.z0[row],
            float(self.speed[row]),
            float(self.obs_target[row]),
            diag,
            bool(self.stop[row]),
            self.sums,
            periods,
            self.obs,
            self.reward,
            self.done,
        )

    def view_row(self, row: int, tables, foot_x: np.ndarray, here: np.ndarray) -> None:
        """Robot ``row``'s privileged view: the terrain ``ahead`` of each foot, relative to the terrain under it
        (what the batch kernels compute after a step)."""
        tmp = np.empty(3)
        for j in range(self.n):
            for q, d in enumerate(self.ahead):
                sample(tables, j, float(foot_x[j]) + d, tmp)
                self.view[row, j, q] = tmp[0] - here[j]

    def diagnostic_buffer(self) -> np.ndarray:
        return self.out[4]

    def clip(self, actions: np.ndarray) -> None:
        """The policy's actions ``(B, n)`` into the controller's external output, clipped to the action box
        (a NaN stays NaN: the safety layer's to handle; maximum and minimum, about half np.clip's cost)."""
        np.maximum(np.asarray(actions).reshape(self.ext.shape), self.low, out=self.ext)
        np.minimum(self.ext, self.high, out=self.ext)

    # -- what the environments read -----------------------------------------------------------------------------
    @property
    def stop(self) -> np.ndarray:
        # the state: init_rows set it (every engine's constructor runs it)
        return (cast(core.ControllerState, self.cs).mode == core.STOP).any(1)

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        return core.named_diagnostics(self.diagnostic_buffer(), (self.B, self.n))

    def set_targets(self, periods: int = 0) -> None:
        """F^d(t) of each robot [N] now, and ``periods`` control periods on: the nominal target, and the
        scenario's target steps where it has them (``Resolved.target``, robot by robot: few have any)."""
        if not len(self.stepped):  # no robot's target moves: init_rows set them once
            return
        for b in self.stepped:
            resolved, t = self.builts[b].resolved, float(self.time[b])
            self.target[b] = resolved.target(t)
            self.obs_target[b] = resolved.target(t + periods * self.period)

    def info(self, row: int | None = None) -> dict[str, Any]:
        """The environments' ``info``: arrays over the robots, or robot ``row``'s values."""
        s = cast(core.ControllerState, self.cs)  # init_rows set it (every engine's constructor runs it)
        values = {
            "time": self.time,
            "modes": s.mode,
            "guard_trips": s.guard_trips,
            "non_finite_commands": s.non_finite_commands,
            "mode_changes": s.n_events,
            "rejected_samples": s.rejected_samples,
        }
        if row is None:
            return {k: v.copy() for k, v in values.items()}
        return {k: v[row].copy() if k in _ROW_ARRAYS else v[row].item() for k, v in values.items()}

    # -- recording one robot's episode as a run -------------------------------------------------------------------
    def start_log(self) -> None:
        self.log = {name: [] for name in ("time", *SIGNALS, "body_height", "pitch", "roll")}

    def log_period(self) -> None:
        """Row k of a run from the buffers of the period just computed (robot 0)."""
        # the log: start_log made it (the engines call this only while self.log is not None)
        log, m, (v, x, *_) = cast("dict[str, list]", self.log), self.m, self.out
        log["time"].append(float(m.time[0]))
        log["F_e"].append(self.true_force())
        log["F_sensor"].append(m.force[0].copy())
        log["F_d"].append(np.full(self.n, self.target[0]))
        for name, value in self.diagnostics.items():
            log[name].append(value[0].copy())
        log["cmd_velocity"].append(v[0].copy())
        log["cmd_position"].append(x[0].copy())
        for i, name in enumerate(("foot_height", "terrain_height", "foot_x")):
            log[name].append(self.sig[0, i].copy())
        for name, value in zip(("body_height", "pitch", "roll"), self.true_body()):
            log[name].append(float(value))

    def true_force(self) -> np.ndarray:
        """Robot 0's true contact forces at the period's start [N] (what the controller saw, without faults)."""
        return self.m.force[0].copy()

    def true_body(self) -> np.ndarray:
        """Robot 0's true body height [m], pitch and roll [rad] at the period's start (a run's body log)."""
        return self.m.body[0, :3].copy()

    def result(self, plant: Any, faults_injected: int = 0) -> Result:
        """The logged episode of robot 0 as a run's trajectory."""
        log = cast("dict[str, list]", self.log)  # start_log made it (a recorded episode: EnvConfig.record)
        signals = {name: np.array(log[name]) for name in SIGNALS}
        body = {name: np.array(log[name]) for name in ("body_height", "pitch", "roll")} if self.n == 6 else {}
        robot = core.CompiledController(self.params, (self.n,), self.leg_names)  # its counters, on robot 0's rows
        robot.state = _shard(self.cs, 0, 1)
        return Result(
            time=np.array(log["time"]),
            leg_names=self.leg_names,
            signals=signals,
            counters=run_counters(robot, plant, faults_injected),
            body=body,
        )


class ReducedBatch(_Batch):
    """B reduced robots of one kind (six legs or one), stepped in one compiled call (module docstring)."""

    def __init__(self, builts: list[Built], layout: Layout, threads: int = 1):
        super().__init__(builts, layout)
        self.six = self.n == 6
        B = self.B
        if self.six:
            self.sc, self.legs = np.zeros((B, 10)), np.zeros((B, 5, 6))
            self.hp = np.zeros((B, 11))
            self.stuck, self.no_contact = np.zeros((B, 6), bool), np.zeros((B, 6), bool)
            self.vlimit = np.full((B, 6), np.inf)
            self.px, self.py = builts[0].plant.px.copy(), builts[0].plant.py.copy()
        else:
            self.sc, self.lp = np.zeros((B, 9)), np.zeros((B, 12))
        self.tables: list = [None] * B
        self.threads = max(1, min(int(threads), B))
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._shards: list[list] = []
        self._cuts = np.linspace(0, B, self.threads + 1).astype(int)
        # each thread its own diagnostics, contiguous (a slice of the batch's would compile anew), kept across
        # restarts
        self._diag = [
            np.zeros((len(core.DIAGNOSTICS), hi - lo, self.n)) for lo, hi in zip(self._cuts[:-1], self._cuts[1:])
        ]
        self.reset_rows(np.arange(B), builts)

    def reset_rows(self, rows, builts: list[Built]) -> None:
        """Start ``rows`` afresh on the given simulations (their plants reset, their controllers initialised)."""
        rows = np.asarray(rows, int)
        measurements = []
        for row, built in zip(rows, builts):
            self.check_params(built)
            plant = built.plant
            meas = plant.reset()
            self.builts[row] = built
            if self.six:
                self.sc[row], self.legs[row], self.hp[row] = plant.sc, plant.legs, plant.hp
                if not np.array_equal(plant.px, self.px) or not np.array_equal(plant.py, self.py):
                    raise ConfigError("randomize: plant.spacing must be one for every robot of a batch")
                f = plant.faults
                self.stuck[row], self.no_contact[row] = f.stuck, f.no_contact
                self.vlimit[row] = np.asarray(f.velocity_limit, float)
                plant.sc, plant.legs = self.sc[row], self.legs[row]  # the plant reads the batch's rows
            else:
                self.sc[row], self.lp[row] = plant.sc, plant.lp
                plant.sc = self.sc[row]
            self.tables[row] = plant.tt
            measurements.append(meas)
        self._pack_terrain()
        self.init_rows(rows, measurements)
        self._shards = self._make_shards()

    def _pack_terrain(self) -> None:
        tf = [t.f for t in self.tables]
        ti = [t.i for t in self.tables]
        self.tf, self.ti = np.concatenate(tf), np.concatenate(ti)
        self.toff = np.concatenate([[0], np.cumsum([len(a) for a in tf])]).astype(np.int64)
        self.ioff = np.concatenate([[0], np.cumsum([len(a) for a in ti])]).astype(np.int64)

    def _make_shards(self) -> list[list]:
        """The kernel's arguments for each thread's rows (views of the batch's arrays)."""
        out = []
        for lo, hi, diag in zip(self._cuts[:-1], self._cuts[1:], self._diag):
            rows = slice(lo, hi)
            cs = _shard(self.cs, lo, hi)
            m = core.MeasurementArrays(*(a[rows] for a in self.m))
            o = (*(a[rows] for a in self.out[:4]), diag)
            # the state: init_rows set it just before (reset_rows)
            work = core.scratch(self.n, cast(core.ControllerState, self.cs).pred_w.shape[2]) if lo else self.work
            toff, ioff = self.toff[lo : hi + 1], self.ioff[lo : hi + 1]
            common = (self.packed.f, self.packed.i, cs, self.sc[rows])
            tail = (
                work,
                self.sig[rows],
                self.sums[rows],
                self.op,
                1,
                self.rel0[rows],
                self.z0[rows],
                self.obs_target[rows],
                self.obs[rows],
                self.reward[rows],
                self.done[rows],
                self.ahead,
                self.view[rows],
            )
            if self.six:
                args = common + (
                    self.legs[rows],
                    self.hp[rows],
                    self.px,
                    self.py,
                    self.tf,
                    self.ti,
                    toff,
                    ioff,
                    self.target[rows],
                    self.ext[rows],
                    self.level,
                    self.period,
                    1,
                    self.stuck[rows],
                    self.vlimit[rows],
                    self.no_contact[rows],
                    *m,
                    *o,
                    *tail,
                )
            else:
                args = common + (
                    self.lp[rows],
                    self.tf,
                    self.ti,
                    toff,
                    ioff,
                    self.target[rows],
                    self.ext[rows],
                    self.level,
                    self.period,
                    1,
                    *m,
                    *o,
                    *tail,
                )
            out.append(list(args))
        kernel = sc_mod.hex_batch if self.six else sc_mod.leg_batch
        # entry_point only iterates its arguments: a list does (its annotation in kernels.py says tuple)
        self._kernel = entry_point(kernel, cast(tuple, out[0]))
        return out

    # the kernels' argument positions: the periods to run, the diagnostics, the reward's periods
    _PERIODS = {True: 16, False: 13}
    _REWARD_PERIODS = {True: 36, False: 30}

    def step(self, actions: np.ndarray, periods: int) -> None:
        """``periods`` control periods with the policy's per-leg ``actions`` (B, n); then ``obs``, ``reward``
        and ``done`` hold the step's outcome."""
        self.clip(actions)
        self.sums.fill(0.0)
        if self.log is None and (periods == 1 or not len(self.stepped)):
            self.set_targets(periods)
            self._run(periods, periods)
            return
        # one period a call: a recorded episode logs each, and a target step lands in its own period
        for _ in range(periods):
            self.set_targets(1)
            self._run(1, periods)
            if self.log is not None:
                self.log_period()

    def diagnostic_buffer(self) -> np.ndarray:
        """The controller's diagnostics ``(len(DIAGNOSTICS), B, n)``, joined from the threads' own buffers (a copy)."""
        return np.concatenate(self._diag, 1)

    def look_ahead(self, row: int) -> None:
        """Robot ``row``'s privileged view: the terrain ``ahead`` [m] of each hub, relative to the terrain under it
        (six legs: the heights the plant sampled last; one leg: sampled now at the body's x)."""
        if self.six:
            self.view_row(row, self.tables[row], self.sc[row, sc_mod.H_XB] + self.px, self.legs[row, 3])
            return
        tmp = np.empty(3)
        x = self.sc[row, sc_mod.L_XB]
        sample(self.tables[row], 0, x, tmp)
        self.view_row(row, self.tables[row], np.array([x]), np.array([tmp[0]]))

    def _run(self, periods: int, reward_periods: int) -> None:
        k, r = self._PERIODS[self.six], self._REWARD_PERIODS[self.six]
        for args in self._shards:  # the shards' argument lists, the two counts set in place
            args[k], args[r] = periods, reward_periods
        if self._pool is None:
            self._kernel(*self._shards[0])
        else:
            for fut in [self._pool.submit(self._kernel, *a) for a in self._shards]:
                fut.result()

    def close(self) -> None:
        """Shut the thread pool down, if there is one."""
        if self._pool is not None:
            self._pool.shutdown()

    # -- the plants' state (what they measure now) ----------------------------------------------------------------
    @property
    def time(self) -> np.ndarray:
        """Each robot's plant time [s], ``(B,)``."""
        return self.sc[:, sc_mod.H_T if self.six else sc_mod.L_T]

    @property
    def speed(self) -> np.ndarray:
        """Each robot's forward speed [m/s], ``(B,)``."""
        return self.sc[:, sc_mod.H_SPEED if self.six else sc_mod.L_SPEED]

    @property
    def force(self) -> np.ndarray:
        """Contact forces F^e [N], ``(B, n)``."""
        return self.legs[:, 2] if self.six else self.sc[:, sc_mod.L_F : sc_mod.L_F + 1]

    @property
    def rel(self) -> np.ndarray:
        """Foot heights [m], ``(B, n)``: six legs u − r relative to the hip plane, one leg the foot's world height."""
        return (
            self.legs[:, 0] - self.hp[:, sc_mod.HP_R : sc_mod.HP_R + 1]
            if self.six
            else self.sc[:, sc_mod.L_Z : sc_mod.L_Z + 1]
        )

    @property
    def vel(self) -> np.ndarray:
        """Foot velocities [m/s], ``(B, n)``."""
        return self.legs[:, 1] if self.six else self.sc[:, sc_mod.L_ZD : sc_mod.L_ZD + 1]

    @property
    def body(self) -> np.ndarray:
        """Body state ``(B, 5)`` (six legs): height z [m], pitch β and roll α [rad], pitch and roll rates [rad/s]."""
        s = self.sc
        return s[:, [sc_mod.H_Z, sc_mod.H_PITCH, sc_mod.H_ROLL, sc_mod.H_PR, sc_mod.H_RR]]


class PlantLoop(_Batch):
    """One robot on a plant object (MuJoCo, or a reduced plant with faults): the plant steps in Python, the
    controller's compiled step once a period with the policy's output, as `vtfic.sim.runner.simulate`
    runs a scenario."""

    def __init__(self, built: Built, layout: Layout):
        super().__init__([built], layout)
        self._step: Callable[..., Any] | None = None
        self.reset_rows(np.array([0]), [built])

    def reset_rows(self, rows, builts: list[Built]) -> None:
        """Start the robot afresh on ``builts[0]`` (``rows`` is ignored: the loop has one robot): its plant reset,
        its fault injector taken, its terrain tables built for the privileged view, its controller initialised from
        the first measurement."""
        built = builts[0]
        self.check_params(built)
        self.builts[0] = built
        self.plant = built.plant
        self.faults = built.faults
        self.meas = self.plant.reset()
        self.tables = _terrain_of(self.plant) if len(self.ahead) else None
        self.init_rows(np.array([0]), [self.meas])

    def step(self, actions: np.ndarray, periods: int) -> None:
        """``periods`` control periods with the policy's per-leg ``actions``: each period the fault injector (if any)
        sets the plant's faults and alters what the controller sees, the controller's compiled step gives the command
        and the plant steps (over the injector's period where it changes it).  The reward's terms are the true
        measurement's; then ``obs``, ``reward`` and ``done`` hold the step's outcome."""
        self.clip(actions)
        self.sums.fill(0.0)
        v, x, a, stop, diag = self.out
        for _ in range(periods):
            self.set_targets()
            t = float(self.meas.time)
            seen = self.meas
            if self.faults is not None:
                self.faults.apply_plant(t, self.plant)
                seen = self.faults.measure(self.meas)
            has_body = core.load_measurement(seen, self.m)
            sig = self.plant.signals()
            self.sig[0] = np.array([sig["foot_height"], sig["terrain_height"], sig["foot_x"]])
            args = (
                self.packed.f,
                self.packed.i,
                self.cs,
                *self.m,
                self.target,
                has_body,
                v,
                x,
                a,
                stop,
                diag,
                self.work,
                self.ext,
                (self.level, 0),
                None,
            )
            if self._step is None:
                self._step = entry_point(core.step_with, args)
            self._step(*args)
            true = self.meas  # the reward's terms are the robot's, not what a faulty sensor shows
            sc_mod.step_sums(
                self.sums,
                0,
                np.asarray(true.force, float),
                self.target[0],
                v[0],
                float(true.pitch or 0.0),
                float(true.roll or 0.0),
                self.op,
            )
            if self.log is not None:
                self.log_period()
            cmd = Command(
                velocity=v.reshape(self.n).copy(),
                position=x.reshape(self.n).copy(),
                acceleration=a.reshape(self.n).copy(),
                stop=bool(stop.any()),
            )
            period = self.period if self.faults is None else self.faults.period_for(t)
            self.meas = self.plant.step(cmd, period)
        if len(self.ahead):
            self.look_ahead(0)
        self.set_targets()  # the observation's F^d: now's
        self.outcome(0, periods, diag)

    def true_force(self) -> np.ndarray:
        """The plant's contact forces now [N], ``(n,)`` (before any sensor fault)."""
        return np.asarray(self.meas.force, float).copy()

    def true_body(self) -> np.ndarray:
        """The plant's body height [m], pitch and roll [rad] now, from its ``signals()`` (0 where it has none: the
        single leg)."""
        sig = self.plant.signals()
        return np.array([sig.get(k, 0.0) for k in ("body_height", "pitch", "roll")], float)

    def look_ahead(self, row: int) -> None:
        """Robot ``row``'s privileged view from the plant's signals: the terrain ``ahead`` [m] of each foot x,
        relative to the terrain under it."""
        sig = self.plant.signals()
        self.view_row(
            row,
            self.tables,
            np.asarray(sig["foot_x"], float).reshape(-1),
            np.asarray(sig["terrain_height"], float).reshape(-1),
        )

    def close(self) -> None:
        """Close the plant (its end-of-run checks and outputs, e.g. a MuJoCo video)."""
        self.plant.close()

    @property
    def time(self) -> np.ndarray:
        """The plant's time [s], ``(1,)``."""
        return np.array([float(self.meas.time)])

    @property
    def speed(self) -> np.ndarray:
        """The measured forward speed [m/s], ``(1,)``."""
        return np.array([float(np.asarray(self.meas.speed).reshape(-1)[0])])

    @property
    def force(self) -> np.ndarray:
        """The plant's contact forces [N], ``(1, n)`` (before any sensor fault)."""
        return np.asarray(self.meas.force, float).reshape(1, self.n)

    @property
    def rel(self) -> np.ndarray:
        """The plant's foot heights [m], ``(1, n)`` (relative to the hip plane; the single leg: world)."""
        return np.asarray(self.meas.foot_height, float).reshape(1, self.n)

    @property
    def vel(self) -> np.ndarray:
        """The plant's foot velocities [m/s], ``(1, n)``."""
        return np.asarray(self.meas.foot_velocity, float).reshape(1, self.n)

    @property
    def body(self) -> np.ndarray:
        """The plant's body state ``(1, 5)``: height [m], pitch and roll [rad], pitch and roll rates [rad/s] (0 where
        not measured)."""
        m = self.meas
        vals = [m.body_height, m.pitch, m.roll, m.pitch_rate, m.roll_rate]
        return np.array([[0.0 if v is None else float(v) for v in vals]])


def _terrain_of(plant: Any):
    """A plant's terrain as compiled tables (the privileged view's), as the reduced compiled plants pack theirs:
    the six legs' tracks with the legs' road formula, the single leg's one track with ``np.interp``'s."""
    if getattr(plant, "tt", None) is not None:
        return plant.tt
    terrain = plant.terrain
    if isinstance(terrain, TrackProfile):  # the single leg's reference plant
        return terrain_tables(terrain.terrain, np.array([terrain.y]), ROAD_INTERP)
    return terrain_tables(terrain, np.asarray(plant.py, float), ROAD_SAMPLER)


def engine_for(builts: list[Built], layout: Layout) -> ReducedBatch | PlantLoop:
    """The engine of a batch: compiled reduced robots where every robot's run would be one compiled loop
    (reduced, fault-free, numba: ``Built.compiled_loop``), else one robot's plant loop."""
    if all(b.compiled_loop for b in builts):
        return ReducedBatch(builts, layout)
    if len(builts) != 1:
        raise ConfigError(
            "a vector environment runs reduced, fault-free robots on the numba backend; use "
            "gymnasium.vector.SyncVectorEnv for MuJoCo or faults"
        )
    return PlantLoop(builts[0], layout)


__all__ = ["PlantLoop", "ReducedBatch", "engine_for"]
