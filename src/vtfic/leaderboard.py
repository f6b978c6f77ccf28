"""``vtfic leaderboard``: every preset on a family of terrains, through the sweep engine (docs/leaderboard.md).

Each terrain family is one sweep (:mod:`vtfic.sweep`) whose grid holds the presets, so every preset
meets exactly the same terrains, seeds and speeds; the random family is one sweep per draw for the
same reason.  The leaderboard reads the sweeps' rows back and aggregates them per plant and preset.

Ranking: the **score** of a preset on a plant is the geometric mean over the terrains of
(dev_f_mean + 1 N) / (IC's dev_f_mean + 1 N), with dev_f_mean the mean of the six legs' force
deviation over the whole run; lower is better, IC scores 1.  The 1 N keeps a quiet terrain (a flat
road where both are near 0 N) from deciding the rank.  The paper's reported VTFIC is a fixed row with
the numbers it printed (RM's phases on the single slope at 1 and 2 m/s, Table 2; the multi-slope mean
force deviation, Table 4); it has no score, since it printed nothing else.  The **gap to oracle** is
the same geometric mean against the ``oracle`` preset instead of IC (the reduced plant only: there the
oracle's terrain is exact).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import reference as paper
from .io import write_atomic, write_json

PRESETS = ("ic", "ic-adaptive", "skyhook", "lqr-preview", "fcac", "vtfic", "vtfic-ff", "dob", "recommended", "oracle")
#: the bound holds only where the foot is a point: on MuJoCo the ff form does not model the leg's response
#: (docs/controller.md, "The bound `oracle`")
BOUND_PLANTS = ("hexapod",)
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
    import yaml

    from .sim.scenario import scenario

    data = scenario(family["scenario"]).model_dump(mode="json")
    data.update(name=f"leaderboard-{family['id']}", terrain=family["terrain"])
    path = folder / f"{family['id']}.yaml"
    write_atomic(path, yaml.safe_dump(data, sort_keys=False))
    return str(path)


def _spec(family: dict, plant: str, presets: tuple[str, ...], base: str):
    from .sweep import SweepSpec

    # pydantic checks plant (a Literal) at run time; its __init__ signature, as mypy reads it, wants the Literal
    return SweepSpec(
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
) -> dict:
    """Run (or resume: each family is a resumable sweep) the leaderboard into ``out``; returns its results,
    also written as ``leaderboard.json`` and ``leaderboard.md``.  ``only``: these families' ids alone."""
    if "ic" not in presets:
        from .validation import ConfigError

        raise ConfigError(f"presets = {list(presets)}: must include 'ic', the score's reference")
    from . import sweep

    out = Path(out)
    t0 = time.perf_counter()
    res: dict = {
        "fast": fast,
        "presets": list(presets),
        "plants": {},
        "unsafe_deg": UNSAFE_DEG,
        "score": f"geometric mean over terrains of (dev_f_mean + {FLOOR_N:g} N) / (IC's + {FLOOR_N:g} N)",
    }
    for plant in plants:
        terrains: dict = {}
        here = tuple(p for p in presets if p != "oracle" or plant in BOUND_PLANTS)
        for fam in (f for f in families(fast) if only is None or f["id"] in only):
            spec = _spec(fam, plant, here, _scenario_file(fam, out / "scenarios"))
            sweep.run(spec, out / plant / fam["id"], workers)
            for row in _rows(out / plant / fam["id"] / "runs.csv"):
                key = {k: row[k] for k in fam["grid"]}
                name = fam["label"](key)
                entry = terrains.setdefault(
                    name, {"family": fam["id"], "robustness": fam.get("robustness", False), "presets": {}}
                )
                entry["presets"][row["control.preset"]] = {k: row.get(k) for k in spec.metrics} | {
                    "status": row["status"]
                }
            if progress:
                progress(f"leaderboard {plant}: {fam['id']} done")
        table = _table(terrains, here)
        safe = [p for p in ranking(table) if not table[p]["unsafe_runs"] and table[p]["score"] is not None]
        res["plants"][plant] = {
            "terrains": terrains,
            "table": table,
            "ranking": ranking(table),
            "best": next((p for p in safe if p != "oracle"), None),
        }
        if GOAL_PRESET in here:
            res["plants"][plant]["goals"] = goals(terrains, res["plants"][plant]["table"], GOAL_PRESET)
    res["paper"] = paper_row()
    res["wall_s"] = time.perf_counter() - t0
    write_json(out / "leaderboard.json", res)
    from .report.leaderboard import markdown

    write_atomic(out / "leaderboard.md", markdown(res))
    return res


