"""The faults experiment (``vtfic experiment faults``): sensor, link and actuator faults on the six-leg robot.

Every case runs the single slope at 1 m/s with ``vtfic`` (and IC for the sweeps).
Measured per case: non-finite commands, commands beyond the velocity or stroke
limits, the detection latency (first rejected sample or mode change of the
faulty leg after onset), the recovery time (back to ``vtfic`` after the fault
ends), guard trips, peak attitude and dev_f.  Also: one leg's force sensor
failed for the rest of the run, dev_f and dev_α against packet loss and
control-period jitter, the config rejection catalogue, and a SIGKILL test of
the result files.
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..analysis.metrics import dev
from ..analysis.tables.faults import (
    Detection,
    FaultRow,
    Faults,
    KillTest,
    KillTrial,
    RunRow,
    SensorDead,
    SensorFailed,
    SweepPoint,
    Sweeps,
    Totals,
)
from ..control.compiled import REASONS, WHY_ALARM, WHY_BODY, WHY_ENVELOPE, WHY_IMU, WHY_SPEED, WHY_STALE, WHY_STALLED
from ..report import plots
from ..sim.api import run_many
from ..sim.faults import FAULT_KINDS
from ..sim.results import load_run
from ..sim.scenario import Scenario, scenario
from .config_cases import run_catalogue

Progress = Callable[[str], None] | None
#: onset times [s] at 1 m/s that put the fault in each phase of RM (flat1, upslope, downslope, flat2)
PHASE_ONSET = {"flat1": 0.2, "upslope": 0.62, "downslope": 1.05, "flat2": 1.6}
WINDOW = 0.3  # [s]
ROBOT_WIDE = ("imu-bias", "imu-drift", "imu-nan", "packet-loss", "packet-delay", "jitter")


def fault_case(kind: str, start: float, duration: float = WINDOW, leg: str = "RM", **params) -> dict:
    """One entry of a scenario's ``faults:``: ``kind`` from ``start`` [s] for ``duration`` [s], on ``leg`` unless
    the kind is robot-wide (`ROBOT_WIDE`), with ``params``; a packet loss defaults to ``rate`` 0.2."""
    f = {"kind": kind, "start": start, "end": start + duration, **params}
    if kind not in ROBOT_WIDE:
        f["leg"] = leg
    if kind == "packet-loss":
        f.setdefault("rate", 0.2)
    return f


def case_spec(faults: list[dict], preset: str = "vtfic", edits: dict | None = None) -> Scenario:
    """The single-slope scenario at 1 m/s with ``preset`` and ``faults``, then the dotted-key ``edits``."""
    return scenario("single-slope").replace({"speed": 1.0, "control.preset": preset, "faults": faults, **(edits or {})})


def detection(run, fault: dict) -> Detection:
    """Detection latency and recovery of one fault case, from the logged flags and modes."""
    r = run.result
    legs = r.leg_names
    cols = [legs.index(fault["leg"])] if fault.get("leg") in legs else list(range(len(legs)))
    t = r.time
    after = t >= fault["start"] - 1e-12
    flagged = (r.signals["rejected"][:, cols] > 0).any(axis=1) | (r.signals["mode"][:, cols] > 0).any(axis=1)
    hits = np.nonzero(after & flagged)[0]
    latency = float(t[hits[0]] - fault["start"]) if hits.size else None
    mode = r.signals["mode"][:, cols].max(axis=1)
    end = t >= fault["end"]
    back = np.nonzero(end & (mode == 0))[0]
    degraded = bool((mode > 0).any())
    recovery = (float(t[back[0]] - fault["end"]) if back.size else None) if degraded else 0.0
    return Detection(
        latency_s=latency,
        recovery_s=recovery,
        degraded=degraded,
        max_mode=int(r.signals["mode"].max()),
        named=named(run, fault["start"]),
    )


def named(run, onset: float) -> str:
    """What the first mode change after ``onset`` blames: a leg, 'IMU', 'robot' (a robot-wide fallback such
    as the envelope or a lost link), or '—' (nothing changed mode)."""
    for e in run.metrics.mode_changes:
        if e["time"] >= onset - 1e-9:
            if e["reason"] == REASONS[WHY_IMU]:
                return "IMU"
            return "robot" if e["reason"] in EVERY_LEG_AT_ONCE else e["leg"]
    return "—"


#: the mode changes that hand every leg over at once: no one leg is named
EVERY_LEG_AT_ONCE = tuple(REASONS[k] for k in (WHY_ENVELOPE, WHY_ALARM, WHY_SPEED, WHY_BODY, WHY_STALE, WHY_STALLED))


def others_ratio(run, base, leg: str = "RM") -> float | None:
    """The worst ratio of another leg's dev_f to the fault-free run's."""
    ratios = [
        run.metrics.dev_f[k]["all"] / base.metrics.dev_f[k]["all"]
        for k in run.metrics.dev_f
        if k != leg and base.metrics.dev_f[k]["all"] > 1e-6
    ]
    return max(ratios) if ratios else None


def others_ratio_after(run, base, fault: dict) -> float | None:
    """`others_ratio` over the window from the fault's end to the run's end: what the recovery, and whatever
    the fault left behind, cost the other legs (dev_f, eq. 23, from the logged F^e and F^d)."""
    r, b = run.result, base.result
    after = r.time >= fault["end"] - 1e-12
    if not after.any():
        return None

    def after_dev(res, i: int) -> float:
        return dev(res.signals["F_e"][after, i] - res.signals["F_d"][after, i], 0.0)

    ratios = []
    for i, leg in enumerate(r.leg_names):
        fault_free = after_dev(b, i)
        if leg != fault.get("leg") and fault_free > 1e-6:
            ratios.append(after_dev(r, i) / fault_free)
    return max(ratios) if ratios else None


def _row(run) -> RunRow:
    """One run's figures over the whole run (the baseline's row)."""
    m = run.metrics
    return RunRow(
        non_finite_commands=m.non_finite_commands,
        commands_beyond_limits=m.commands_beyond_limits,
        guard_trips=m.guard_trips,
        mode_changes=len(m.mode_changes),
        max_abs_roll_deg=m.max_abs_roll_deg,
        max_abs_pitch_deg=m.max_abs_pitch_deg,
        dev_f_RM_N=m.dev_f["RM"]["all"],
        faults_injected=m.faults_injected,
        dev_f_N={leg: d["all"] for leg, d in m.dev_f.items()},
        dev_roll_deg=m.dev_roll_deg["all"],
        completed=True,
    )


def _fault_row(run, fault: dict, base) -> FaultRow:
    """A fault case's row: the run's figures, the fault's detection, the other legs' dev_f against ``base``'s."""
    return FaultRow(
        **dict(_row(run)),
        **dict(detection(run, fault)),
        others_dev_ratio=others_ratio(run, base, fault.get("leg", "")),
        others_dev_ratio_after=others_ratio_after(run, base, fault),
    )


