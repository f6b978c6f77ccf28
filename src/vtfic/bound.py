"""``vtfic bound``, the MuJoCo bound: the lowest foot-force deviation found by a clairvoyant optimiser that uses
MuJoCo itself as its model (docs/bound.md).

**What it optimises.**  The six legs' foot velocity commands Ẋ^c [m/s], one per leg and control period, over
the whole run.  They pass through the same chain as any controller's: the output guard's velocity and
acceleration limits (here a projection, so the guard never trips on them), the plant's first-order lag,
the depth range and the level-plate inverse kinematics to the 36 servo set-points (`MujocoPlant.step`, whose
kernel `vtfic.mujoco.compiled.drive` the rollouts share).  A period's cost is the legs' squared
force errors F^e − F^d (eq. 23's, F^e the wheel's contact force along the body's z axis as the plant measures
it), each leg weighted by ``objective``, plus ``attitude_weight`` × (pitch² + roll²); a window also pays its
end state as if held ``terminal_ms``, and a candidate beyond ``attitude_limit`` is taken only if all are.

**How: receding-horizon predictive sampling** (a sampling-based MPC in the manner of Howell et al. 2022,
"Predictive Sampling: Real-time Behaviour Synthesis with MuJoCo"). Every ``replan_ms`` the optimiser is at the
exact MuJoCo state (its full physics state and the chain's own) and searches the commands of the next
``horizon_ms``. It starts from the better of two incumbents: the plan so far (at first the commands of
``warm_start``'s run on the same scenario) and ``warm_start`` itself run closed-loop from the state now (the
controller follows the committed run: `Follower`). Then ``iterations`` rounds of ``samples`` candidates, each
the incumbent plus a perturbation drawn at knots every ``knot_ms`` and interpolated linearly, and one candidate
mixing each leg's best perturbation, are rolled out with ``mujoco.rollout`` on every core; the best so far
stays the incumbent, the perturbation shrinking by ``shrink``. The first ``replan_ms`` of the plan are then
committed through the plant itself. It searches the whole run ``passes`` times, each pass from the last one's
commands, with the legs' weights renewed from its dev_f; ``bound.json`` lists every pass's figures, so it
shows how far the search was from converging. It is clairvoyant: it knows the terrain and the state exactly,
and it sees ``horizon_ms`` ahead.

**Best found, not optimal.**  It is a bound in the sense of the best any controller is known to reach
under these limits, not a proven minimum.  The warm start's run is one of the runs tried: where the search
ends above it by the objective, the bound is that run (``improved: false``).  If a deployable controller
ever beats the bound, the optimiser has not converged there: raise ``samples``, ``iterations``, ``passes``
or ``horizon_ms`` and rerun.

**Checked twice.**  The committed commands are saved (``commands.npy``) and replayed through the ordinary
runner by the `replay` controller, so the bound's figures come from the same metrics code as every
other run; the replay must reproduce the optimiser's own cost (``replay_match``: the relative difference,
0 when MuJoCo is deterministic here), and the guard must never trip.

**The stored bounds.**  `STANDARD` names the terrains of the leaderboard that the package stores a bound of,
in ``vtfic/mujoco/bounds.json`` (``vtfic bound --standard``'s ``bounds.json``, committed).  Each entry carries
the fingerprint of its scenario; the leaderboard uses an entry only while the scenario still has that
fingerprint, and names the stale ones.

**Restarts.**  ``progress.npz`` holds the plan and the periods committed, written atomically after each
``checkpoint_s`` of work; a rerun with the same scenario and settings replays the committed commands to
the same state (MuJoCo is deterministic) and goes on from there.  A changed scenario or setting starts
afresh, and so does other code (`progress_key` holds `vtfic.sim.results.code_sha256`): the committed cost
and the passes' history of two versions are never summed into one bound.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import io
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

from .interfaces import Command
from .io import write_atomic, write_json
from .runs import write_run_dir
from .sim.api import run_scenario
from .sim.results import code_sha256
from .sim.scenario import build, load_scenario
from .validation import ConfigError, Params, field


class BoundSettings(Params):
    """The optimiser's settings (module docstring).  On 2 cores a pass takes about 80 ms per control period of the
    run (100 s for the single slope at 2 m/s)."""

    warm_start: str = field("recommended", doc="the preset whose commands start the search")
    horizon_ms: float = field(120.0, unit="ms", gt=0, le=2000, doc="how far each window's search looks ahead")
    knot_ms: float = field(20.0, unit="ms", gt=0, le=500, doc="spacing of a perturbation's knots")
    replan_ms: float = field(10.0, unit="ms", gt=0, le=500, doc="commands committed per window")
    samples: int = field(48, unit="rollouts", ge=2, le=100000, doc="candidates per round, the incumbent included")
    iterations: int = field(3, unit="rounds", ge=1, le=100, doc="rounds of sampling per window")
    sigma: float = field(0.02, unit="m/s", gt=0, le=1, doc="first round's perturbation std at a knot")
    shrink: float = field(0.5, unit="-", gt=0, le=1, doc="factor on sigma from one round to the next")
    seed: int = field(0, unit="-", ge=0, doc="the perturbations' random stream")
    objective: Literal["dev_f_mean", "squares", "RM"] = field(
        "dev_f_mean",
        doc="dev_f_mean: the leaderboard's mean over the legs of each leg's dev_f (each leg's squares weighted by "
        "1/its warm start's dev_f, the sum of roots made locally a sum of squares); squares: Σ over the legs of "
        "the squares; RM: the reference leg's alone",
    )
    attitude_weight: float = field(
        400.0,
        unit="N²/deg²",
        ge=0,
        le=1e9,
        doc="a period's cost of the body's pitch² + roll² beside the legs' force errors (weights of mean 1): "
        "the horizon is too short to see the body's slow drift, so its stage cost must",
    )
    attitude_limit: float = field(
        5.0, unit="deg", gt=0, le=45, doc="a candidate beyond this |pitch| or |roll| is taken only if all are"
    )
    terminal_ms: float = field(
        300.0,
        unit="ms",
        ge=0,
        le=10000,
        doc="each window's end state (its last tenth's mean cost) is charged as if held this long: what the "
        "horizon cannot see of a leg left too long or the body left tilted",
    )
    passes: int = field(2, unit="passes", ge=1, le=20, doc="searches of the whole run, each from the last's commands")
    checkpoint_s: float = field(10.0, unit="s", gt=0, doc="wall time between progress files")


def fingerprint(scenario_json: dict, settings: BoundSettings) -> str:
    """A hash of the scenario and the settings that shape the search (``bound.json``'s ``fingerprint``; with the
    code, what a progress file belongs to: `progress_key`).  ``passes`` and ``checkpoint_s`` are left out, so
    that a finished search can be given more passes and go on."""
    search = settings.model_dump(mode="json", exclude={"passes", "checkpoint_s"})
    blob = json.dumps({"scenario": scenario_json, "settings": search}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def progress_key(scenario_json: dict, settings: BoundSettings) -> str:
    """What a progress file belongs to: the search's `fingerprint` and the code's `code_sha256` (a restart by
    other code starts afresh)."""
    return f"{fingerprint(scenario_json, settings)}:{code_sha256()}"


#: the bounds the package stores (`STORE`), which the leaderboard reads on MuJoCo: each a leaderboard terrain's
#: label (`vtfic.leaderboard.families`, the fast set's), its scenario and its ``--set`` keys
STANDARD = (
    ("single slope 1 m/s", "single-slope", ("speed=1.0",)),
    ("single slope 2 m/s", "single-slope", ("speed=2.0",)),
    ("muddy road", "muddy-road", ()),
    ("ISO 8608 class C seed 1.0", "iso8608-road", ("terrain.road_class=C", "seed=1", "run.x_end=3.0")),
)
STORE = Path(__file__).parent / "mujoco" / "bounds.json"


def scenario_fingerprint(scenario_json: dict) -> str:
    """A hash of a scenario's JSON without its controller (its period and F^d stay), name and description: what a
    stored bound belongs to."""
    sc = {k: v for k, v in scenario_json.items() if k not in ("name", "description")}
    sc["control"] = {k: v for k, v in sc["control"].items() if k not in ("preset", "options")}
    return hashlib.sha256(json.dumps(sc, sort_keys=True).encode()).hexdigest()[:16]


def stored() -> dict:
    """The stored bounds ({terrain label → `vtfic.mujoco.bound.optimise`'s summary, with its ``sets``}); empty
    when none are stored."""
    return json.loads(STORE.read_text()) if STORE.is_file() else {}


def current(labels) -> tuple[dict, list[str]]:
    """The stored bounds of the terrains ``labels`` that still belong to their scenario, and the labels whose
    stored bound is stale (its scenario has changed since)."""
    fresh, stale = {}, []
    for label, res in stored().items():
        if label not in labels:
            continue
        sc = load_scenario(res["scenario"], res["sets"]).with_plant("mujoco")
        if scenario_fingerprint(sc.model_dump(mode="json")) == res["scenario_fingerprint"]:
            fresh[label] = res
        else:
            stale.append(label)
    return fresh, stale


def single_slope_rm(speeds) -> dict[float, tuple[float, float]]:
    """The current stored bounds' RM dev_f on the single slope's upslope and downslope [N], per speed [m/s] of
    ``speeds`` that has one."""
    fresh, _ = current({f"single slope {v:g} m/s" for v in speeds})
    out = {}
    for v in speeds:
        if (found := fresh.get(f"single slope {v:g} m/s")) is not None:
            rm = found["bound"]["dev_f_RM_N"]
            out[v] = (rm["upslope"], rm["downslope"])
    return out


@dataclass
class Progress:
    """Where an optimisation stands: its pass, the plan (periods, 6) [m/s], the periods committed in this pass,
    their cost and the legs' weights in it."""

    pass_index: int
    commands: np.ndarray
    committed: int
    cost: float  # [N²·weight] the committed periods' weighted cost, summed
    weights: np.ndarray  # (6,) this pass's objective weights
    wall_s: float  # [s] the optimisation's wall time so far, every pass and earlier runs included
    history: list  # each finished pass's figures (`_figures` of its replay), with its wall time

    def save(self, path: Path, key: str) -> None:
        """Written atomically (numpy's .npz in memory, then `write_atomic`)."""
        fields: dict[str, Any] = {k: np.asarray(v) for k, v in dataclasses.asdict(self).items() if k != "history"}
        fields["history"] = np.asarray(json.dumps(self.history))
        buf = io.BytesIO()
        np.savez(buf, key=np.asarray(key), **fields)
        write_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: Path, key: str) -> Progress | None:
        """The progress at ``path`` if it belongs to ``key``, else None."""
        if not path.is_file():
            return None
        with np.load(path, allow_pickle=False) as f:
            if str(f["key"]) != key:
                return None
            return cls(
                int(f["pass_index"]),
                f["commands"].copy(),
                int(f["committed"]),
                float(f["cost"]),
                f["weights"].copy(),
                float(f["wall_s"]),
                json.loads(str(f["history"])),
            )


def optimise(
    scenario,
    settings: BoundSettings,
    out: Path,
    threads: int | None = None,
    progress: Callable[[float], None] | None = None,
) -> dict:
    """Find the bound of ``scenario`` (a `Scenario`, run on MuJoCo) into ``out``: ``commands.npy``, the replayed
    run in ``out/run`` and ``bound.json``, whose dict it returns (module docstring).  Resumes from
    ``out/progress.npz``."""
    from .mujoco.bound import Chain, Rollouts, Search  # noqa: PLC0415  # the mujoco extra

    sc = scenario.with_plant("mujoco")
    sc_json = sc.model_dump(mode="json")
    if sc.plant.mujoco.servo.kind != "pd":
        raise ConfigError(f"plant.mujoco.servo.kind = {sc.plant.mujoco.servo.kind!r}: the bound needs 'pd'")
    if sc.faults:
        raise ConfigError("faults: the bound is of the fault-free robot; remove the scenario's faults")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    key = progress_key(sc_json, settings)
    threads = threads or os.cpu_count() or 1
    t_start = time.perf_counter()
    warm = run_scenario(sc.replace(control={"preset": settings.warm_start}))
    if warm.result.failure is not None:
        raise ConfigError(f"bound warm_start = {settings.warm_start!r}: its run failed ({warm.result.failure})")
    built = build(sc.replace(control={"preset": settings.warm_start}))
    plant, r = built.plant, built.resolved
    period = r.params.period
    chain = Chain(plant, r.params.impedance.velocity_limit, r.params.safety.acceleration_limit * period, period)
    horizon, knot, replan = (
        max(1, int(round(ms * 1e-3 / period))) for ms in (settings.horizon_ms, settings.knot_ms, settings.replan_ms)
    )
    search = Search(
        plant,
        chain,
        Rollouts(plant, r.params.target_force, threads),
        r.params.target_force,
        horizon,
        knot,
        settings.samples,
        settings.iterations,
        settings.sigma,
        settings.shrink,
        settings.seed,
        settings.attitude_weight,
        settings.attitude_limit,
        settings.terminal_ms * 1e-3 / period,
    )
    commands = out / "commands.npy"

    def replay(u: np.ndarray):
        write_atomic(commands, _npy(u))
        # the envelope is the controllers' safety, not a limit of the actuators: it would hand a leg to IC
        # where the attitude it projects 0.2 s ahead nears 5°, and the replay would not be the optimiser's
        options = {"commands": str(commands), "envelope": {"enabled": False}}
        return run_scenario(sc.replace(control={"preset": "replay", "options": options}))

    state = Progress.load(out / "progress.npz", key) or Progress(
        0,
        warm.result.signals["cmd_velocity"].copy(),
        0,
        0.0,
        objective_weights(settings.objective, warm, plant.leg_names),
        0.0,
        [],
    )
    steps = len(warm.result.time) - 1  # commands that move the plant: the last row's is never applied
    t_resume = time.perf_counter() - state.wall_s
    follower = Follower(plant, built.controller, r.params.target_force, period)
    search.proposal, search.observe = follower.proposal, follower.observe
    while True:
        follower.reset()
        search.commit(state.commands, 0, state.committed, state.weights)  # back where it stood (deterministic)
        last_save = time.perf_counter()
        while state.committed < steps:
            t0 = state.committed
            plan = search.window(state.commands, t0, steps, state.weights)
            state.commands[t0 : t0 + len(plan)] = plan
            stop = min(t0 + replan, steps)
            state.cost += search.commit(state.commands, t0, stop, state.weights)
            state.committed = stop
            state.wall_s = time.perf_counter() - t_resume
            if progress is not None:
                progress((state.pass_index + stop / steps) / settings.passes)
            if time.perf_counter() - last_save > settings.checkpoint_s or stop >= steps:
                state.save(out / "progress.npz", key)
                last_save = time.perf_counter()
        if state.pass_index + 1 >= settings.passes:
            break
        done = replay(state.commands)  # the next pass starts from this one's commands, weighted by its dev_f
        state = Progress(
            state.pass_index + 1,
            state.commands,
            0,
            0.0,
            objective_weights(settings.objective, done, plant.leg_names),
            state.wall_s,
            [*state.history, _figures(done) | {"wall_s": state.wall_s}],
        )
        state.save(out / "progress.npz", key)
    result = replay(state.commands)
    replay_cost = _cost(result, r.params.target_force, state.weights, settings.attitude_weight)
    # the best found is the best run tried: the warm start is one, so where the search ends above it (it has
    # not converged), the bound is the warm start's run, and says so
    warm_cost = _cost(warm, r.params.target_force, state.weights, settings.attitude_weight)
    improved = replay_cost < warm_cost
    best = result if improved else warm
    write_run_dir(best, out / "run")
    summary = {
        "scenario": sc.name,
        "speed": sc.speed,
        "fingerprint": fingerprint(sc_json, settings),
        "scenario_fingerprint": scenario_fingerprint(sc_json),
        "settings": settings.model_dump(mode="json"),
        "threads": threads,
        "wall_s": state.wall_s,
        "total_wall_s": time.perf_counter() - t_start,
        "cost": state.cost,
        "replay_cost": replay_cost,
        "replay_match": abs(replay_cost - state.cost) / max(state.cost, 1e-12),
        "guard_trips": sum(result.result.counters["guard_trips"].values()),
        "warm_start_cost": warm_cost,
        "improved": improved,
        "warm_start": _figures(warm),
        "bound": _figures(best),
        "search": _figures(result),
        "passes": [*state.history, _figures(result) | {"wall_s": state.wall_s}],
    }
    write_json(out / "bound.json", summary)
    return summary


@dataclass
class Follower:
    """The warm-start ``controller`` following the committed run on ``plant`` (it sees every measurement, its own
    commands discarded), and run closed-loop from there for a look-ahead that leaves no trace (`proposal`)."""

    plant: Any
    controller: Any
    target_force: float  # [N]
    period: float  # [s]
    last: np.ndarray | None = None  # its command for the period now [m/s]

    def reset(self) -> None:
        """The plant back to t = 0, the controller reset on its first measurement and stepped on it."""
        first = self.plant.reset()
        self.controller.reset(first)
        self.observe(first)

    def observe(self, measurement) -> None:
        """One committed period's measurement."""
        self.last = self.controller.step(measurement, self.target_force).velocity.copy()

    def proposal(self, periods: int) -> np.ndarray:
        """The controller's commands (periods, 6) [m/s] from now, closed-loop on the plant, which is put back."""
        snapshot, controller = self.plant.snapshot(), copy.deepcopy(self.controller)
        out = np.empty((periods, 6))
        out[0] = cast(np.ndarray, self.last)
        for k in range(1, periods):
            measurement = self.plant.step(Command.of_velocity(out[k - 1]), self.period)
            out[k] = controller.step(measurement, self.target_force).velocity
        self.plant.restore(snapshot)
        return out


def _cost(run, target_force: float, weights: np.ndarray, attitude_weight: float) -> float:
    """A run's cost as the search counts it (`vtfic.mujoco.bound.stage_cost`), over the periods after the first."""
    from .mujoco.bound import stage_cost  # noqa: PLC0415  # the mujoco extra

    angles = np.degrees(np.column_stack([run.result.body["pitch"][1:], run.result.body["roll"][1:]]))
    return stage_cost(run.result.signals["F_e"][1:], angles, target_force, weights, attitude_weight)


def objective_weights(objective: str, warm, legs: tuple[str, ...]) -> np.ndarray:
    """Each leg's weight on its Σ (F^e − F^d)² (`BoundSettings.objective`): dev_f_mean weights a leg by 1/its
    warm start's dev_f [1/N] (at least 1 N), the first-order form of the mean of the legs' roots."""
    if objective == "squares":
        weights = np.ones(len(legs))
    elif objective == "RM":
        weights = (np.asarray(legs) == "RM").astype(float)
    else:
        weights = 1.0 / np.maximum(np.array([warm.metrics.dev_f[leg]["all"] for leg in legs]), 1.0)
    return weights / weights.mean()  # of mean 1, so that the attitude's weight is on the scale of N²


def _npy(u: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, u, allow_pickle=False)
    return buf.getvalue()


def _figures(run) -> dict:
    """A run's figures the bound reports: RM's dev_f by phase, the six legs' mean, the peak attitude, lift-off."""
    m = run.metrics
    s = m.summary
    return {
        "dev_f_RM_N": dict(m.dev_f["RM"]),
        "dev_f_mean_N": s.dev_f_mean_N,
        "peak_attitude_deg": s.peak_attitude_deg,
        "liftoff_s": s.liftoff_s,
    }


def standard(
    out: Path,
    settings: BoundSettings,
    threads: int | None = None,
    progress: Callable[[str, float], None] | None = None,
) -> dict:
    """The `STANDARD` bounds into ``out/<n>/`` (each resumable) and ``out/bounds.json``: {label → summary}."""
    table = {}
    for i, (label, name, sets) in enumerate(STANDARD):
        sc = load_scenario(name, sets)

        def show(done: float, label: str = label) -> None:
            if progress is not None:
                progress(label, done)

        table[label] = optimise(sc, settings, Path(out) / str(i), threads, show) | {"sets": list(sets)}
    write_json(Path(out) / "bounds.json", table)
    return table