def _mean(values: list) -> float | None:
    return float(np.mean(values)) if values else None


def _table(terrains: dict, presets: tuple[str, ...]) -> dict:
    """Per preset: the score and the columns aggregated over the (non-robustness) terrains."""
    main = {n: t for n, t in terrains.items() if not t["robustness"]}
    robust = {n: t for n, t in terrains.items() if t["robustness"]}
    table = {}
    for p in presets:

        def values(key, pool=main, p=p):
            return [
                t["presets"][p].get(key)
                for t in pool.values()
                if p in t["presets"] and t["presets"][p].get(key) is not None
            ]

        ratios = _ratios(main, p, "ic")
        gap = _ratios(main, p, "oracle")
        slope2 = main.get("single slope 2 m/s", {}).get("presets", {}).get(p, {})
        slope1 = main.get("single slope 1 m/s", {}).get("presets", {}).get(p, {})
        table[p] = {
            "score": float(math.exp(np.mean(np.log(ratios)))) if ratios else None,
            "dev_f_mean_N": _mean(values("summary.dev_f_mean_N")),
            "dev_f_front_N": _mean(values("summary.dev_f_front_N")),
            "dev_f_hind_N": _mean(values("summary.dev_f_hind_N")),
            "RM_1mps": [slope1.get(f"dev_f.RM.{ph}") for ph in paper.PHASES],
            "RM_2mps": [slope2.get(f"dev_f.RM.{ph}") for ph in paper.PHASES],
            "dev_roll_deg": _mean(values("dev_roll_deg.all")),
            "dev_pitch_deg": _mean(values("dev_pitch_deg.all")),
            "peak_attitude_deg": max(values("summary.peak_attitude_deg"), default=None),
            "rms_heave_acc": _mean(values("summary.rms_heave_acc")),
            "liftoff_s": max(values("summary.liftoff_s"), default=None),
            "stroke_max_m": max(values("summary.stroke_max_m"), default=None),
            "stroke_end_s": _sum_or_none(values("summary.stroke_end_s")),
            "rms_cmd_acc": _mean(values("summary.rms_cmd_acc")),
            "power_abs_J": _mean(values("summary.power_abs_J")),
            "guard_trips": int(np.sum(values("guard_trips"))),
            "robust_dev_f_mean_N": _mean(values("summary.dev_f_mean_N", robust)),
            "oracle_gap": float(math.exp(np.mean(np.log(gap)))) if gap else None,
            "unsafe_runs": unsafe_runs(terrains, p),
        }
    return table


def _sum_or_none(v: list) -> float | None:
    return float(np.sum(v)) if v else None


def _ratios(terrains: dict, preset: str, reference: str) -> list[float]:
    """(dev_f + 1 N)/(the reference's + 1 N) on every terrain where both ran."""
    key = "summary.dev_f_mean_N"
    return [
        (t["presets"][preset][key] + FLOOR_N) / (t["presets"][reference][key] + FLOOR_N)
        for t in terrains.values()
        if preset in t["presets"]
        and reference in t["presets"]
        and t["presets"][preset].get(key) is not None
        and t["presets"][reference].get(key) is not None
    ]


UNSAFE_DEG = 5.0  # [deg] a run whose peak roll or pitch exceeds this is unsafe (issue 25)


def unsafe_runs(terrains: dict, preset: str) -> list[str]:
    """The terrains (every one, the robustness family's too) on which ``preset``'s peak attitude exceeded
    :data:`UNSAFE_DEG`, each with its peak."""
    out = []
    for name, t in terrains.items():
        peak = t["presets"].get(preset, {}).get("summary.peak_attitude_deg")
        if peak is not None and peak > UNSAFE_DEG:
            out.append(f"{name} {peak:.1f}°")
    return out


def ranking(table: dict) -> list[str]:
    """The presets in the leaderboard's order: those without an unsafe run by score, then the unsafe ones by
    score (never "best", whatever their score)."""
    return sorted(
        table, key=lambda p: (bool(table[p]["unsafe_runs"]), table[p]["score"] is None, table[p]["score"] or 0.0)
    )


GOAL_PRESET = "recommended"
ATTITUDE_MARGIN_DEG = 0.5  # [deg] how far the goal lets its peak attitude exceed IC's
ORACLE_GAP_GOAL = 1.5


