"""The redundancy experiment (``vtfic experiment redundancy``): the body monitor's calibration, its fault
cases and its false-detection sweep, on one six-leg plant.

* `calibrate` — the noise levels of the five residuals: their peaks over the fault-free
  calibration runs (`CALIBRATION`), with the floors of `FLOORS`.  These are what
  ``vtfic.sim.scenario.REDUNDANCY`` holds; ``tests/test_redundancy.py`` re-measures them.
* `fault_cases` — RM's force sensor dead from 0.3 s, a 200 N bias on each leg, a 500 N/s drift on
  RM, a 2° IMU roll bias and a 0.6 m/s² accelerometer bias (≈ 220 N of weight), all on the single slope
  at 1 m/s with ``vtfic``: when the fault is detected, what is named, and what it costs the other legs.
* `false_detections` — every fault-free run of a set of presets over the built-in six-leg
  scenarios at 0.5–2 m/s and ISO 8608 roads A–E with five seeds: alarms, envelope activations, the
  largest residual [noise levels] and the peak attitude.

Docs: ``docs/redundancy.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

from ..analysis.metrics import MonitorCounts, largest, ratio, rounded
from ..analysis.tables.faults import (
    FalseDetectionRow,
    FalseDetections,
    MonitorFaultRow,
    MonitorRow,
    NoiseLevels,
    Redundancy,
)
from ..control.compiled import REASONS, WHY_ALARM, WHY_DEAD, WHY_FORCE_LOST, WHY_IMU, WHY_STUCK, WHY_WRONG
from ..control.presets import PRESET_OPTIONS
from ..control.redundancy import RESIDUALS
from ..interfaces import LEGS, MODE_NAMES
from ..sim.api import run_batch, run_many
from ..sim.scenario import Scenario, scenario

Progress = Callable[[str], None] | None

#: the noise levels' parameter names, in the order of RESIDUALS
NOISE_KEYS = ("noise_heave", "noise_pitch", "noise_roll", "noise_attitude", "noise_attitude")
#: floors of the noise levels, so an ideal plant's zero residual does not make every reading a fault: what a
#: real sensor set resolves (1 % of a leg's 600 N share; about that share on a 0.6 m arm) and, for the
#: attitude, 0.29°: the angle against the integral of its own axis's gyro rate leaves out the Euler-rate
#: coupling (β̇ = ω_y·cos α − ω_z·sin α; the yaw rate is not measured), about 2 mrad at 10° of roll
FLOORS = {"noise_heave": 6.0, "noise_pitch": 4.0, "noise_roll": 4.0, "noise_attitude": 0.005}
#: fault-free runs the noise levels are taken from (the paper's scenarios and one rough road, at 1 and 2
#: m/s, with vtfic and ic); everything else the sweep runs is validation
CALIBRATION: tuple[tuple[str, dict[str, Any]], ...] = (
    ("single-slope", {}),
    ("multi-slope", {}),
    ("muddy-road", {}),
    ("iso8608-road", {"terrain.road_class": "C", "seed": 1}),
)
CALIBRATION_SPEEDS = (1.0, 2.0)
CALIBRATION_PRESETS = ("vtfic", "ic")
SCENARIOS = ("flat", "single-slope", "multi-slope", "muddy-road", "force-step", "fcac-step", "iso8608-road")
SPEEDS = (0.5, 1.0, 1.5, 2.0)
ROAD_CLASSES = ("A", "B", "C", "D", "E")
SEEDS = (1, 2, 3, 4, 5)
FAULT_ONSET = 0.3  # [s]


def _unit_noise(plant: str) -> dict:
    """Edits that make every residual read in its own units and keep the monitor from acting (the plant's
    filter stays)."""
    return {
        "plant.kind": plant,
        "control.options.redundancy.noise_heave": 1.0,
        "control.options.redundancy.noise_pitch": 1.0,
        "control.options.redundancy.noise_roll": 1.0,
        "control.options.redundancy.noise_attitude": 1e-3,
        "control.options.redundancy.cusum_threshold": 1e6,
        "control.options.envelope.enabled": False,
    }


def calibrate(plant: str = "hexapod", workers: int | None = None, progress: Progress = None) -> NoiseLevels:
    """The noise levels (`NOISE_KEYS`) from the calibration runs: peak residual, floored, two digits up."""
    specs = [
        scenario(name).replace({**_unit_noise(plant), "speed": v, "control.preset": preset, **edits})
        for name, edits in CALIBRATION
        for v in CALIBRATION_SPEEDS
        for preset in CALIBRATION_PRESETS
    ]
    runs = run_batch(specs, workers, progress) if plant == "hexapod" else run_many(specs, workers, progress)
    peak = {k: 0.0 for k in FLOORS}
    for run in runs:
        for res, key in zip(RESIDUALS, NOISE_KEYS):
            value = cast(MonitorCounts, run.metrics.monitor).peak_residuals[res] * (
                1e-3 if key == "noise_attitude" else 1
            )
            peak[key] = max(peak[key], value)
    return NoiseLevels(**{k: _round_up(max(v, FLOORS[k])) for k, v in peak.items()})


def _round_up(x: float) -> float:
    """x rounded up to two significant digits."""
    scale = 10.0 ** (math.floor(math.log10(x)) - 1)
    return math.ceil(x / scale - 1e-9) * scale


def _spec(plant: str, faults: list, preset: str = "vtfic", **edits) -> Scenario:
    return scenario("single-slope").replace(
        {"plant.kind": plant, "speed": 1.0, "control.preset": preset, "faults": faults, **edits}
    )


def _found(run, onset: float, reasons: tuple[str, ...]) -> tuple[float | None, str | None]:
    """(latency [s], what was named) of the first mode change after onset for one of ``reasons``."""
    for e in run.metrics.mode_changes:
        if e["time"] >= onset - 1e-9 and e["reason"] in reasons:
            return round(e["time"] - onset, 4), ("IMU" if e["reason"] in IMU else e["leg"])
    return None, None


#: the mode changes that name a leg's force sensor, and the IMU
WRONG = tuple(REASONS[k] for k in (WHY_WRONG, WHY_DEAD, WHY_FORCE_LOST, WHY_STUCK))
IMU = (REASONS[WHY_IMU],)


def fault_cases(
    plant: str = "hexapod", workers: int | None = None, progress: Progress = None
) -> dict[str, MonitorFaultRow | MonitorRow]:
    """Detection latency, isolation and effect of the issue's fault cases (see the module docstring), by case
    name; the ``baseline`` (no fault) is a plain `MonitorRow`."""
    cases: dict[str, tuple[list, str, tuple]] = {"baseline": ([], "", ())}
    end = 10.0
    cases["RM force sensor dead"] = (
        [{"kind": "force-dropout", "leg": "RM", "start": FAULT_ONSET, "end": end}],
        "RM",
        WRONG,
    )
    for leg in LEGS:
        cases[f"200 N bias {leg}"] = (
            [{"kind": "force-bias", "leg": leg, "bias": 200.0, "start": FAULT_ONSET, "end": end}],
            leg,
            WRONG,
        )
    cases["500 N/s drift RM"] = (
        [{"kind": "force-drift", "leg": "RM", "rate": 500.0, "start": FAULT_ONSET, "end": end}],
        "RM",
        WRONG,
    )
    cases["2° IMU roll bias"] = ([{"kind": "imu-bias", "roll_deg": 2.0, "start": FAULT_ONSET, "end": end}], "IMU", IMU)
    cases["0.6 m/s² accelerometer bias"] = (
        [{"kind": "imu-bias", "roll_deg": 0.0, "heave": 0.6, "start": FAULT_ONSET, "end": end}],
        "IMU",
        IMU,
    )
    names = list(cases)
    runs = dict(zip(names, run_many([_spec(plant, cases[n][0]) for n in names], workers, progress)))
    base = runs["baseline"].metrics
    out: dict[str, MonitorFaultRow | MonitorRow] = {}
    for name in names:
        run = runs[name]
        m = run.metrics
        row = MonitorRow(
            monitor=cast(MonitorCounts, run.metrics.monitor),  # six legs: the monitor ran
            mode_changes=len(m.mode_changes),
            peak_attitude_deg=largest((m.max_abs_roll_deg, m.max_abs_pitch_deg)),
            guard_trips=m.guard_trips,
        )
        if name == "baseline":
            out[name] = row
            continue
        faulty, expected, reasons = cases[name]
        latency, named = _found(run, FAULT_ONSET, reasons)
        others = [leg for leg in LEGS if leg != faulty[0].get("leg")]
        out[name] = MonitorFaultRow(
            **dict(row),
            latency_s=latency,
            named=named,
            expected=expected,
            isolated=named == expected,
            other_legs_dev_ratio={
                leg: rounded(ratio(m.dev_f[leg]["all"], base.dev_f[leg]["all"]))
                for leg in others
                if ratio(m.dev_f[leg]["all"], base.dev_f[leg]["all"]) is not None
            },
            max_mode=max((e["to"] for e in m.mode_changes), key=_severity, default="vtfic"),
        )
    return out


def _severity(mode: str) -> int:
    return MODE_NAMES.index(mode)


#: the mode-change reasons of the monitor's own findings (the envelope's is counted apart)
MONITOR_REASONS = tuple(REASONS[k] for k in (WHY_WRONG, WHY_IMU, WHY_ALARM))


def acted(run) -> int:
    """How many of the monitor's alarms changed a mode: the distinct times of mode changes for the monitor's
    own reasons (`MONITOR_REASONS`; an alarm that hands every leg to IC logs six changes at one time)."""
    return len({e["time"] for e in run.metrics.mode_changes if e["reason"] in MONITOR_REASONS})


def false_detection_specs(
    plant: str, presets: tuple[str, ...], speeds=SPEEDS, classes=ROAD_CLASSES, seeds=SEEDS, scenarios=SCENARIOS
) -> list[tuple[str, Scenario]]:
    """(label, scenario) of every fault-free run the sweep makes."""
    out = []
    for preset in presets:
        for v in speeds:
            for name in scenarios:
                if name == "iso8608-road":
                    for c in classes:
                        for seed in seeds:
                            out.append(
                                (
                                    f"{name} {c}{seed} {preset} {v:g}",
                                    scenario(name).replace(
                                        {
                                            "plant.kind": plant,
                                            "speed": v,
                                            "seed": seed,
                                            "terrain.road_class": c,
                                            "control.preset": preset,
                                        }
                                    ),
                                )
                            )
                else:
                    out.append(
                        (
                            f"{name} {preset} {v:g}",
                            scenario(name).replace({"plant.kind": plant, "speed": v, "control.preset": preset}),
                        )
                    )
    return out


def false_detections(
    plant: str = "hexapod",
    presets: tuple[str, ...] = ("vtfic", "ic"),
    workers: int | None = None,
    progress: Progress = None,
    **grid,
) -> FalseDetections:
    """The fault-free sweep: per run, the monitor's alarms and envelope activations; totals and the margins."""
    labelled = false_detection_specs(plant, presets, **grid)
    specs = [s for _, s in labelled]
    runs = run_batch(specs, workers, progress) if plant == "hexapod" else run_many(specs, workers, progress)
    rows = {}
    for (label, _), run in zip(labelled, runs):
        m = run.metrics
        mon = cast(MonitorCounts, m.monitor)  # six legs: the monitor ran
        rows[label] = FalseDetectionRow(
            detections=mon.detections,
            acted=acted(run),
            envelope=mon.envelope,
            peak_residual=max(mon.peak_residuals.values()),
            peak_attitude_deg=rounded(largest((m.max_abs_roll_deg, m.max_abs_pitch_deg))),
            mode_changes=len(m.mode_changes),
        )
    return FalseDetections(
        runs=len(rows),
        detections=sum(r.detections for r in rows.values()),
        acted=sum(r.acted for r in rows.values()),
        envelope=sum(r.envelope for r in rows.values()),
        runs_with_detections=sorted(k for k, r in rows.items() if r.detections),
        runs_with_envelope=sorted(k for k, r in rows.items() if r.envelope),
        peak_residual=max(r.peak_residual for r in rows.values()),
        peak_attitude_deg=largest(r.peak_attitude_deg for r in rows.values()),
        rows=rows,
    )


def redundancy_experiment(
    fast: bool = False, progress: Progress = None, workers: int | None = None, plant: str = "hexapod"
) -> tuple[Redundancy, dict[str, bytes]]:
    """Calibration check, fault cases and the false-detection sweep (``fast``: 1 and 2 m/s, classes C–E, one
    seed, ``vtfic`` and ``ic``; else every preset, 0.5–2 m/s, A–E × 5 seeds); no figures."""
    calibration = calibrate(plant, workers, progress)
    cases = fault_cases(plant, workers, progress)
    presets: tuple[str, ...]
    if fast:
        grid = {"speeds": (1.0, 2.0), "classes": ("C", "E"), "seeds": (1,)}
        presets = ("vtfic", "ic")
    else:
        grid = {}
        presets = tuple(p for p in PRESET_OPTIONS if not (p == "oracle" and plant == "mujoco"))
    res = Redundancy(
        plant=plant,
        calibration=calibration,
        cases=cases,
        false_detections=false_detections(plant, presets, workers, progress, **grid),
    )
    return res, {}
