"""``vtfic bench``: the benchmark (never a test).  Medians over repeats, measured side by side in one run.

JSON keys (``--out FILE.json``):

* ``controller_step_us.<preset>.<backend>.<shape>``: one controller step [µs per call], shapes ``6`` (one
  robot) and ``1000x6`` (a batch of 1000 robots in one call).  numpy: ``VTFICController.step`` with the
  kernels uncompiled (``NUMBA_DISABLE_JIT=1``, in a child process), shape ``6`` only (a batch step
  uncompiled takes about a second); numba: the compiled step as the compiled loops run it (``step_with``
  called from compiled code);
* ``controller_call_us.<preset>``: the compiled step called from Python on one robot (what a Python loop
  pays: the dispatch, mostly unboxing the arguments' arrays, the state's 20 among them, is most of it);
* ``controller_batch_robot_periods_per_s.<N>``: robot·periods per second of the compiled vtfic step on
  a batch of N six-leg robots (controller only, one core);
* ``monitor_cost.<6|1000x6>``: the compiled vtfic step with the body monitor and the attitude envelope
  on (``on_us``, the default) and off (``off_us``), measured side by side, and their ratio;
* ``batch_robot_periods_per_s.<1_core|2_cores>.<N>``: robot·periods per second of N whole six-leg vtfic
  runs (0.2 s of the single slope at 1 m/s each: plant, controller and logging) in one compiled loop
  (``vtfic.sim.compiled.run_robots``, what ``run_batch`` runs), on one thread and on two;
* ``rtf.<plant>.<preset>.<backend>``: simulated ÷ wall time of one single-slope run at 1 m/s (2.42 s
  simulated), start-up excluded (``numpy``: the kernels uncompiled, one run of ``ic`` and ``vtfic``;
  ``--quick``: ``ic`` on the six legs);
  ``startup_s.numba``: the first run's extra time (loading the
  compiled functions from the on-disk cache, or compiling them when it is cold);
* ``mujoco.<legs>.<step|plant|closed_loop_ic|closed_loop_vtfic>``: MuJoCo real-time factors (the closed loops
  as a fault-free run takes them: compiled, ``vtfic.sim.mujoco_loop``); ``runner_loop_vtfic``: VTFIC through the
  runner's loop (faults, the forward sensor, video, adrc); ``mujoco.<legs>.profile_us.<part>``: where one
  vtfic period of the runner's loop goes (``experiments.mujoco.step_profile``);
  ``mujoco.<legs>.loop_overhead_pct``: the compiled closed loop's time (VTFIC) beyond ``mj_step``'s, in % of
  ``mj_step``'s; ``runner_overhead_pct``: the same for the runner's loop;
* ``peers.predictor``: statsmodels ``extend()`` against the online predictor on the same series;
  ``peers.ic_loop``: python-control ``forced_response`` against our run of the same linear IC loop;
* ``sweep`` (``--sweeps``): ``local_s`` and ``ray_s`` of a sweep of 10⁴ six-leg single-slope runs on two
  cores (local engine, two-worker local Ray), ``overhead_ms_per_run_core`` (the cost of one more run
  outside the simulation: the slope between sweeps of 500 and 4000 runs of 11 periods) and
  ``tune_200_trials_s`` (a 200-trial tune of vtfic-ff over the single slope and the multi-slope);
* ``hw.lockstep_rtf``: a single-slope run against ``vtfic fake-hw --lockstep`` over loopback UDP;
  ``hw.canopen_virtual_rtf``: the same run on the CANopen virtual bus; ``hw.mcap_loop_us_per_period``:
  what a live MCAP log adds to a control period of the loop; ``hw.mcap_writer_us_per_period``: the
  writer thread's work per period;
* ``hw_realtime`` (``--hw-realtime SECONDS``): a real-time run against ``vtfic fake-hw --realtime``,
  with SCHED_FIFO and without: lateness percentiles, missed deadlines;
* ``user_controllers_rtf``: real-time factors of the example controllers of the API beside ``ic`` in the
  same Python loop and in its compiled loop (`user_controllers`);
* ``hw.frame_us``: a wire frame encoded and decoded, with and without its authentication tag;
* ``gym``: the Gymnasium environments' costs (one step, the vector env's env-steps/s, an ONNX policy as a
  controller; `vtfic.gym.timing`);
* ``run_wall_s.<hexapod|leg>``: ``vtfic run single-slope`` as a user runs it, a new process each time
  (``single_slope_s``), with 60 s more simulated (``single_slope_60s_more_s``), the difference
  (``extra_60s_s``) and its real-time factor (``extra_rtf``); ``--quick`` times each once, after the untimed
  run that loads the kernels (three times each, 16 processes, took 34 of its 93 s on the 2-core EPYC);
* ``reproduce_wall_s`` (``--reproduce``): one ``vtfic reproduce`` (both plants where MuJoCo is installed);
* ``preview``: the forward terrain sensor and its map on the reduced six-leg robot (`preview_cost`): one
  scan cast and noised (``scan_us``), fused into the map (``fuse_us``), the map read for every leg
  (``read_us``), all three per control period at the sensor's default rate (``per_period_us``), and
  ``map_preview_rtf``, the real-time factor of ``map-preview`` over the single slope at 1 m/s (Python loop);
* ``preview_mpc``: ``preview-mpc`` over the single slope at 2 m/s on the reduced six-leg robot with the
  forward sensor at its defaults (`mpc_cost`): OSQP's solve time per period (``solve_us_p50``, ``_p99``,
  ``_max``, OSQP's own clock), its iterations (``iterations_p50``), the whole period's wall time in the Python
  loop (``period_us``: the plant, the map, the stack and the program's update) and the real-time factor (``rtf``);
* ``machine``: CPU model, core count, Python, numpy and numba versions, date.
"""

from __future__ import annotations

import datetime
import functools
import importlib.util
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numba
import numpy as np

from . import kernels, sweep, tune
from .analysis import arima_oracle
from .analysis.stability import ic_loop
from .control import PRESET_OPTIONS, Measurement, PredictorParams, VTFICController, preset
from .control import compiled as core
from .control.compiled import copy_state
from .experiments import mujoco as mujoco_experiment
from .hw import protocol
from .hw.connect import hardware, spawn_fake
from .hw.lockstep import run_against, run_on_host
from .hw.transport import Link, UdpTransport
from .io import write_json
from .mcap_log import LiveLog, write_run
from .sim.api import run_scenario
from .sim.compiled import HexRobot, prepare, run_compiled, run_robots
from .sim.runner import simulate
from .sim.scenario import build, load_scenario, resolve, scenario


