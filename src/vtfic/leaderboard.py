"""``vtfic leaderboard``: every preset on a family of terrains, through the sweep engine (docs/leaderboard.md).

Each terrain family is one sweep (`vtfic.sweep`) whose grid holds the presets, so every preset
meets exactly the same terrains, seeds and speeds; the random family is one sweep per draw for the
same reason.  The leaderboard reads the sweeps' rows back and aggregates them per plant and preset.

Ranking: the **score** of a preset on a plant is the geometric mean over the terrains of
(dev_f_mean + 1 N) / (IC's dev_f_mean + 1 N), with dev_f_mean the mean of the six legs' force
deviation over the whole run; lower is better, IC scores 1.  The 1 N keeps a quiet terrain (a flat
road where both are near 0 N) from deciding the rank.  The paper's reported VTFIC is a fixed row with
the numbers it printed (RM's phases on the single slope at 1 and 2 m/s, Table 2; the multi-slope mean
force deviation, Table 4); it has no score, since it printed nothing else.  The **gap to oracle** is
the same geometric mean against each plant's bound instead of IC: on the reduced plant the ``oracle``
preset (its terrain is exact), on MuJoCo the stored MuJoCo bound (`vtfic.bound`, a clairvoyant
optimiser's best found, on the terrains it was run on: `vtfic.bound.STANDARD`).
"""

from __future__ import annotations

import csv
import importlib.util
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml

from . import bound as bounds
from . import reference as paper
from . import sweep
from .analysis.tables.leaderboard import (
    BoundRow,
    Goal,
    Goals,
    Leaderboard,
    PaperRow,
    PlantBoard,
    PresetRow,
    Terrain,
)
from .io import write_atomic, write_json
from .report.leaderboard import markdown
from .sim.scenario import scenario
from .validation import ConfigError

#: the built-in presets, and the controllers of the API that vtfic ships and ranks: preview-mpc where its
#: solver is installed (the mpc extra; it plans without the forward sensor, which the leaderboard does not mount)
PRESETS = (
    "ic",
    "ic-adaptive",
    "skyhook",
    "lqr-preview",
    "fcac",
    "vtfic",
    "vtfic-ff",
    "dob",
    "recommended",
    "oracle",
) + (("preview-mpc",) if importlib.util.find_spec("osqp") is not None else ())
#: the bound holds only where the foot is a point: on MuJoCo the ff form does not model the leg's response
#: (docs/controller.md, "The bound `oracle`")
BOUND_PLANTS = ("hexapod",)
#: the MuJoCo bound's figures in a terrain's presets, beside the presets' own (`mujoco_bound`)
MUJOCO_BOUND = "mujoco-bound"
SUMMARY = (
    "dev_f_mean_N",
    "dev_f_front_N",
    "dev_f_hind_N",
    "peak_attitude_deg",
    "rms_heave_acc",
    "liftoff_s",
    "stroke_max_m",
    "stroke_end_s",
    "rms_cmd_acc",
    "power_abs_J",
    "mode_changes",
)
BASE_METRICS = [f"summary.{k}" for k in SUMMARY] + ["dev_roll_deg.all", "dev_pitch_deg.all", "guard_trips"]
RM_PHASES = [f"dev_f.RM.{ph}" for ph in paper.PHASES]
FLOOR_N = 1.0  # [N] added to dev_f before the ratio of the score
RANDOM_SEED = 2026