def kill_test(trials: int = 4, seed: int = 11) -> KillTest:
    """Start ``vtfic run`` in a subprocess, SIGKILL it at a random moment, verify what it left.

    The moments are drawn between 0.3 s and the length of one unkilled run of the same command, timed first
    (at least 1 s): a fixed window of 0.3–3 s outlived the run once it got faster (about 1.3 s on the 2-core
    machine), and the trials found runs that had already finished."""
    rng = random.Random(seed)
    counts = {"complete": 0, "incomplete": 0, "corrupt": 0}  # status → runs
    details = []
    command = [sys.executable, "-m", "vtfic.cli", "run", "single-slope", "--set", "run.x_end=1.2", "--out"]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([*command, str(Path(tmp) / "run")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        length = max(1.0, time.perf_counter() - t0)
    for _i in range(trials):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            proc = subprocess.Popen([*command, str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            delay = rng.uniform(0.3, length)
            try:
                proc.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
            rec = load_run(out)
            counts[rec.status] += 1
            details.append(KillTrial(kill_after_s=round(delay, 2), status=rec.status, reason=rec.reason))
    return KillTest(**counts, trials=trials, details=details)


def faults_experiment(
    fast: bool = False, progress: Progress = None, workers: int | None = None, matrix: bool = False
) -> tuple[Faults, dict[str, bytes]]:
    """The table and the fault timelines (figure name → PNG); ``matrix``: every fault in every terrain phase
    (else each fault once, on the upslope)."""
    kinds = FAULT_KINDS
    phases = tuple(PHASE_ONSET) if matrix else ("upslope",)
    keys: list[tuple[str, dict | None]]  # (case name, its fault: None for none)
    specs, keys = [case_spec([])], [("baseline", None)]
    for kind in kinds:
        for ph in phases:
            f = fault_case(kind, PHASE_ONSET[ph])
            specs.append(case_spec([f]))
            keys.append((f"{kind}@{ph}", f))
    failed = fault_case("force-nan", 0.3, duration=10.0)
    specs.append(case_spec([failed]))
    keys.append(("RM force sensor failed", failed))
    dead = fault_case("force-dropout", 0.3, duration=10.0)
    specs.append(case_spec([dead]))
    keys.append(("RM force sensor dead", dead))
    rates = (0.0, 0.1, 0.2)
    jitters = (0, 1, 2)
    presets = ("ic", "vtfic")
    for preset in presets:
        for rate in rates:
            fl = [fault_case("packet-loss", 0.0, 10.0, rate=rate)] if rate else []
            specs.append(case_spec(fl, preset))
            keys.append((f"loss {rate:g} {preset}", None))
        for j in jitters:
            fl = [fault_case("jitter", 0.0, 10.0, max_steps=j)] if j else []
            specs.append(case_spec(fl, preset, {"plant.step_ms": 0.25}))
            keys.append((f"jitter {j} {preset}", None))
    if progress:
        progress(f"faults: {len(specs)} runs")
    runs = dict(zip([k for k, _ in keys], run_many(specs, workers, progress)))
    faults_of = {name: f for name, f in keys if f is not None}
    base = _row(runs["baseline"])
    faulty = {name: _fault_row(runs[name], f, runs["baseline"]) for name, f in faults_of.items()}
    failed_row, dead_row = faulty["RM force sensor failed"], faulty["RM force sensor dead"]
    others = [leg for leg in base.dev_f_N if leg != "RM"]

    def swept(name: str) -> SweepPoint:
        m = runs[name].metrics
        return SweepPoint(dev_f_RM_N=m.dev_f["RM"]["all"], dev_roll_deg=m.dev_roll_deg["all"])

    # the loss rates key by float, the jitters by int: JSON writes "0.1" and "1", as str() did before
    sweeps = Sweeps(
        packet_loss={p: {r: swept(f"loss {r:g} {p}") for r in rates} for p in presets},
        jitter={p: {j: swept(f"jitter {j} {p}") for j in jitters} for p in presets},
    )
    if progress:
        progress("faults: config rejection catalogue")
    config_rejection = run_catalogue()
    if progress:
        progress("faults: SIGKILL test")
    res = Faults(
        cases={"baseline": base, **faulty},
        sweeps=sweeps,
        sensor_dead=SensorDead(
            max_abs_attitude_deg=max(dead_row.max_abs_roll_deg, dead_row.max_abs_pitch_deg),
            worst_mode=dead_row.max_mode,
            other_legs_dev_ratio=dead_row.others_dev_ratio,
        ),
        sensor_failed=SensorFailed(
            completed=True,
            max_abs_attitude_deg=max(failed_row.max_abs_roll_deg, failed_row.max_abs_pitch_deg),
            other_legs_dev_ratio={
                leg: failed_row.dev_f_N[leg] / base.dev_f_N[leg] if base.dev_f_N[leg] > 1e-6 else None for leg in others
            },
        ),
        totals=Totals(
            cases=len(faulty),
            non_finite_commands=sum(r.non_finite_commands for r in faulty.values()),
            commands_beyond_limits=sum(r.commands_beyond_limits for r in faulty.values()),
            all_completed=all(r.completed for r in faulty.values()),
        ),
        config_rejection=config_rejection,
        kill_test=kill_test(trials=2),
    )
    figs = {}
    for name in ("force-nan@upslope", "force-stuck@upslope", "force-dropout@upslope", "imu-nan@upslope"):
        if name in faulty:
            figs[f"faults_timeline_{name.split('@')[0]}.png"] = timeline(runs[name], faults_of[name], faulty[name])
    return res, figs


def timeline(run, fault: dict, row: Detection) -> bytes:
    """Force (true, reading, target), mode, command and roll of the faulty leg, with onset/detection/recovery."""
    r = run.result
    leg = fault.get("leg", "RM")
    t = r.time
    marks = {"onset": fault["start"], "end": fault["end"]}
    if row.latency_s is not None:
        marks["detected"] = fault["start"] + row.latency_s
    if row.recovery_s:
        marks["recovered"] = fault["end"] + row.recovery_s
    reading = np.where(np.isfinite(r.leg("F_sensor", leg)), r.leg("F_sensor", leg), np.nan)
    return plots.panels(
        [
            (
                f"{fault['kind']} on {leg}: force",
                {"$F^e$ (true)": (t, r.leg("F_e", leg)), "reading": (t, reading), "$F^{df}$": (t, r.leg("F_df", leg))},
            ),
            ("mode (0 vtfic, 1 ic, 2 estimated, 3 hold, 4 stop)", {"mode": (t, r.leg("mode", leg))}),
            ("commanded foot velocity [m/s]", {"$\\dot X^c$": (t, r.leg("cmd_velocity", leg))}),
            ("roll [deg]", {"roll": (t, np.degrees(r.body["roll"]))}),
        ],
        "time [s]",
        "",
        vlines=marks,
    )