def _median_us(fn: Callable[[], object], repeats: int, inner: int) -> float:
    """Median over ``repeats`` of the mean time of ``inner`` calls [µs]."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        out.append((time.perf_counter() - t0) / inner)
    return 1e6 * statistics.median(out)


def _compiled_setup(name: str, batch: int, count: int = 20, monitor: bool = True):
    """A reset compiled controller for ``batch`` six-leg robots, its measurements as kernel arrays, target
    and output buffers (``monitor``: the body monitor and the envelope on, as by default)."""
    shape = (6,) if batch == 1 else (batch, 6)
    ms = _measurements(batch, count)
    off = {} if monitor else {"redundancy": {"enabled": False}, "envelope": {"enabled": False}}
    cc = VTFICController(preset(name, **off), shape)
    cc.reset(ms[0])
    arrays = [core.measurement_arrays(m, cc.batch, 6)[0] for m in ms]
    return cc, arrays, np.full(cc.batch, 600.0), core.new_outputs(cc.batch, 6)


def kernel_step_us(name: str, batch: int, repeats: int, count: int, monitor: bool = True) -> float:
    """The compiled step's cost inside compiled code [µs per step of the whole batch]."""
    cc, arrays, target, bufs = _compiled_setup(name, batch, monitor=monitor)
    force = np.stack([a.force for a in arrays])
    rel = np.stack([a.rel for a in arrays])
    a0 = arrays[0]
    args = (cc.packed.f, cc.packed.i, cc.state, force, rel, a0.vel, a0.slope, a0.speed, a0.body, target)
    core.repeated_steps(*args, 2, *bufs)  # compile or load once
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        core.repeated_steps(*args, count, *bufs)
        out.append((time.perf_counter() - t0) / count)
    return 1e6 * statistics.median(out)


def python_call_us(name: str, repeats: int, inner: int) -> float:
    """The compiled step called from Python on one robot [µs per call]."""
    cc, arrays, target, bufs = _compiled_setup(name, 1, 200)
    k = iter(range(1, 10**9))

    def step():
        i = next(k)
        a = arrays[i % len(arrays)]
        core.step_into(
            cc.packed.f,
            cc.packed.i,
            cc.state,
            a.force,
            a.rel,
            a.vel,
            a.slope,
            a.speed,
            a.body,
            np.full(cc.batch, 1e-3 * i),
            target,
            True,
            *bufs,
        )

    return _median_us(step, repeats, inner)


def uncompiled_step_us(repeats: int, inner: int) -> dict[str, float]:
    """Every preset's step on one robot with the kernels run uncompiled (the ``numpy`` backend) [µs per
    call]; in this process if it runs uncompiled, else in an uncompiled child (`vtfic.kernels.uncompiled`)."""
    if kernels.compiled():
        return kernels.uncompiled(uncompiled_step_us, repeats, inner)
    ms = _measurements(1)
    out = {}
    for name in PRESET_OPTIONS:
        c = VTFICController(preset(name), (6,))
        c.reset(ms[0])
        out[name] = _median_us(functools.partial(_fresh_step, c, ms, iter(range(1, 10**9))), repeats, inner)
    return out


def _fresh_step(c, ms, counter) -> None:
    """One step with a fresh, advancing time stamp: the supervisor's normal (quiet) path."""
    i = next(counter)
    c.step(Measurement(**{**ms[i % len(ms)].__dict__, "time": 1e-3 * i}))