def families(fast: bool) -> list[dict]:
    """The terrain families: each a sweep spec without its preset grid, and the keys that name a terrain."""
    speeds = [1.0, 2.0] if fast else [0.5, 1.0, 1.5, 2.0]
    classes = ["A", "C", "E"] if fast else ["A", "B", "C", "D", "E"]
    seeds = [1] if fast else [1, 2, 3, 4, 5]
    out = [
        {
            "id": "single-slope",
            "scenario": "single-slope",
            "grid": {"speed": speeds},
            "metrics": RM_PHASES,
            "label": lambda v: f"single slope {v['speed']:g} m/s",
        },
        {"id": "multi-slope", "scenario": "multi-slope", "grid": {}, "label": lambda v: "multi-slope course"},
        {"id": "muddy-road", "scenario": "muddy-road", "grid": {}, "label": lambda v: "muddy road"},
        {
            "id": "iso8608",
            "scenario": "iso8608-road",
            "set": {"run.x_end": 3.0 if fast else 6.0},
            "grid": {"terrain.road_class": classes, "seed": seeds},
            "label": lambda v: f"ISO 8608 class {v['terrain.road_class']} seed {v['seed']}",
        },
        {
            "id": "robustness",
            "scenario": "single-slope",
            "grid": {"plant.k_e": [2500.0, 10000.0], "plant.b_e": [2000.0, 8000.0]},
            "metrics": RM_PHASES,
            "label": lambda v: f"single slope 1 m/s, ground k^e {v['plant.k_e']:g}, b^e {v['plant.b_e']:g}",
            "robustness": True,
        },
        {
            "id": "latency",
            "scenario": "single-slope",
            "grid": {},
            "metrics": RM_PHASES,
            "robustness": True,
            "set": {"faults": [{"kind": "packet-delay", "start": 0.0, "end": 1e3, "delay_ms": 1.0}]},
            "label": lambda v: "single slope 1 m/s, one period of sensor latency",
        },
        {
            "id": "force-noise",
            "scenario": "single-slope",
            "grid": {},
            "metrics": RM_PHASES,
            "robustness": True,
            "set": {"faults": [{"kind": "force-noise", "start": 0.0, "end": 1e3, "leg": "all", "std": 30.0}]},
            "label": lambda v: "single slope 1 m/s, force noise σ = 30 N on every leg",
        },
    ]
    rng = np.random.default_rng(RANDOM_SEED)
    for k in range(4 if fast else 12):  # random slopes and bumps: heights, lengths and speeds drawn once
        kind = "ridge" if k % 2 == 0 else "cosine"
        height, length, speed = rng.uniform(0.03, 0.15), rng.uniform(0.3, 1.2), rng.uniform(0.5, 2.0)
        terrain = {
            "kind": kind,
            "start": 0.5,
            "length": round(float(length), 3),
            "height": round(float(height), 3),
            **({"base_radius": 0.1, "apex_radius": 0.05} if kind == "ridge" else {}),
        }
        out.append(
            {
                "id": f"random-{k}",
                "scenario": "flat",
                "grid": {},
                "terrain": terrain,
                "set": {"speed": round(float(speed), 2), "run.x_end": 0.5 + round(float(length), 3) + 1.0},
                "label": (
                    lambda v, d=(kind, height, length, speed): (
                        f"random {'bump' if d[0] == 'cosine' else 'ridge'} {100 * d[1]:.0f} cm × "
                        f"{d[2]:.2f} m at {d[3]:.2f} m/s"
                    )
                ),
            }
        )
    return out


def _scenario_file(family: dict, folder: Path) -> str:
    """A family's base scenario: a built-in name, or (a drawn terrain) a YAML file written into ``folder``:
    a terrain of another kind cannot be set key by key over the built-in one's."""
    if "terrain" not in family:
        return family["scenario"]
    data = scenario(family["scenario"]).model_dump(mode="json")
    data.update(name=f"leaderboard-{family['id']}", terrain=family["terrain"])
    path = folder / f"{family['id']}.yaml"
    write_atomic(path, yaml.safe_dump(data, sort_keys=False))
    return str(path)


def _spec(family: dict, plant: str, presets: tuple[str, ...], base: str) -> sweep.SweepSpec:
    # pydantic checks plant (a Literal) at run time; its __init__ signature, as mypy reads it, wants the Literal
    return sweep.SweepSpec(
        scenario=base,
        plant=plant,  # type: ignore[arg-type]
        set=family.get("set", {}),
        grid={**family["grid"], "control.preset": list(presets)},
        metrics=BASE_METRICS + family.get("metrics", []),
        chunk=256,
    )


