"""Single-leg experiments of the paper: FCAC comparison (C8), slope table (C1–C3), literal failure.

Each function runs its simulations and returns ``(results, figures)``: its typed table
(`vtfic.analysis.tables.single_leg`) and {file name → PNG bytes}.  ``fast=True`` shrinks the sweep
for CI (fewer speeds and K values), never the physics.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .. import reference as paper
from ..analysis.metrics import RunMetrics, ratio
from ..analysis.tables.single_leg import FcacCase, FcacComparison, LegMetrics, LiteralFailure, SlopeCell, SlopeTable
from ..control import PRESET_OPTIONS
from ..report import plots
from ..sim.api import run_many
from ..sim.scenario import Scenario, scenario

Progress = Callable[[str], None] | None

SPEEDS = (0.5, 1.0, 1.5, 2.0)
CONTACT_MODELS = ("P1", "P2")
PRESETS = tuple(PRESET_OPTIONS)

#: FCAC cases: name → (form, m, K at the paper's setting)
FCAC_CASES = {
    "none": None,
    "m=0 (relay)": ("power", 0.0, paper.PAPER_K),
    "linear (m=1)": ("power", 1.0, paper.PAPER_K),
    "log": ("log", 1.0, 1.0),
    "quadratic (m=2)": ("power", 2.0, paper.PAPER_K),
    "cubic (m=3)": ("power", 3.0, paper.PAPER_K),
    "m=4": ("power", 4.0, paper.PAPER_K),
}
#: chatter test: more than this many local extrema of F^e in the last second is a limit cycle, not settling
CHATTER_EXTREMA = 10


def _fcac_spec(form: str | None, m: float, K: float, duration: float) -> Scenario:
    # the feed-forward laws themselves: without the safety layer's target check, which would hand a runaway
    # law (m = 4 at the paper's K) to IC's and let it pass for one that settles
    edits = {"run.duration": duration, "control.preset": "ic", "control.options.safety.target_limit": None}
    if form is not None:
        edits["control.options.fcac"] = {"enabled": True, "form": form, "m": m, "K": K}
    return scenario("fcac-step").replace(edits)


def _chatter(run) -> bool:
    """Oscillation (not slow creep) in the last second: count the sign changes of ΔF^e above 1 mN."""
    t, f = run.result.time, run.result.leg("F_e", "RM")
    d = np.diff(f[t >= t[-1] - 1.0])
    d = d[np.abs(d) > 1e-3]
    return bool(np.count_nonzero(np.diff(np.sign(d))) > CHATTER_EXTREMA)


def fcac_comparison(
    fast: bool = False, progress: Progress = None, workers: int | None = None
) -> tuple[FcacComparison, dict]:
    """Claim C8: settling to the 10 % band, target 600 N from zero, each feed-forward.

    Once with the paper's K for every power (the log case has no K in the paper:
    K = 1), and once with K tuned per case: the K on a log grid that settles
    fastest without chatter (at most CHATTER_EXTREMA local extrema of F^e in
    the last second: a limit cycle, not the slow creep of the terrain mode) and
    with no non-finite command.
    """
    duration = 1.5
    grid_n = 5 if fast else 9
    keys: list[tuple[str, float | None]]  # (case, the K tried; None: the paper's)
    specs, keys = [], []
    for name, case in FCAC_CASES.items():
        form, m, K = case if case else (None, 0.0, 0.0)
        specs.append(_fcac_spec(form, m, K, duration))
        keys.append((name, None))
        if case is None:
            continue
        # K whose feed at e = 600 N spans 1e-2 … 1e2 times the error itself
        scale = 600.0 / (np.log1p(600.0) if form == "log" else 600.0**m)
        for k_try in scale * np.logspace(-2, 2, grid_n):
            specs.append(_fcac_spec(form, m, float(k_try), duration))
            keys.append((name, float(k_try)))
    if progress:
        progress(f"fcac: {len(specs)} runs")
    runs = run_many(specs, workers, progress)
    paper_K: dict[str, FcacCase] = {}
    tuned_K: dict[str, FcacCase] = {}
    best: dict[str, tuple[float, float, Any]]  # case → (K, settling [s], run)
    curves_paper, curves_tuned, best = {}, {}, {}
    for (name, k_tried), run in zip(keys, runs):
        chatter = _chatter(run)
        s = run.metrics.settling_s
        if k_tried is None:
            case = FCAC_CASES[name]
            paper_K[name] = FcacCase(
                K=case[2] if case else None, settling_s=s, overshoot_pct=run.metrics.overshoot_pct, chatter=chatter
            )
            curves_paper[name] = (run.result.time, run.result.leg("F_e", "RM"))
            continue
        if chatter or s is None or run.metrics.non_finite_commands:
            continue
        if name not in best or s < best[name][1]:
            best[name] = (k_tried, s, run)
    for name, case in FCAC_CASES.items():
        if case is None:
            tuned_K[name] = paper_K[name]
            curves_tuned[name] = curves_paper[name]
        elif name in best:
            k, s, run = best[name]
            tuned_K[name] = FcacCase(K=k, settling_s=s, overshoot_pct=run.metrics.overshoot_pct, chatter=False)
            curves_tuned[name] = (run.result.time, run.result.leg("F_e", "RM"))
        else:
            tuned_K[name] = FcacCase(K=None, settling_s=None, overshoot_pct=None, chatter=True)
    figs = {
        "fcac_paper_K.png": plots.overlay(
            curves_paper, "time [s]", "$F^e$ [N]", "FCAC step 0 → 600 N, paper's K", 600.0, 60.0
        ),
        "fcac_tuned_K.png": plots.overlay(
            curves_tuned, "time [s]", "$F^e$ [N]", "FCAC step 0 → 600 N, K tuned per case", 600.0, 60.0
        ),
    }
    results = FcacComparison(
        paper_K=paper_K,
        tuned_K=tuned_K,
        duration_s=duration,
        chatter_extrema=CHATTER_EXTREMA,
        paper_fig10_s=paper.FIG10_SETTLING,
        paper_fig11_s=paper.FIG11_SETTLING,
    )
    return results, figs


def _leg_metrics(m: RunMetrics) -> dict:
    """RM's figures of a run's metrics ``m``: the fields of `LegMetrics`."""
    return {
        "dev_f": m.dev_f["RM"],
        "suspension_s": m.suspension_s["RM"],
        "max_pos_err_m": m.max_pos_err_m["RM"],
        "max_abs_cmd_velocity": m.max_abs_cmd_velocity,
    }


def slope_table(fast: bool = False, progress: Progress = None, workers: int | None = None) -> tuple[SlopeTable, dict]:
    """Claims C1–C3 on one leg: every preset × speed × contact model on the single slope, dev_f per phase."""
    speeds = (1.0, 2.0) if fast else SPEEDS
    keys = [(cm, v, name) for cm in CONTACT_MODELS for v in speeds for name in PRESETS]
    specs = [
        scenario("single-slope").replace(
            {"speed": v, "plant.kind": "leg", "plant.contact_model": cm, "control.preset": name}
        )
        for cm, v, name in keys
    ]
    if progress:
        progress(f"single-leg slope table: {len(specs)} runs")
    runs = dict(zip(keys, run_many(specs, workers, progress)))
    figs: dict = {}
    for (cm, v, name), run in runs.items():
        if cm == "P1" and v in (1.0, 2.0) and name in ("ic", "vtfic", "vtfic-ff"):
            tag = f"{name}_{v:g}mps"
            sc = run.scenario
            figs[f"slope_force_{tag}.png"] = plots.force_tracking(
                run.result, "RM", f"single slope, {name}, {v:g} m/s (P1)"
            )
            figs[f"slope_position_{tag}.png"] = plots.foot_position(
                run.result, "RM", sc.plant.k_e, sc.control.target_force, f"single slope, {name}, {v:g} m/s (P1)"
            )
    table: dict[str, dict[float, dict[str, SlopeCell]]] = {}
    for cm in CONTACT_MODELS:
        for v in speeds:
            ic = runs[(cm, v, "ic")].metrics.dev_f["RM"]
            row = {}
            for name in PRESETS:
                m = runs[(cm, v, name)].metrics
                dev_f = m.dev_f["RM"]
                row[name] = SlopeCell(
                    **_leg_metrics(m),
                    non_finite_commands=m.non_finite_commands,
                    ratio_to_ic={ph: ratio(dev_f[ph], ic[ph]) for ph in paper.PHASES},
                )
            table.setdefault(cm, {})[v] = row
    results = SlopeTable(
        speeds=list(speeds),
        presets=list(PRESETS),
        table=table,
        paper_table2={v: {k: dict(zip(paper.PHASES, vals)) for k, vals in d.items()} for v, d in paper.TABLE2.items()},
    )
    return results, figs


def literal_failure(
    fast: bool = False, progress: Progress = None, workers: int | None = None
) -> tuple[LiteralFailure, dict]:
    """The paper-literal FDFE at 1 m/s (P1) beside IC and the foot-path slope alone.

    ``vtfic-paper`` is the paper as printed.  ``foot-path + printed form`` isolates
    the flaw: the printed force form with v_hit0 = v0·sinθ and no feed-through,
    only the slope taken from the foot's own path — F^dis ≈ 0.94·b^e·Ẋ^a, a
    positive velocity feedback.  ``foot-path + relative impact`` shows why the
    relative form is no repair on its own: with the foot-path slope its approach
    speed v0·sinθ − Ẋ^a·cosθ is zero by construction, leaving FCAC to do the work.
    The three run without the safety layer's target check (``safety.target_limit`` null), so that the
    section shows the laws, not the safety layer's hand-over to IC.
    """
    foot_path = {"slope": {"source": "foot-path"}}
    law = {"safety": {"target_limit": None}}
    cases = {
        "ic": ("ic", {}),
        "vtfic-paper": ("vtfic-paper", law),
        "foot-path + printed form": ("vtfic", {**law, "fdfe": {**foot_path, "force_form": "printed"}}),
        "foot-path + relative impact": ("vtfic", {**law, "fdfe": foot_path}),
    }
    rows: dict[str, LegMetrics] = {}
    figs: dict = {}
    specs = [
        scenario("single-slope").replace(
            {"speed": 1.0, "plant.kind": "leg", "control.preset": name, "control.options": options}
        )
        for name, options in cases.values()
    ]
    if progress:
        progress(f"literal failure: {len(specs)} runs")
    for (label, (name, _)), run in zip(cases.items(), run_many(specs, workers, progress)):
        sc = run.scenario
        rows[label] = LegMetrics(**_leg_metrics(run.metrics))
        if name != "ic":
            slug = label.replace(" + ", "_").replace(" ", "-")
            figs[f"literal_force_{slug}.png"] = plots.force_tracking(run.result, "RM", f"{label}, 1 m/s (P1)")
            figs[f"literal_position_{slug}.png"] = plots.foot_position(
                run.result, "RM", sc.plant.k_e, sc.control.target_force, f"{label}, 1 m/s (P1)"
            )
    return LiteralFailure(cases=rows), figs
