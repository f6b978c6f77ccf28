"""MuJoCo experiments: servo bandwidth, real-time factor, the cross-check against the reduced plant."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from ..analysis.tables.mujoco import (
    Clip,
    ClipError,
    CrossCheck,
    CrossCheckCase,
    CrossCheckRun,
    LegModelRun,
    LoopClosure,
    MujocoBackend,
    RealtimeFactor,
    ServoError,
    ServoResponse,
)
from ..control import Command, VTFICController
from ..mujoco.params import MujocoParams
from ..parallel import parallel_map
from ..report import plots
from ..sim.api import run_many, run_scenario
from ..sim.mujoco_loop import run_mujoco
from ..sim.runner import simulate
from ..sim.scenario import build, scenario
from ..terrain.field import TrackTerrain

BANDWIDTH_FREQS = (2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0, 80.0, 120.0, 160.0, 200.0)  # [Hz]


def servo_response(
    legs: str = "tendon",
    servo: str = "pd",
    freqs=BANDWIDTH_FREQS,
    amplitude: float = 0.002,
    servo_options: dict | None = None,
) -> ServoResponse:
    """Gain and phase of the measured foot height (FK of the sensed cylinder lengths) against a
    sinusoidal foot reference of ``amplitude`` [m], all six legs at once, robot standing on flat
    ground (the legs loaded by the ground's spring-damper), at each frequency [Hz].

    Returns the gains, phases and the −3 dB bandwidth, interpolated (None if the gain stays above 1/√2).
    """
    from ..mujoco.plant import MujocoPlant

    # pydantic validates legs (a Literal) and builds ServoParams from the dict at run time; its __init__
    # signature, as mypy reads it, types each field as the model does
    params = MujocoParams(legs=legs, servo={"kind": servo, **(servo_options or {})})  # type: ignore[arg-type]
    gains, phases = [], []
    plant = MujocoPlant(TrackTerrain(), 0.0, params=params, bandwidth_hz=None)
    for f in freqs:
        m = plant.reset()  # a reset restores the whole state: each frequency starts from the same rest
        base = np.asarray(m.foot_height, float).copy()
        T = 1e-3
        cycles = max(3, int(math.ceil(0.3 * f)))
        n = int(round((cycles + 2) / f / T))
        t = np.arange(1, n + 1) * T
        ref = amplitude * np.sin(2 * math.pi * f * t)
        vel = np.diff(np.concatenate([[0.0], ref])) / T
        meas = np.empty(n)
        for k in range(n):
            m = plant.step(Command(np.full(6, vel[k]), base + ref[k], np.zeros(6)), T)
            meas[k] = float(np.mean(m.foot_height - base))
        keep = t >= 2.0 / f  # skip two periods of transient
        s, c = np.sin(2 * math.pi * f * t[keep]), np.cos(2 * math.pi * f * t[keep])
        y = meas[keep] - meas[keep].mean()
        a, b = 2 * np.mean(y * s), 2 * np.mean(y * c)
        gains.append(math.hypot(a, b) / amplitude)
        phases.append(math.degrees(math.atan2(b, a)))
    bw = None
    for k in range(1, len(freqs)):
        if gains[k] < 1 / math.sqrt(2) <= gains[k - 1]:
            g0, g1 = gains[k - 1], gains[k]
            bw = freqs[k - 1] + (g0 - 1 / math.sqrt(2)) / (g0 - g1) * (freqs[k] - freqs[k - 1])
            break
    return ServoResponse(freq_hz=list(freqs), gain=gains, phase_deg=phases, bandwidth_hz=bw)


def _servo_or_error(config: tuple) -> ServoResponse | ServoError:
    """servo_response(legs, servo, freqs), or the error of an unstable servo (reported, not hidden)."""
    legs, servo, freqs = config
    try:
        return servo_response(legs, servo, freqs)
    except Exception as exc:
        return ServoError(error=f"{type(exc).__name__}: {exc}")


def _loop_closure(value: dict | None) -> LoopClosure | None:
    """A run's ``loop_closure_m`` metric (absent on the reduced plant) as its table."""
    return None if value is None else LoopClosure.model_validate(value)


def cross_check(progress=None, workers: int | None = None) -> CrossCheck:
    """The same scenarios and controllers on the reduced hexapod (given MuJoCo's composite inertia) and on
    MuJoCo: flat ground and the single slope at 0.5 m/s, IC and VTFIC."""
    from ..mujoco import model as M

    probe = build(scenario("flat").with_plant("mujoco")).plant
    inertia = np.diag(M.composite_inertia(probe.model, probe.data))
    common = {"plant.inertia_roll": round(float(inertia[0]), 2), "plant.inertia_pitch": round(float(inertia[1]), 2)}
    cases = [
        (sc, pr, plant) for sc in ("flat", "single-slope") for pr in ("ic", "vtfic") for plant in ("hexapod", "mujoco")
    ]
    specs = [
        scenario(sc).replace(
            {
                "speed": 0.5,
                "control.preset": pr,
                "plant.kind": plant,
                **common,
                **({"run.x_end": 1.5} if sc == "flat" else {}),
            }
        )
        for sc, pr, plant in cases
    ]
    if progress:
        progress(f"MuJoCo cross-check: {len(specs)} runs")
    runs = run_many(specs, workers, progress)
    by_case: dict[str, dict[str, CrossCheckRun]] = {}
    for (sc, pr, plant), run in zip(cases, runs):
        m, r = run.metrics, run.result
        by_case.setdefault(f"{sc} {pr}", {})[plant] = CrossCheckRun(
            static_load_N=r.signals["F_e"][-300:].mean(0).tolist(),
            dev_f_RM=m.dev_f["RM"],
            max_abs_roll_deg=m.max_abs_roll_deg,
            max_abs_pitch_deg=m.max_abs_pitch_deg,
            dev_roll_deg=m.dev_roll_deg["all"],
            dev_pitch_deg=m.dev_pitch_deg["all"],
            loop_closure_m=_loop_closure(m.loop_closure_m),
        )
    out = CrossCheck(composite_inertia_kgm2=inertia.tolist(), cases={})
    for name, runs_of_case in by_case.items():
        h, j = runs_of_case["hexapod"], runs_of_case["mujoco"]
        out.cases[name] = CrossCheckCase(
            hexapod=h,
            mujoco=j,
            static_load_rel_diff=float(
                np.max(np.abs(np.subtract(j.static_load_N, h.static_load_N)) / np.asarray(h.static_load_N))
            ),
            # a ratio only where the reduced plant deviates at all (≥ 1 N; flat ground is exactly quiet there)
            dev_f_ratio={
                ph: mine / ref
                for ph, ref in h.dev_f_RM.items()
                if ref is not None and ref >= 1.0 and (mine := j.dev_f_RM[ph]) is not None
            },
        )
    return out


def leg_models(progress=None, workers: int | None = None) -> dict[str, LegModelRun]:
    """Closed-chain against tendon legs: single slope, VTFIC, 1 m/s — RM's dev_f, attitude, loop closure;
    leg model (``closed``, ``tendon``) → its run."""
    specs = [
        scenario("single-slope").replace({"plant.kind": "mujoco", "plant.mujoco.legs": legs})
        for legs in ("closed", "tendon")
    ]
    if progress:
        progress("MuJoCo leg models: 2 runs")
    out = {}
    for legs, run in zip(("closed", "tendon"), run_many(specs, workers, progress)):
        m = run.metrics
        out[legs] = LegModelRun(
            dev_f_RM=m.dev_f["RM"],
            max_abs_roll_deg=m.max_abs_roll_deg,
            max_abs_pitch_deg=m.max_abs_pitch_deg,
            loop_closure_m=_loop_closure(m.loop_closure_m),
        )
    return out


def realtime_factors(duration: float = 1.0, repeats: int = 3) -> dict:
    """Real-time factor (simulated / wall time) on the single slope at 1 m/s, per leg model: MuJoCo's step
    alone, the plant (MuJoCo + IK/FK/servo/sensors, zero command), the closed loop with IC and VTFIC as a
    fault-free run takes it (`vtfic.sim.mujoco_loop`, compiled), and with VTFIC through the runner's loop.

    Median over ``repeats``, the leg models interleaved within each repeat (the machine is shared and noisy).
    The closed loop's time excludes the plant's settling (a reset of the same model, timed apart and
    subtracted).  Leg model → {"mujoco_step", "plant", "closed_loop_ic", "closed_loop_vtfic",
    "runner_loop_vtfic"} (the fields of `RealtimeFactor`; ``vtfic bench`` reads them too)."""
    from ..mujoco.engine import mujoco

    n = int(round(duration / 1e-3))
    builds = {
        (legs, preset): build(
            scenario("single-slope").replace(
                {"plant.kind": "mujoco", "plant.mujoco.legs": legs, "control.preset": preset}
            )
        )
        for legs in ("closed", "tendon")
        for preset in ("ic", "vtfic")
    }
    samples: dict = {}
    for _ in range(repeats):
        for legs in ("closed", "tendon"):
            row = samples.setdefault(legs, {})
            plant = builds[(legs, "ic")].plant  # the plant alone: the controller does not matter
            m, d = plant.model, plant.data
            plant.reset()
            t0 = time.perf_counter()
            for _ in range(n):
                mujoco.mj_step(m, d)
            row.setdefault("mujoco_step", []).append(duration / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            plant.reset()
            settle = time.perf_counter() - t0  # the settling every run starts with (simulate resets the plant)
            cmd = Command(np.zeros(6), np.zeros(6), np.zeros(6))
            t0 = time.perf_counter()
            for _ in range(n):
                plant.step(cmd, 1e-3)
            row.setdefault("plant", []).append(duration / (time.perf_counter() - t0))
            for preset in ("ic", "vtfic"):
                b = builds[(legs, preset)]
                ctl = VTFICController(b.controller.params, (6,), b.plant.leg_names)
                t0 = time.perf_counter()
                run_mujoco(b.plant, ctl, b.resolved, duration=duration)  # the compiled loop a run takes
                row.setdefault(f"closed_loop_{preset}", []).append(duration / (time.perf_counter() - t0 - settle))
            b = builds[(legs, "vtfic")]
            ctl = VTFICController(b.controller.params, (6,), b.plant.leg_names)
            t0 = time.perf_counter()
            simulate(b.plant, ctl, duration, b.resolved.target)  # the runner's loop (faults, sensor, video, adrc)
            row.setdefault("runner_loop_vtfic", []).append(duration / (time.perf_counter() - t0 - settle))
    return {legs: {k: statistics.median(v) for k, v in row.items()} for legs, row in samples.items()}


STEP_PARTS = ("physics", "measure", "servo", "controller", "runner")


class _TimedEngine:
    """The ``mujoco`` module as the plant sees it, with ``mj_step`` timed into ``spent["physics"]``."""

    def __init__(self, engine, spent: dict):
        self._engine, self._spent = engine, spent

    def __getattr__(self, name):
        return getattr(self._engine, name)

    def mj_step(self, m, d):
        t = time.perf_counter()
        self._engine.mj_step(m, d)
        self._spent["physics"] += time.perf_counter() - t


def _timed(obj, name: str, spent: dict, key: str) -> None:
    """Wrap ``obj.name`` so that each call adds its wall time [s] to ``spent[key]``."""
    inner = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        out = inner(*args, **kwargs)
        spent[key] += time.perf_counter() - t
        return out

    setattr(obj, name, wrapper)


def step_profile(duration: float = 1.0, repeats: int = 3, preset: str = "vtfic") -> dict:
    """Where one 1 ms control period of the MuJoCo closed loop goes [µs], per leg model (single slope, 1 m/s).

    ``physics``: ``mj_step``; ``measure``: sensors → measurement (forward kinematics, plate twist,
    attitude, wheel forces, terrain under the hubs); ``servo``: the rest of the plant's step (velocity
    lag, foot reference, inverse kinematics, set-points, warning and loop-closure checks);
    ``controller``: the controller call; ``runner``: the rest of the runner's loop (logging, the plant's
    signals); ``overhead_pct``: everything but ``physics``, in % of ``physics``.  Each part is timed by
    wrapping its function (about 0.3 µs each); ``total`` is the loop's wall time per period, settling
    excluded.  Medians over ``repeats``."""
    from ..mujoco import plant as plant_module

    n = int(round(duration / 1e-3))
    samples: dict = {}
    for _ in range(repeats):
        for legs in ("closed", "tendon"):
            b = build(
                scenario("single-slope").replace(
                    {"plant.kind": "mujoco", "plant.mujoco.legs": legs, "control.preset": preset}
                )
            )
            plant, ctl = b.plant, b.controller
            spent = dict.fromkeys(("physics", "measure", "step", "controller"), 0.0)

            simulate(plant, ctl, 0.01, b.resolved.target)  # warm: the first call of each piece
            _timed(plant, "_measure", spent, "measure")
            _timed(plant, "step", spent, "step")
            _timed(ctl, "step", spent, "controller")
            t0 = time.perf_counter()
            plant.reset()
            settle = time.perf_counter() - t0
            engine = plant_module.mujoco
            plant_module.mujoco = _TimedEngine(engine, spent)
            try:
                plant.reset()
                spent.update(dict.fromkeys(spent, 0.0))
                simulate_start = time.perf_counter()
                simulate(plant, ctl, duration, b.resolved.target)
                total = (time.perf_counter() - simulate_start - settle) / n
                steps = spent["physics"]  # the settling's steps come out below, as in total
                plant.reset()
                settle_physics = spent["physics"] - steps
            finally:
                plant_module.mujoco = engine
            physics = (steps - settle_physics) / n
            measure = spent["measure"] / n
            parts = {
                "physics": physics,
                "measure": measure,
                "servo": max(spent["step"] / n - physics - measure, 0.0),
                "controller": spent["controller"] / n,
            }
            parts["runner"] = max(total - spent["step"] / n - parts["controller"], 0.0)
            parts["total"] = total
            row = samples.setdefault(legs, {})
            for k, v in parts.items():
                row.setdefault(k, []).append(1e6 * v)
    out = {legs: {k: statistics.median(v) for k, v in row.items()} for legs, row in samples.items()}
    for parts in out.values():  # what the loop costs beyond MuJoCo's own mj_step (issue 24's goal: ≤ 25 %)
        parts["overhead_pct"] = 100.0 * (parts["total"] - parts["physics"]) / parts["physics"]
    return out


def clip(path, name: str = "single-slope", preset: str = "vtfic") -> Clip | ClipError:
    """Render a short clip of a MuJoCo run into ``path`` (MP4); the error instead when no OpenGL is available."""
    try:
        run_scenario(scenario(name).replace({"plant.kind": "mujoco", "control.preset": preset}), video=path)
    except Exception as exc:  # no EGL/OSMesa on this machine: the report says so
        return ClipError(error=f"{type(exc).__name__}: {exc}")
    return Clip(path=str(path))


def backend(fast: bool = False, progress=None, workers: int | None = None) -> tuple[MujocoBackend, dict[str, bytes]]:
    """The MuJoCo backend's own figures: servo frequency responses, cross-check, leg models, real-time factors
    (no clip: `clip` renders it apart)."""
    freqs = BANDWIDTH_FREQS[::2] if fast else BANDWIDTH_FREQS
    configs = [("tendon", "pd", freqs), ("closed", "pd", freqs), ("tendon", "adrc", freqs), ("closed", "adrc", freqs)]
    if progress:
        progress(f"servo responses: {len(configs)} leg and servo models")
    servo = {
        f"{legs} {kind}": response
        for (legs, kind, _), response in zip(configs, parallel_map(_servo_or_error, configs, workers))
    }
    cross = cross_check(progress, workers)
    legs_run = leg_models(progress, workers)
    if progress:
        progress("real-time factors")
    rtf = realtime_factors(0.5 if fast else 1.0, 1 if fast else 3)
    res = MujocoBackend(
        servo=servo,
        cross_check=cross,
        leg_models=legs_run,
        realtime_factor={legs: RealtimeFactor.model_validate(r) for legs, r in rtf.items()},
    )
    ok = {k: v for k, v in servo.items() if isinstance(v, ServoResponse)}
    figs = {
        "mj_servo_response.png": plots.panels(
            [
                ("gain of the foot height", {k: (np.asarray(v.freq_hz), np.asarray(v.gain)) for k, v in ok.items()}),
                ("phase [deg]", {k: (np.asarray(v.freq_hz), np.asarray(v.phase_deg)) for k, v in ok.items()}),
            ],
            "frequency [Hz]",
            "gain [-] / phase [deg]",
            hline=1 / math.sqrt(2),
        )
    }
    return res, figs