def _rows(path: Path) -> list[dict]:
    def num(v: str):
        try:
            return float(v)
        except ValueError:
            return v if v != "" else None

    with open(path) as fh:
        return [{k: num(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def run(
    out: Path,
    plants: tuple[str, ...] = ("hexapod",),
    fast: bool = False,
    workers: int | None = None,
    presets: tuple[str, ...] = PRESETS,
    progress: Callable[[str], None] | None = None,
    only: tuple[str, ...] | None = None,
) -> Leaderboard:
    """Run (or resume: each family is a resumable sweep) the leaderboard into ``out``; returns its results,
    also written as ``leaderboard.json`` and ``leaderboard.md``.  ``only``: these families' ids alone."""
    if "ic" not in presets:
        raise ConfigError(f"presets = {list(presets)}: must include 'ic', the score's reference")
    out = Path(out)
    t0 = time.perf_counter()
    boards: dict[str, PlantBoard] = {}
    for plant in plants:
        terrains: dict[str, Terrain] = {}
        here = tuple(p for p in presets if p != "oracle" or plant in BOUND_PLANTS)
        chosen = [f for f in families(fast) if only is None or f["id"] in only]
        specs = [_spec(fam, plant, here, _scenario_file(fam, out / "scenarios")) for fam in chosen]
        if progress:
            progress(f"leaderboard {plant}: {len(chosen)} families in one batch")
        # the plant's families in one batch (sweep.run_together): one after another each left a core idle
        sweep.run_together([(spec, out / plant / fam["id"]) for fam, spec in zip(chosen, specs)], workers)
        for fam, spec in zip(chosen, specs):
            for row in _rows(out / plant / fam["id"] / "runs.csv"):
                key = {k: row[k] for k in fam["grid"]}
                name = fam["label"](key)
                if name not in terrains:
                    terrains[name] = Terrain(family=fam["id"], robustness=fam.get("robustness", False), presets={})
                terrains[name].presets[row["control.preset"]] = {k: row.get(k) for k in spec.metrics} | {
                    "status": row["status"]
                }
            if progress:
                progress(f"leaderboard {plant}: {fam['id']} done")
        bound = oracle_bound(terrains) if plant in BOUND_PLANTS else mujoco_bound(terrains)
        table = _table(terrains, here, bound.reference)
        order = ranking(table)
        safe = [p for p in order if not table[p].unsafe_runs and table[p].score is not None]
        boards[plant] = PlantBoard(
            terrains=terrains,
            table=table,
            ranking=order,
            best=next((p for p in safe if p != "oracle"), None),
            goals=goals(terrains, table, GOAL_PRESET) if GOAL_PRESET in here else None,
            bound=bound,
        )
    res = Leaderboard(
        fast=fast,
        presets=list(presets),
        plants=boards,
        unsafe_deg=UNSAFE_DEG,
        score=f"geometric mean over terrains of (dev_f_mean + {FLOOR_N:g} N) / (IC's + {FLOOR_N:g} N)",
        paper=paper_row(),
        wall_s=time.perf_counter() - t0,
    )
    write_json(out / "leaderboard.json", res.to_json())
    write_atomic(out / "leaderboard.md", markdown(res))
    return res


def _mean(values: list) -> float | None:
    return float(np.mean(values)) if values else None


def _rm_phases(terrains: dict[str, Terrain], speed: float, preset: str) -> list[float | None]:
    """``preset``'s RM dev_f [N] per phase (`vtfic.reference.PHASES`) on the single slope at ``speed`` [m/s]."""
    slope = terrains.get(f"single slope {speed:g} m/s")
    return [_cell(slope, preset, f"dev_f.RM.{ph}") for ph in paper.PHASES]


def _cell(terrain: Terrain | None, preset: str, path: str) -> float | None:
    """``preset``'s figure on ``terrain`` (`Terrain.metric`); None also where there is no such terrain."""
    return None if terrain is None else terrain.metric(preset, path)


def oracle_bound(terrains: dict[str, Terrain]) -> BoundRow:
    """The reduced plant's bound: the ``oracle`` preset, on every terrain it ran on."""
    return BoundRow(
        reference="oracle",
        source="the oracle preset (the exact terrain ahead; docs/controller.md)",
        terrains=[n for n, t in terrains.items() if not t.robustness and "oracle" in t.presets],
        stale=[],
        RM_1mps=_rm_phases(terrains, 1.0, "oracle"),
        RM_2mps=_rm_phases(terrains, 2.0, "oracle"),
    )


def mujoco_bound(terrains: dict[str, Terrain]) -> BoundRow:
    """MuJoCo's bound: the stored bounds (`vtfic.bound`) of these terrains whose scenario is
    unchanged, put into each terrain's presets as `MUJOCO_BOUND`."""
    fresh, stale = bounds.current(set(terrains))
    for label, res in fresh.items():
        b = res["bound"]
        terrains[label].presets[MUJOCO_BOUND] = {
            "summary.dev_f_mean_N": b["dev_f_mean_N"],
            "summary.peak_attitude_deg": b["peak_attitude_deg"],
            **{f"dev_f.RM.{ph}": v for ph, v in b["dev_f_RM_N"].items()},
            "status": "bound",
        }
    return BoundRow(
        reference=MUJOCO_BOUND,
        source="the MuJoCo bound (vtfic bound --standard: a clairvoyant optimiser's best found; docs/bound.md)",
        terrains=sorted(fresh),
        stale=sorted(stale),
        RM_1mps=_rm_phases(terrains, 1.0, MUJOCO_BOUND),
        RM_2mps=_rm_phases(terrains, 2.0, MUJOCO_BOUND),
    )


def _table(terrains: dict[str, Terrain], presets: tuple[str, ...], bound: str) -> dict[str, PresetRow]:
    """Per preset: the score and the columns aggregated over the (non-robustness) terrains, and the gap to the
    plant's ``bound`` (a key of the terrains' presets)."""
    main = {n: t for n, t in terrains.items() if not t.robustness}
    robust = {n: t for n, t in terrains.items() if t.robustness}
    table = {}
    for p in presets:

        def values(path: str, pool: dict[str, Terrain] = main, p: str = p) -> list[float]:
            return [v for t in pool.values() if (v := t.metric(p, path)) is not None]

        ratios = _ratios(main, p, "ic")
        gap = _ratios(main, p, bound)
        table[p] = PresetRow(
            score=float(math.exp(np.mean(np.log(ratios)))) if ratios else None,
            dev_f_mean_N=_mean(values("summary.dev_f_mean_N")),
            dev_f_front_N=_mean(values("summary.dev_f_front_N")),
            dev_f_hind_N=_mean(values("summary.dev_f_hind_N")),
            RM_1mps=_rm_phases(main, 1.0, p),
            RM_2mps=_rm_phases(main, 2.0, p),
            dev_roll_deg=_mean(values("dev_roll_deg.all")),
            dev_pitch_deg=_mean(values("dev_pitch_deg.all")),
            peak_attitude_deg=max(values("summary.peak_attitude_deg"), default=None),
            rms_heave_acc=_mean(values("summary.rms_heave_acc")),
            liftoff_s=max(values("summary.liftoff_s"), default=None),
            stroke_max_m=max(values("summary.stroke_max_m"), default=None),
            stroke_end_s=_sum_or_none(values("summary.stroke_end_s")),
            rms_cmd_acc=_mean(values("summary.rms_cmd_acc")),
            power_abs_J=_mean(values("summary.power_abs_J")),
            guard_trips=int(np.sum(values("guard_trips"))),
            robust_dev_f_mean_N=_mean(values("summary.dev_f_mean_N", robust)),
            oracle_gap=float(math.exp(np.mean(np.log(gap)))) if gap and p != bound else None,
            unsafe_runs=unsafe_runs(terrains, p),
        )
    return table


def _sum_or_none(v: list) -> float | None:
    return float(np.sum(v)) if v else None


def _ratios(terrains: dict[str, Terrain], preset: str, reference: str) -> list[float]:
    """(dev_f + 1 N)/(the reference's + 1 N) on every terrain where both ran."""
    path = "summary.dev_f_mean_N"
    return [
        (mine + FLOOR_N) / (ref + FLOOR_N)
        for t in terrains.values()
        if (mine := t.metric(preset, path)) is not None and (ref := t.metric(reference, path)) is not None
    ]


UNSAFE_DEG = 5.0  # [deg] a run whose peak roll or pitch exceeds this is unsafe (issue 25)


def unsafe_runs(terrains: dict[str, Terrain], preset: str) -> list[str]:
    """The terrains (every one, the robustness family's too) on which ``preset``'s peak attitude exceeded
    `UNSAFE_DEG`, each with its peak [deg]."""
    out = []
    for name, t in terrains.items():
        peak = t.metric(preset, "summary.peak_attitude_deg")
        if peak is not None and peak > UNSAFE_DEG:
            out.append(f"{name} {peak:.1f}°")
    return out


def ranking(table: dict[str, PresetRow]) -> list[str]:
    """The presets in the leaderboard's order: those without an unsafe run by score, then the unsafe ones by
    score (never "best", whatever their score)."""
    return sorted(table, key=lambda p: (bool(table[p].unsafe_runs), table[p].score is None, table[p].score or 0.0))


GOAL_PRESET = "recommended"
ATTITUDE_MARGIN_DEG = 0.5  # [deg] how far the goal lets its peak attitude exceed IC's
BOUND_GAP_GOAL = 1.5


GOAL_TEXT = {
    "beats_ic": "below IC in every non-flat phase of every terrain",
    "attitude": f"peak attitude within {ATTITUDE_MARGIN_DEG:g}° of IC's",
    "quiet": "no guard trips, no mode changes",
    "paper": "below the paper's printed VTFIC (Table 2 at 1 and 2 m/s, Table 4)",
    "oracle": f"within {BOUND_GAP_GOAL:g}× of the plant's bound's dev_f (oracle; on MuJoCo the MuJoCo bound)",
}


def goals(terrains: dict[str, Terrain], table: dict[str, PresetRow], preset: str) -> Goals:
    """issue 11's goals for ``preset`` on one plant, each with GOAL_TEXT's line, whether it is met and what
    missed, with figures.

    * ``beats_ic``: below IC's dev_f in every non-flat phase (RM's upslope and downslope on the single
      slope, where the phases are defined) and the six-leg mean elsewhere, on every terrain but the
      robustness family's;
    * ``attitude``: its peak attitude at most ATTITUDE_MARGIN_DEG above IC's on each of them;
    * ``quiet``: no guard trips and no mode changes on them (all fault-free);
    * ``paper``: below the paper's printed VTFIC in every phase of Table 2 at 1 and 2 m/s, and below
      Table 4's mean force deviation on the multi-slope course;
    * ``oracle``: the gap to the plant's bound (the score's geometric mean of dev_f ratios, over the terrains
      where the bound ran) at most BOUND_GAP_GOAL."""

    def goal(key: str) -> Goal:
        return Goal(goal=GOAL_TEXT[key], met=True, misses=[])

    out = Goals(
        beats_ic=goal("beats_ic"),
        attitude=goal("attitude"),
        quiet=goal("quiet"),
        paper=goal("paper"),
        oracle=goal("oracle"),
    )

    def miss(g: Goal, text: str) -> None:
        g.met = False
        g.misses.append(text)

    for name, t in terrains.items():
        if t.robustness or preset not in t.presets or "ic" not in t.presets:
            continue
        paths = (
            [f"dev_f.RM.{ph}" for ph in ("upslope", "downslope")]
            if t.family == "single-slope"
            else ["summary.dev_f_mean_N"]
        )
        for path in paths:
            mine, ic = t.metric(preset, path), t.metric("ic", path)
            if mine is not None and ic is not None and not mine < ic:
                miss(out.beats_ic, f"{name}: {path} {mine:.1f} N ≥ IC's {ic:.1f} N")
        a, b = t.metric(preset, "summary.peak_attitude_deg"), t.metric("ic", "summary.peak_attitude_deg")
        if a is not None and b is not None and a > b + ATTITUDE_MARGIN_DEG:
            miss(out.attitude, f"{name}: peak {a:.2f}° > IC's {b:.2f}° + {ATTITUDE_MARGIN_DEG:g}°")
        for path, what in (("guard_trips", "guard trips"), ("summary.mode_changes", "mode changes")):
            count = t.metric(preset, path)
            if count:
                miss(out.quiet, f"{name}: {int(count)} {what} (IC: {int(t.metric('ic', path) or 0)})")
    row = table[preset]
    for speed, ours in ((1.0, row.RM_1mps), (2.0, row.RM_2mps)):
        for ph, mine, printed in zip(paper.PHASES, ours, paper.TABLE2[speed]["vtfic"]):
            if mine is not None and not mine < printed:
                miss(out.paper, f"single slope {speed:g} m/s, RM {ph}: {mine:.1f} N ≥ the paper's {printed:g} N")
    multi = _cell(terrains.get("multi-slope course"), preset, "summary.dev_f_mean_N")
    if multi is not None and not multi < paper.TABLE4["vtfic"]["dev_f_N"]:
        miss(out.paper, f"multi-slope mean dev_f {multi:.1f} N ≥ the paper's {paper.TABLE4['vtfic']['dev_f_N']:g} N")
    if row.oracle_gap is None:
        out.oracle.met, out.oracle.misses = None, ["no bound on this plant's terrains"]
    elif row.oracle_gap > BOUND_GAP_GOAL:
        miss(out.oracle, f"gap to the bound {row.oracle_gap:.2f} > {BOUND_GAP_GOAL:g}")
    return out


def paper_row() -> PaperRow:
    """The paper's printed VTFIC row: RM's force deviation dev_f [N] per phase (flat1, upslope, downslope,
    flat2) on the single slope at 1 and 2 m/s (Table 2) and the six legs' mean dev_f [N] on the multi-slope
    course (Table 4)."""
    return PaperRow(
        RM_1mps=list(paper.TABLE2[1.0]["vtfic"]),
        RM_2mps=list(paper.TABLE2[2.0]["vtfic"]),
        multi_slope_dev_f_N=paper.TABLE4["vtfic"]["dev_f_N"],
    )