GOAL_TEXT = {
    "beats_ic": "below IC in every non-flat phase of every terrain",
    "attitude": f"peak attitude within {ATTITUDE_MARGIN_DEG:g}° of IC's",
    "quiet": "no guard trips, no mode changes",
    "paper": "below the paper's printed VTFIC (Table 2 at 1 and 2 m/s, Table 4)",
    "oracle": f"within {ORACLE_GAP_GOAL:g}× of the oracle's dev_f",
}


def goals(terrains: dict, table: dict, preset: str) -> dict:
    """issue 11's goals for ``preset`` on one plant, each {"goal": GOAL_TEXT's line, "met": bool,
    "misses": [what missed, with figures]}.

    * ``beats_ic``: below IC's dev_f in every non-flat phase (RM's upslope and downslope on the single
      slope, where the phases are defined) and the six-leg mean elsewhere, on every terrain but the
      robustness family's;
    * ``attitude``: its peak attitude at most ATTITUDE_MARGIN_DEG above IC's on each of them;
    * ``quiet``: no guard trips and no mode changes on them (all fault-free);
    * ``paper``: below the paper's printed VTFIC in every phase of Table 2 at 1 and 2 m/s, and below
      Table 4's mean force deviation on the multi-slope course;
    * ``oracle``: the gap to ``oracle`` (the score's geometric mean of dev_f ratios) at most
      ORACLE_GAP_GOAL, where the oracle ran."""
    out = {k: {"goal": text, "met": True, "misses": []} for k, text in GOAL_TEXT.items()}

    def miss(key, text):
        out[key]["met"] = False
        out[key]["misses"].append(text)

    for name, t in terrains.items():
        if t["robustness"] or preset not in t["presets"] or "ic" not in t["presets"]:
            continue
        me, ic = t["presets"][preset], t["presets"]["ic"]
        keys = (
            [f"dev_f.RM.{ph}" for ph in ("upslope", "downslope")]
            if t["family"] == "single-slope"
            else ["summary.dev_f_mean_N"]
        )
        for k in keys:
            if me.get(k) is not None and ic.get(k) is not None and not me[k] < ic[k]:
                miss("beats_ic", f"{name}: {k} {me[k]:.1f} N ≥ IC's {ic[k]:.1f} N")
        a, b = me.get("summary.peak_attitude_deg"), ic.get("summary.peak_attitude_deg")
        if a is not None and b is not None and a > b + ATTITUDE_MARGIN_DEG:
            miss("attitude", f"{name}: peak {a:.2f}° > IC's {b:.2f}° + {ATTITUDE_MARGIN_DEG:g}°")
        for k, what in (("guard_trips", "guard trips"), ("summary.mode_changes", "mode changes")):
            if me.get(k):
                miss("quiet", f"{name}: {int(me[k])} {what} (IC: {int(ic.get(k) or 0)})")
    for speed in (1.0, 2.0):
        ours = table[preset][f"RM_{speed:g}mps"]
        for ph, mine, printed in zip(paper.PHASES, ours, paper.TABLE2[speed]["vtfic"]):
            if mine is not None and not mine < printed:
                miss("paper", f"single slope {speed:g} m/s, RM {ph}: {mine:.1f} N ≥ the paper's {printed:g} N")
    multi = terrains.get("multi-slope course", {}).get("presets", {}).get(preset, {}).get("summary.dev_f_mean_N")
    if multi is not None and not multi < paper.TABLE4["vtfic"]["dev_f_N"]:
        miss("paper", f"multi-slope mean dev_f {multi:.1f} N ≥ the paper's {paper.TABLE4['vtfic']['dev_f_N']:g} N")
    gap = table[preset].get("oracle_gap")
    if gap is None:
        out["oracle"].update(met=None, misses=["no oracle on this plant"])
    elif gap > ORACLE_GAP_GOAL:
        miss("oracle", f"gap to oracle {gap:.2f} > {ORACLE_GAP_GOAL:g}")
    return out


def paper_row() -> dict:
    """The paper's printed VTFIC row: RM's force deviation dev_f [N] per phase (flat1, upslope, downslope,
    flat2) on the single slope at 1 and 2 m/s (Table 2) and the six legs' mean dev_f [N] on the multi-slope
    course (Table 4)."""
    return {
        "RM_1mps": list(paper.TABLE2[1.0]["vtfic"]),
        "RM_2mps": list(paper.TABLE2[2.0]["vtfic"]),
        "multi_slope_dev_f_N": paper.TABLE4["vtfic"]["dev_f_N"],
    }