def machine() -> dict:
    """``machine``: the CPU model (from ``/proc/cpuinfo`` where it is readable), the core count, the Python,
    numpy and numba versions and today's date."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "date": datetime.date.today().isoformat(),
    }


def _measurements(batch: int, count: int = 200) -> list[Measurement]:
    """Measurements the body monitor finds consistent (its quiet path): the legs' forces move together, with
    1 N of their own, and the accelerometer reads their sum over the mass."""
    rng = np.random.default_rng(0)
    shape = (6,) if batch == 1 else (batch, 6)
    mass = 6 * 600.0 / 9.80665
    out = []
    for k in range(count):
        force = 600 + 50 * rng.standard_normal(shape[:-1] + (1,)) + rng.standard_normal(shape)
        f_z = force.sum(axis=-1) / mass
        out.append(
            Measurement(
                force=force,
                foot_height=np.full(shape, -1.12 + 1e-4 * k),
                foot_velocity=np.full(shape, 0.1),
                speed=1.0,
                time=1e-3 * (k + 1),
                terrain_slope=np.full(shape, 0.05),  # read by the oracle's slope source only
                body_height=0.0,
                pitch=1e-3,
                roll=-1e-3,
                pitch_rate=0.0,
                roll_rate=0.0,
                specific_force=np.stack([np.zeros_like(f_z), np.zeros_like(f_z), f_z], axis=-1),
            )
        )
    return out


def controller_steps(repeats: int, quick: bool) -> tuple[dict, dict]:
    """(controller_step_us, controller_call_us)."""
    scale = 5 if quick else 1
    out: dict = {}
    calls: dict = {}
    uncompiled = uncompiled_step_us(repeats, max(5, 300 // scale))
    for name in PRESET_OPTIONS:
        row = out.setdefault(name, {"numpy": {"6": uncompiled[name]}, "numba": {}})
        for batch, label, kernel_count in ((1, "6", 20000), (1000, "1000x6", 200)):
            row["numba"][label] = kernel_step_us(name, batch, repeats, max(20, kernel_count // scale))
        calls[name] = python_call_us(name, repeats, max(5, 3000 // scale))
    return out, calls


def monitor_cost(repeats: int, quick: bool) -> dict:
    """The body monitor's share of the compiled step: vtfic with it and without, side by side [µs per step]."""
    scale = 5 if quick else 1
    out = {}
    for batch, label, count in ((1, "6", 20000), (1000, "1000x6", 200)):
        on = kernel_step_us("vtfic", batch, repeats, max(20, count // scale))
        off = kernel_step_us("vtfic", batch, repeats, max(20, count // scale), monitor=False)
        out[label] = {"on_us": on, "off_us": off, "ratio": on / off}
    return out


def controller_batch(repeats: int, quick: bool) -> dict:
    """``controller_batch_robot_periods_per_s``: robot·periods per second of the compiled vtfic step on a batch
    of N six-leg robots, N = 1, 10, 100, 1000 and 10⁴ (not with ``quick``), keyed by N."""
    out = {}
    for n in (1, 10, 100, 1000, 10000):
        if quick and n > 1000:
            continue
        us = kernel_step_us("vtfic", n, repeats, max(5, 20000 // n))
        out[str(n)] = n / (us * 1e-6)
    return out


BATCH_RUN_S = 0.2  # [s] simulated per robot in the batch benchmark (200 control periods)


def batch_robots(n: int, workers: int) -> list:
    """n identical, reset six-leg vtfic robots on the single slope at 1 m/s, ready for ``run_robots``.

    Each robot has its own controller and plant state; robots that one thread runs share a log buffer
    (what they write there is not read), so 10,000 robots fit in memory."""
    b = build(
        scenario("single-slope").replace(
            {
                "plant.kind": "hexapod",
                "control.preset": "vtfic",
                "run.backend": "numba",
                "run.x_end": None,
                "run.duration": BATCH_RUN_S,
            }
        )
    )
    proto = cast(HexRobot, prepare(b.plant, b.controller, b.resolved))  # plant.kind hexapod: a six-leg robot
    logs = [
        (np.empty_like(proto.log), np.empty_like(proto.body_log), np.empty_like(proto.time)) for _ in range(workers)
    ]
    return [
        proto._replace(
            cs=copy_state(proto.cs),
            sc=proto.sc.copy(),
            legs=proto.legs.copy(),
            log=logs[i % workers][0],
            body_log=logs[i % workers][1],
            time=logs[i % workers][2],
        )
        for i in range(n)
    ]


def batch_throughput(repeats: int, quick: bool) -> dict:
    """Robot·periods per second of whole six-leg runs (plant, controller, logging) batched in one compiled
    loop, on one and on two cores (``batch_robot_periods_per_s.<cores>.<N>``)."""
    out: dict = {}
    run_robots(batch_robots(2, 2), 2)  # load the kernels before timing
    for workers in (1, 2):
        for n in (1, 10, 100, 1000, 10000):
            if quick and n > 1000:
                continue
            walls = []
            for _ in range(repeats if n <= 1000 else 1):
                robots = batch_robots(n, workers)
                t0 = time.perf_counter()
                run_robots(robots, workers)
                walls.append(time.perf_counter() - t0)
            out.setdefault(f"{workers}_core" + ("s" if workers > 1 else ""), {})[str(n)] = (
                n * robots[0].n / statistics.median(walls)
            )
    return out


#: the presets whose uncompiled (numpy backend) real-time factor the bench measures
UNCOMPILED_PRESETS = ("ic", "vtfic")
PLANTS = ("hexapod", "leg")  # the reduced plants the real-time factors are measured on


def realtime_factors(repeats: int, quick: bool) -> tuple[dict, dict]:
    """(rtf, startup_s) of both backends; the numpy backend's in one uncompiled child process, one run each of
    ``ic`` and ``vtfic`` on both reduced plants (``quick``: ``ic`` on the six legs), since uncompiled a
    single-slope run takes about 8 s."""
    presets = ("ic", "vtfic") if quick else tuple(PRESET_OPTIONS)
    out, startup = _backend_rtf("numba", repeats, presets)
    numpy_rtf, numpy_startup = kernels.uncompiled(
        _backend_rtf, "numpy", 1, UNCOMPILED_PRESETS[: 1 if quick else 2], ("hexapod",) if quick else PLANTS
    )
    for plant, rows in numpy_rtf.items():
        for name, by_backend in rows.items():
            out[plant][name].update(by_backend)
    return out, {**startup, **numpy_startup}


def _backend_rtf(
    backend: str, repeats: int, presets: tuple[str, ...], plants: tuple[str, ...] = PLANTS
) -> tuple[dict, dict]:
    out: dict = {}
    startup: dict = {}
    for plant in plants:
        for name in presets:
            sc = scenario("single-slope").replace({"plant.kind": plant, "control.preset": name, "run.backend": backend})
            walls = []
            for _r in range(max(1, repeats)):
                t0 = time.perf_counter()
                run_scenario(sc)
                walls.append(time.perf_counter() - t0)
            if backend not in startup and len(walls) > 1:  # the first run of a backend pays its start-up
                startup[backend] = walls[0] - statistics.median(walls[1:])
                walls = walls[1:]
            out.setdefault(plant, {}).setdefault(name, {})[backend] = sc.duration() / statistics.median(walls)
    return out, startup


#: the controllers of the API timed by `user_controllers` (examples/controllers, from a source checkout)
USER_EXAMPLES = ("force_pd.py:ForcePD", "admittance.py:Admittance", "extend_vtfic.py:VTFICPlusPitchDamping")
#: the example with a compiled step (`vtfic.control.api.compiled_step`): timed in its compiled loop and from
#: the Python loop
COMPILED_EXAMPLE = "force_pd_numba.py:ForcePDNumba"


def user_controllers(repeats: int) -> dict | None:
    """``user_controllers_rtf``: real-time factors of the single slope at 1 m/s on the reduced six-leg robot for
    the plain-Python example controllers in the runner's Python loop (their step between the compiled checks
    and stages: MuJoCo's, the hardware's and a faulty run's path) and in the compiled loop, which calls their
    step back (``…_compiled_loop``: what a fault-free reduced run takes), beside the built-in ``ic`` through
    the same Python loop (the ``numba`` backend with a fault-free injector-less ``simulate``) and through its
    compiled loop, and for the example with a compiled step in its compiled loop (``ForcePDNumba``) and from
    the Python loop (``…_python_loop``).
    None outside a source checkout (the examples are not installed)."""
    examples = Path(__file__).resolve().parents[2] / "examples" / "controllers"
    if not examples.is_dir():
        return None
    base = scenario("single-slope").replace({"plant.kind": "hexapod", "run.backend": "numba"})

    def rtf(name: str, compiled: bool = False) -> float:
        walls = []
        sc = base.replace({"control.preset": name})
        for _ in range(repeats + 1):
            b = build(sc)
            t0 = time.perf_counter()
            if compiled:
                run_compiled(b.plant, b.controller, b.resolved, None)
            else:
                simulate(b.plant, b.controller, b.resolved.duration, b.resolved.target)
            walls.append(time.perf_counter() - t0)
        return sc.duration() / statistics.median(walls[1:])  # the first run loads the kernels

    out = {"ic_compiled_loop": rtf("ic", compiled=True), "ic_python_loop": rtf("ic")}
    for name in USER_EXAMPLES:
        out[name.split(":")[1]] = rtf(str(examples / name))
        out[name.split(":")[1] + "_compiled_loop"] = rtf(str(examples / name), compiled=True)
    numba_example = str(examples / COMPILED_EXAMPLE)
    out[COMPILED_EXAMPLE.split(":")[1]] = rtf(numba_example, compiled=True)
    out[COMPILED_EXAMPLE.split(":")[1] + "_python_loop"] = rtf(numba_example)
    return out


def predictor_peer(repeats: int) -> dict:
    """``peers.predictor``: one update of the online ``arima-rls`` predictor (8) against statsmodels' ``extend()``
    and one-step forecast of an ARIMA(2,1,0) fitted to the same 600-sample series [µs per call], and their ratio."""
    rng = np.random.default_rng(1)
    series = np.cumsum(np.cumsum(rng.normal(scale=1e-4, size=600)))
    predictor = core.SlopePredictor(PredictorParams(kind="arima-rls"))
    for s in series[:-1]:
        predictor.update(s)
    online = _median_us(lambda: predictor.update(series[-1]), repeats, 2000)
    res = arima_oracle.fit(series[:-1], (2, 1, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        extend = _median_us(lambda: res.extend(series[-1:]).forecast(1), repeats, 5)
    return {"online_arima_rls_us": online, "statsmodels_extend_us": extend, "ratio": extend / online}


def ic_loop_peer(repeats: int) -> dict | None:
    """python-control's ``forced_response`` of the sampled IC loop (``analysis.stability.ic_loop``) against
    our run of the same loop (``force-step``: 4 s, 4001 periods, one leg); the two trajectories are equal
    to 1e-9 (tests/test_oracles.py).  None without python-control."""
    if importlib.util.find_spec("control") is None:
        return None
    import control

    sc = scenario("force-step")
    run = run_scenario(sc)
    cp, r = run.resolved.params, run.resolved
    t = run.result.time
    u = np.vstack([[r.target(tk) for tk in t], np.zeros_like(t)])
    z0 = -cp.target_force / r.k_e
    loop = control.ss(*ic_loop(cp.impedance, r.k_e, r.b_e, cp.period), dt=cp.period)
    ours = _median_us(lambda: run_scenario(sc), repeats, 3)
    theirs = _median_us(lambda: control.forced_response(loop, T=t, U=u, X0=[z0, 0, 0, z0, 0]), repeats, 3)
    return {
        "periods": len(t),
        "python_control_forced_response_ms": theirs / 1e3,
        "vtfic_run_ms": ours / 1e3,
        "ratio": theirs / ours,
    }


def mujoco_factors(repeats: int) -> dict | None:
    """``mujoco.<legs>``: per leg model, the real-time factors of MuJoCo's step, of the plant and of the closed
    loops with ic and vtfic, where one vtfic period goes [µs] and the loop's time beyond ``mj_step`` [%];
    None without the MuJoCo extra."""
    if importlib.util.find_spec("mujoco") is None:
        return None

    med = mujoco_experiment.realtime_factors(1.0, repeats)
    parts = mujoco_experiment.step_profile(1.0, repeats)
    return {
        legs: {
            "step": r["mujoco_step"],
            "plant": r["plant"],
            "closed_loop_ic": r["closed_loop_ic"],
            "closed_loop_vtfic": r["closed_loop_vtfic"],
            "runner_loop_vtfic": r["runner_loop_vtfic"],
            # real-time factors are inverse times: time beyond mj_step's / mj_step's = step / loop − 1
            "loop_overhead_pct": 100.0 * (r["mujoco_step"] / r["closed_loop_vtfic"] - 1.0),
            "runner_overhead_pct": parts[legs].pop("overhead_pct"),
            "profile_us": parts[legs],
        }
        for legs, r in med.items()
    }


SWEEP_RUNS = 10_000  # six-leg single-slope runs (2.42 s simulated each) in the sweep benchmark
TUNE_TRIALS = 200


def _sweep_wall(spec, workers: int, ray: str | None = None) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = sweep.run(spec, Path(tmp) / "out", workers, ray)
        wall = time.perf_counter() - t0
    if res["failed"]:
        raise RuntimeError(f"the benchmark sweep had {res['failed']} failed runs")
    return wall


def sweep_figures(workers: int = 2) -> dict:
    """``sweep.*``: the 10⁴-run sweep on the local engine and on a two-worker local Ray instance, the
    per-run overhead outside the simulation, and a 200-trial tune over two scenarios (``--sweeps``)."""
    base: dict[str, Any] = {
        "scenario": "single-slope",
        "plant": "hexapod",
        "set": {"control.preset": "vtfic"},
        "random": {"samples": SWEEP_RUNS, "seed": 0, "params": {"plant.k_e": {"loguniform": [2000, 20000]}}},
        "metrics": ["dev_f.RM.upslope", "dev_f.RM.downslope", "max_abs_roll_deg"],
        "chunk": 256,
    }
    out: dict = {"runs": SWEEP_RUNS, "workers": workers}
    out["local_s"] = _sweep_wall(sweep.SweepSpec(**base), workers)
    if importlib.util.find_spec("ray") is not None:
        out["ray_s"] = _sweep_wall(sweep.SweepSpec(**base), workers, "auto")
        out["ray_over_local"] = out["ray_s"] / out["local_s"]
    # overhead: the same sweep of 11-period runs at two sizes; the slope is the cost of one more run
    tiny = {**base, "set": {**base["set"], "run.x_end": 0.01}}
    small, large = 500, 4000
    walls = [
        _sweep_wall(sweep.SweepSpec(**{**tiny, "random": {**tiny["random"], "samples": n}}), workers)
        for n in (small, large)
    ]
    per_run = (walls[1] - walls[0]) / (large - small)
    out["overhead_ms_per_run_wall"] = 1e3 * per_run
    out["overhead_ms_per_run_core"] = 1e3 * per_run * workers
    if importlib.util.find_spec("optuna") is not None:
        spec = tune.TuneSpec(
            **cast(
                "dict[str, Any]",
                {
                    "scenarios": ["single-slope", "multi-slope"],
                    "plant": "hexapod",
                    "controller": "vtfic-ff",
                    "params": {
                        "fcac.K": {"loguniform": [1.0e-6, 1.0e-3]},
                        "fdfe.trigger.delta_f_max": {"uniform": [50, 300]},
                    },
                    "objective": "mean(dev_f.*.all) + 50 * max_abs_roll_deg",
                    "constraints": ["max_abs_roll_deg < 5"],
                    "trials": TUNE_TRIALS,
                },
            )
        )
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            tune.run(spec, Path(tmp) / "out", workers=1)
            out["tune_200_trials_s"] = time.perf_counter() - t0
    return out


def frame_costs(repeats: int, inner: int = 20000) -> dict:
    """``hw.frame_us``: one LegCommand encoded and decoded [µs], untagged and with the authentication tag,
    measured side by side; ``tag`` is their difference (the HMAC-SHA256 on both sides)."""
    auth, robot = protocol.Auth(bytes(range(32))), protocol.Auth(bytes(range(32)))
    auth.begin(bytes(16), bytes(range(16)), host=True)
    robot.begin(bytes(16), bytes(range(16)), host=False)
    plain_decoder, tagged_decoder = protocol.Decoder(), protocol.Decoder(robot)
    command = protocol.LegCommand(protocol.MODE_VELOCITY, 0.01, -0.9, 0.5, 1.0, 0.01)
    sequence = iter(range(10**9))

    def plain() -> None:
        plain_decoder.decode(protocol.encode(command, sequence=next(sequence), leg=3))

    def tagged() -> None:
        tagged_decoder.decode(protocol.encode(command, sequence=next(sequence), leg=3, auth=auth))

    out = {"plain": _median_us(plain, repeats, inner), "tagged": _median_us(tagged, repeats, inner)}
    out["tag"] = out["tagged"] - out["plain"]
    return out


def hw_figures(repeats: int = 3) -> dict | None:
    """``hw.*``: a lockstep run of the single slope against ``vtfic fake-hw`` (another process, loopback
    UDP) and a run on the CANopen virtual bus, as simulated ÷ wall time; the MCAP log's cost per control
    period: in the loop (the time of each ``LiveLog.period`` call: percentiles
    of the calls in a run paced at real time) and in the writer process (a finished run replayed)."""
    out: dict = {"frame_us": frame_costs(repeats)}
    sc = scenario("single-slope").replace({"plant.kind": "hexapod", "run.x_end": 1.0})
    with tempfile.TemporaryDirectory() as tmp:
        fake, port = spawn_fake(["single-slope", "--set", "run.x_end=1.0"], "lockstep", Path(tmp))
        try:
            link = Link(UdpTransport(peer=("127.0.0.1", port)))
            t0 = time.perf_counter()
            run = run_on_host(sc, link)
            out["lockstep_rtf"] = sc.duration() / (time.perf_counter() - t0)
            link.close()
        finally:
            fake.wait(30)
        if importlib.util.find_spec("canopen") is not None:
            with hardware("canopen+virtual://vtfic-bench") as make_plant:
                t0 = time.perf_counter()
                run_against(sc, make_plant)
                out["canopen_virtual_rtf"] = sc.duration() / (time.perf_counter() - t0)
        if importlib.util.find_spec("foxglove") is not None:
            t0 = time.perf_counter()
            write_run(Path(tmp) / "run.mcap", run)
            out["mcap_writer_us_per_period"] = 1e6 * (time.perf_counter() - t0) / len(run.result.time)
            r: Any = resolve(sc)  # the resolved scenario, then (below) its run
            timed = _TimedObserver(LiveLog(r, Path(tmp) / "live.mcap"), r.params.period)
            r = run_scenario(sc, observer=timed)  # at real time, as on hardware: the writer keeps up
            timed.live.finish(r.result, r.metrics)
            cost = np.array(timed.cost) * 1e6
            out["mcap_loop_us_per_period"] = {
                "p50": float(np.percentile(cost, 50)),
                "p99": float(np.percentile(cost, 99)),
                "max": float(cost.max()),
            }
    return out


class _TimedObserver:
    """A live log's cost in the loop, call by call, with the loop paced at real time (as a hardware run
    is), so that the writer process keeps up as it would there."""

    cost: list[float]  # [s] each period's LiveLog.period call

    def __init__(self, live, period: float):
        self.live, self.period_s, self.cost = live, period, []

    def allocate(self, name: str, shape: tuple) -> np.ndarray:
        return self.live.allocate(name, shape)

    def start(self, *args) -> None:
        self.live.start(*args)
        self.t0 = time.perf_counter()

    def period(self, k: int) -> None:
        t = time.perf_counter()
        self.live.period(k)
        self.cost.append(time.perf_counter() - t)
        time.sleep(max(0.0, self.t0 + (k + 1) * self.period_s - time.perf_counter()))


def hw_realtime(seconds: float) -> dict:
    """``hw_realtime``: a real-time run of ``seconds`` at 1 kHz against ``vtfic fake-hw --realtime`` over
    loopback UDP, with SCHED_FIFO asked for on both sides and without (``VTFIC_SCHED_FIFO=0``): the
    host's timing block (lateness percentiles, missed deadlines, controller time) for each."""
    sets = ["--set", "run.x_end=null", "--set", f"run.duration={seconds:g}"]
    sc = load_scenario("flat", [s for s in sets if s != "--set"]).with_plant("hexapod")
    out = {}
    for label, fifo in (("fifo", "1"), ("normal", "0")):
        old = os.environ.get("VTFIC_SCHED_FIFO")
        os.environ["VTFIC_SCHED_FIFO"] = fifo
        try:
            with tempfile.TemporaryDirectory() as tmp:
                fake, port = spawn_fake(["flat", *sets], "realtime", Path(tmp), {"VTFIC_SCHED_FIFO": fifo})
                try:
                    link = Link(UdpTransport(peer=("127.0.0.1", port)))
                    run = run_on_host(sc, link, realtime=True)
                    link.close()
                finally:
                    fake.wait(30)
        finally:
            if old is None:
                os.environ.pop("VTFIC_SCHED_FIFO", None)
            else:
                os.environ["VTFIC_SCHED_FIFO"] = old
        out[label] = {
            **(run.metrics.timing or {}),
            "missed_measurements": (run.metrics.link or {})["missed_measurements"],
        }
    return out


def command_walls(repeats: int) -> dict:
    """Wall time [s] of ``vtfic run`` as a user runs it (a new process each time: start-up, simulation and
    files), medians over ``repeats``: the single slope on six legs (2.42 s simulated), the same with
    ``run.x_end=62.42`` (60 s more), and both on one leg; ``extra_60s_s``: what the 60 s more cost, and
    ``extra_rtf``: 60 s over it.  A first, untimed run of each loads the kernels from the cache."""
    out: dict = {}
    cases = {"hexapod": (), "leg": ("--plant", "leg")}
    with tempfile.TemporaryDirectory() as tmp:
        for plant, extra in cases.items():
            walls = {}
            for label, sets in (("short", ()), ("long", ("--set", "run.x_end=62.42"))):
                times = []
                for k in range(repeats + 1):  # the first loads (or, after an edit, compiles) the kernels
                    t0 = time.perf_counter()
                    subprocess.run(
                        [
                            sys.executable,
                            "-m",
                            "vtfic.cli",
                            "run",
                            "single-slope",
                            *extra,
                            *sets,
                            "--out",
                            f"{tmp}/{plant}-{label}-{k}",
                            "--quiet",
                        ],
                        check=True,
                        stdout=subprocess.DEVNULL,
                    )
                    times.append(time.perf_counter() - t0)
                walls[label] = statistics.median(times[1:])
            more = walls["long"] - walls["short"]
            out[plant] = {
                "single_slope_s": walls["short"],
                "single_slope_60s_more_s": walls["long"],
                "extra_60s_s": more,
                "extra_rtf": 60.0 / more if more > 0 else None,
            }
    return out


def preview_cost(repeats: int) -> dict:
    """The forward sensor's and the terrain map's costs (module docstring, ``preview``)."""
    sets = ["sensors.preview.enabled=true", "control.controller=vtfic.control.map_preview:MapPreview"]
    sc = load_scenario("single-slope", sets)
    built = build(sc, "hexapod")
    meas = built.plant.reset()
    built.controller.reset(meas)
    sensor, tmap = built.plant.preview_sensor, built.controller.terrain_map
    pose = (np.array([0.0, 0.0, float(cast(float, meas.body_height))]), 0.0, 0.0)
    scan = sensor.scan(0.0, *pose)
    scan_us = _median_us(lambda: sensor.scan(0.0, *pose), repeats, 200)
    fuse_us = _median_us(lambda: tmap.fuse(scan), repeats, 200)
    read_us = _median_us(lambda: tmap.preview(0.0), repeats, 200)
    per_scan = sc.control.period_ms * 1e-3 * sc.sensors.preview.rate_hz  # scans per control period
    t0 = time.perf_counter()
    run = run_scenario(sc)
    wall = time.perf_counter() - t0
    return {
        "scan_us": scan_us,
        "fuse_us": fuse_us,
        "read_us": read_us,
        "per_period_us": per_scan * (scan_us + fuse_us) + read_us,
        "map_preview_rtf": float(run.result.time[-1]) / wall,
    }


def mpc_cost(repeats: int) -> dict | None:
    """``preview-mpc``'s solve times and cost per period (module docstring, ``preview_mpc``): the median over
    ``repeats`` runs of each figure; None without OSQP (the mpc extra)."""
    if importlib.util.find_spec("osqp") is None:
        return None
    sc = load_scenario("single-slope", ["speed=2.0", "sensors.preview.enabled=true", "control.controller=preview-mpc"])
    figures: dict[str, list[float]] = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        run = run_scenario(sc)
        wall = time.perf_counter() - t0
        solve = run.result.diagnostics["solve_us"][:, 0]  # one program for the six legs: the same in every column
        periods = solve.size
        for key, value in {
            "solve_us_p50": np.percentile(solve, 50),
            "solve_us_p99": np.percentile(solve, 99),
            "solve_us_max": np.max(solve),
            "iterations_p50": np.median(run.result.diagnostics["iterations"][:, 0]),
            "period_us": 1e6 * wall / periods,
            "rtf": float(run.result.time[-1]) / wall,
        }.items():
            figures.setdefault(key, []).append(float(value))
    return {key: float(np.median(values)) for key, values in figures.items()}


def gym_figures(repeats: int, quick: bool) -> dict | None:
    """The Gymnasium environments' costs (`vtfic.gym.timing`), where the gym extra is installed."""
    if importlib.util.find_spec("gymnasium") is None or importlib.util.find_spec("onnxruntime") is None:
        return None
    from .gym.timing import figures

    return figures(repeats, quick)


def run(
    out: Path | None = None,
    quick: bool = False,
    reproduce: bool = False,
    repeats: int | None = None,
    echo: Callable[[str], None] = print,
    sweeps: bool = False,
    hw_realtime_s: float | None = None,
) -> dict:
    """Run the benchmark (the keys of the module docstring; ``sweeps``, ``reproduce`` and ``hw_realtime_s``
    [s] add theirs), print `table` of it through ``echo`` and write it as JSON to ``out`` when given;
    returns the results.  ``repeats``: default 3 with ``quick``, else 5."""
    repeats = repeats or (3 if quick else 5)
    res: dict = {"machine": machine(), "quick": quick, "repeats": repeats}
    t0 = time.perf_counter()
    res["rtf"], res["startup_s"] = realtime_factors(repeats, quick)  # first: it measures the start-up
    res["controller_step_us"], res["controller_call_us"] = controller_steps(repeats, quick)
    res["controller_batch_robot_periods_per_s"] = controller_batch(repeats, quick)
    res["monitor_cost"] = monitor_cost(repeats, quick)
    res["batch_robot_periods_per_s"] = batch_throughput(repeats, quick)
    res["user_controllers_rtf"] = user_controllers(max(1, min(repeats, 3)))
    res["peers"] = {"predictor": predictor_peer(repeats), "ic_loop": ic_loop_peer(repeats)}
    res["mujoco"] = mujoco_factors(max(1, min(repeats, 3)))
    res["hw"] = hw_figures(repeats)
    res["run_wall_s"] = command_walls(1 if quick else max(1, min(repeats, 3)))
    res["gym"] = gym_figures(repeats, quick)
    res["preview"] = preview_cost(repeats)
    res["preview_mpc"] = mpc_cost(repeats)
    if hw_realtime_s:
        res["hw_realtime"] = hw_realtime(hw_realtime_s)
    if sweeps:
        res["sweep"] = sweep_figures()
    if reproduce:
        with tempfile.TemporaryDirectory() as tmp:
            t1 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "vtfic.cli", "reproduce", "--out", tmp], check=True, stdout=subprocess.DEVNULL
            )
            res["reproduce_wall_s"] = time.perf_counter() - t1
    res["bench_wall_s"] = time.perf_counter() - t0
    echo(table(res))
    if out is not None:
        write_json(Path(out), res)
    return res


def table(res: dict) -> str:
    """The results of `run` as the text table ``vtfic bench`` prints."""
    m = res["machine"]
    lines = [
        f"vtfic bench — {m['date']}, {m['cpu']}, {m['cores']} cores, Python {m['python']}, "
        f"numpy {m['numpy']}, numba {m['numba']} (medians of {res['repeats']})",
        "",
        "controller step [µs per call]      numpy 6   numba 6   ratio   numpy 1000x6  numba 1000x6",
    ]
    for name, row in res["controller_step_us"].items():
        a, b = row["numpy"], row["numba"]
        lines.append(f"  {name:30s}{a['6']:9.1f}{b['6']:10.2f}{a['6'] / b['6']:8.0f}×{'—':>14s}{b['1000x6']:14.1f}")
    lines.append(
        "  compiled step called from Python, one robot [µs]: "
        + ", ".join(f"{k} {v:.1f}" for k, v in res["controller_call_us"].items())
    )
    lines += ["", "real-time factor, single slope 1 m/s       numpy      numba    ratio"]
    for plant, rows in res["rtf"].items():
        for name, r in rows.items():
            if "numpy" in r:
                lines.append(
                    f"  {plant:8s} {name:28s}{r['numpy']:9.2f}×{r['numba']:10.1f}×{r['numba'] / r['numpy']:8.0f}×"
                )
            else:
                lines.append(f"  {plant:8s} {name:28s}{'—':>9s} {r['numba']:10.1f}×")
    lines.append("  start-up: " + ", ".join(f"{k} {v:.2f} s" for k, v in res["startup_s"].items()))
    for plant, w in (res.get("run_wall_s") or {}).items():
        rtf = "—" if w["extra_rtf"] is None else f"{w['extra_rtf']:.0f}×"
        lines.append(
            f"  vtfic run single-slope, {plant}, a new process: {w['single_slope_s']:.2f} s; 60 s more "
            f"simulated: {w['single_slope_60s_more_s']:.2f} s (+{w['extra_60s_s']:.2f} s, {rtf} real time)"
        )
    lines += ["", "compiled vtfic controller, batch of N six-leg robots [robot·periods/s, one core]"]
    lines.append("  " + "  ".join(f"N={n}: {v:.3g}" for n, v in res["controller_batch_robot_periods_per_s"].items()))
    lines.append(
        "  body monitor and envelope, compiled vtfic step [µs]: "
        + ", ".join(
            f"{k}: on {v['on_us']:.2f}, off {v['off_us']:.2f} ({v['ratio']:.2f}×)"
            for k, v in res["monitor_cost"].items()
        )
    )
    lines += [
        "",
        f"batched whole six-leg vtfic runs ({BATCH_RUN_S:g} s each), N robots in one compiled loop [robot·periods/s]",
    ]
    for cores, row in res["batch_robot_periods_per_s"].items():
        lines.append(f"  {cores:8s}" + "  ".join(f"N={n}: {v:.3g}" for n, v in row.items()))
    u = res.get("user_controllers_rtf")
    if u:
        lines += [
            "",
            "controllers of the API (plain Python; ForcePDNumba a compiled step), single slope 1 m/s, reduced six-leg"
            " robot [× real time]",
            "  " + ", ".join(f"{k} {v:.1f}×" for k, v in u.items()),
        ]
    p = res["peers"]["predictor"]
    lines += [
        "",
        f"predictor: online arima-rls {p['online_arima_rls_us']:.1f} µs, statsmodels extend() "
        f"{p['statsmodels_extend_us']:.0f} µs ({p['ratio']:.0f}×)",
    ]
    q = res["peers"].get("ic_loop")
    if q:
        lines.append(
            f"linear IC loop, {q['periods']} periods: python-control forced_response "
            f"{q['python_control_forced_response_ms']:.1f} ms, vtfic run (controller, plant, metrics) "
            f"{q['vtfic_run_ms']:.1f} ms ({q['ratio']:.1f}×)"
        )
    if res.get("mujoco"):
        runner = all("runner_loop_vtfic" in r for r in res["mujoco"].values())  # not in older JSON
        lines += [
            "",
            "MuJoCo real-time factor (single slope 1 m/s)   step     plant   loop IC  loop VTFIC"
            + ("  runner VTFIC" if runner else ""),
        ]
        for legs, r in res["mujoco"].items():
            lines.append(
                f"  {legs:44s}{r['step']:6.1f}×{r['plant']:8.1f}×{r['closed_loop_ic']:8.1f}×"
                f"{r['closed_loop_vtfic']:9.1f}×" + (f"{r['runner_loop_vtfic']:11.1f}×" if runner else "")
            )
        lines.append(
            "  one vtfic period of the runner's loop [µs]: "
            + "; ".join(
                f"{legs} " + ", ".join(f"{k} {v:.0f}" for k, v in r["profile_us"].items())
                for legs, r in res["mujoco"].items()
            )
        )
        lines.append(
            "  the loop beyond mj_step: "
            + "; ".join(
                f"{legs} {r['loop_overhead_pct']:.0f} % of mj_step"
                + (f" (the runner's loop {r['runner_overhead_pct']:.0f} %)" if "runner_overhead_pct" in r else "")
                for legs, r in res["mujoco"].items()
            )
        )
    if res.get("hw"):
        h = res["hw"]
        lines += [
            "",
            "hardware path: lockstep against vtfic fake-hw over loopback UDP "
            f"{h['lockstep_rtf']:.1f}× real time"
            + (f", CANopen virtual bus {h['canopen_virtual_rtf']:.2f}×" if "canopen_virtual_rtf" in h else "")
            + (
                f"; live MCAP log in the loop p50 {h['mcap_loop_us_per_period']['p50']:.1f} µs, p99 "
                f"{h['mcap_loop_us_per_period']['p99']:.1f} µs per period, writer process "
                f"{h['mcap_writer_us_per_period']:.0f} µs per period"
                if "mcap_loop_us_per_period" in h
                else ""
            ),
            f"  a frame encoded and decoded: {h['frame_us']['plain']:.1f} µs, with its authentication tag "
            f"{h['frame_us']['tagged']:.1f} µs (the tag {h['frame_us']['tag']:.1f} µs)",
        ]
    for _label, t in (res.get("hw_realtime") or {}).items():
        lat = t["lateness_us"]
        lines.append(
            f"real time, {t['periods']} periods ({t['scheduler']}): lateness p50 {lat['p50']:.0f} µs, "
            f"p99 {lat['p99']:.0f} µs, p99.9 {lat['p99.9']:.0f} µs, max {lat['max']:.0f} µs; "
            f"{t['missed_deadlines']} missed deadlines"
        )
    if "sweep" in res:
        w = res["sweep"]
        lines += [
            "",
            f"sweep of {w['runs']} six-leg single-slope runs on {w['workers']} cores: "
            f"local {w['local_s']:.1f} s"
            + (f", Ray {w['ray_s']:.1f} s ({w['ray_over_local']:.2f}×)" if "ray_s" in w else "")
            + f"; overhead outside the simulation {w['overhead_ms_per_run_core']:.2f} ms per run "
            f"({w['overhead_ms_per_run_wall']:.2f} ms of wall time)"
            + (
                f"; {TUNE_TRIALS}-trial tune over two scenarios {w['tune_200_trials_s']:.0f} s"
                if "tune_200_trials_s" in w
                else ""
            ),
        ]
    if res.get("gym"):
        from .gym.timing import table as gym_table

        lines += gym_table(res["gym"])
    pv = res.get("preview")
    if pv:
        lines += [
            "",
            f"forward terrain sensor and map, reduced six-leg robot: scan {pv['scan_us']:.1f} µs, fuse "
            f"{pv['fuse_us']:.1f} µs, read {pv['read_us']:.1f} µs; {pv['per_period_us']:.1f} µs per control "
            f"period at the default rate; map-preview over the single slope {pv['map_preview_rtf']:.1f}× real time",
        ]
    mpc = res.get("preview_mpc")
    if mpc:
        lines += [
            "",
            f"preview-mpc, reduced six-leg robot, single slope at 2 m/s: OSQP solve p50 {mpc['solve_us_p50']:.0f} µs, "
            f"p99 {mpc['solve_us_p99']:.0f} µs, max {mpc['solve_us_max']:.0f} µs ({mpc['iterations_p50']:.0f} "
            f"iterations); {mpc['period_us']:.0f} µs per period in the Python loop, {mpc['rtf']:.2f}× real time",
        ]
    if "reproduce_wall_s" in res:
        lines += ["", f"vtfic reproduce: {res['reproduce_wall_s']:.1f} s"]
    return "\n".join(lines)


#: what docs/benchmarks.md says each block of the table measures (the JSON's keys in brackets)
FIGURES_EXPLAINED = (
    (
        "controller step",
        "`controller_step_us`: one period of each preset's controller, uncompiled (`numpy`) and "
        "compiled (`numba`), for one robot (`6`) and a batch of 1000 (`1000x6`) [µs]; `controller_call_us`: the "
        "same through the Python object, as `vtfic run` calls it",
    ),
    (
        "real-time factors",
        "`rtf.<plant>.<preset>.<backend>`: simulated time over wall time of the single slope, "
        "in one process; `startup_s`: the first run's extra time (kernels loaded from the cache)",
    ),
    (
        "batches",
        "`controller_batch_robot_periods_per_s`, `batch_robot_periods_per_s`: robot·periods per second of "
        "whole runs batched in one compiled loop, on 1 and 2 cores; `monitor_cost`: the body monitor on against off",
    ),
    (
        "peers",
        "`peers.predictor`: the online ARIMA predictor against statsmodels' `extend`; `peers.ic_loop`: the "
        "IC loop against python-control's `forced_response` (the same linear loop)",
    ),
    (
        "MuJoCo",
        "`mujoco.<legs>`: real-time factors of `mj_step` alone, the plant with a zero command, the compiled "
        "closed loop with IC and VTFIC and the runner's loop with VTFIC; `loop_overhead_pct` (`runner_overhead_pct`):"
        " the compiled (runner's) loop's time beyond `mj_step`; `profile_us`: where a period of the runner's loop goes",
    ),
    (
        "hardware",
        "`hw.frame_us`: a wire frame encoded and decoded, with and without its authentication tag; "
        "`lockstep_rtf`, `canopen_virtual_rtf`: runs against the fake robot; the MCAP writer's cost per period",
    ),
    (
        "commands",
        "`run_wall_s`: `vtfic run single-slope` timed as a user runs it (a new process), and with 60 s more simulated",
    ),
    (
        "preview",
        "`preview`: the forward terrain sensor's scan (ray cast and noise), its fusion into the terrain map and "
        "the map read for every leg [µs], their cost per control period, and map-preview's real-time factor",
    ),
    (
        "preview-mpc",
        "`preview_mpc`: preview-mpc's quadratic program, OSQP's solve time per 1 ms period (p50, p99, max) and "
        "iterations, the whole period's wall time in the Python loop and the real-time factor",
    ),
    (
        "gym",
        "`gym`: one environment step, the vector environment's env-steps per second, an ONNX policy as a "
        "controller, the MuJoCo environment's step against the run's period",
    ),
)


def markdown(res: dict) -> str:
    """docs/benchmarks.md from a ``vtfic bench --out`` JSON: the machine and the date, `table` and what
    each block measures.  Generated, never written by hand (``vtfic bench --from JSON --docs PAGE``)."""
    m = res["machine"]
    lines = [
        "# Benchmarks",
        "",
        "<!-- generated by `vtfic bench --from docs/data/bench.json --docs docs/benchmarks.md` from the JSON that "
        "`vtfic bench --out docs/data/bench.json` wrote; edit neither by hand -->",
        "",
        f"Measured on {m['date']} on a shared {m['cpu']} with {m['cores']} cores (Python {m['python']}, numpy "
        f"{m['numpy']}, numba {m['numba']}), {'`--quick`' if res.get('quick') else 'the full set'}, medians of "
        f"{res['repeats']} in one run of `vtfic bench` ({res.get('bench_wall_s', 0):.0f} s). Such machines are "
        "noisy: compare the figures of one run side by side, as ratios; the numbers are in "
        "[data/bench.json](data/bench.json).",
        "",
        "```text",
        table(res),
        "```",
        "",
        "## What each block measures",
        "",
    ]
    lines += [f"- **{name}**: {text}." for name, text in FIGURES_EXPLAINED]
    return "\n".join(lines) + "\n"
