"""Six-leg experiments of the paper (Tables 2–4, Figs. 13–14, 17–19, 21–23) on the reduced-order hexapod
or, with ``plant="mujoco"``, on the MuJoCo robot (figure names then start with ``mj_``).

The paper's VTFIC is compared through every preset; claims are judged on the
project's default repair ``vtfic`` (the other variants are shown beside it).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .. import reference as paper
from ..analysis.metrics import largest, mean, ratio
from ..analysis.tables.hexapod import (
    AttitudeRatios,
    MuddyRoad,
    MuddyRow,
    MultiSlope,
    MultiSlopeRatios,
    MultiSlopeRow,
    PaperTable4Row,
    RunSummary,
    SingleSlope,
    SingleSlopeRow,
)
from ..report import plots
from ..sim.api import run_many
from ..sim.scenario import scenario

Progress = Callable[[str], None] | None
#: the paper's presets and, beside them, the project's recommended controller (the claims stay on vtfic);
#: the baselines and the bound are the leaderboard's
PRESETS = ("ic", "fcac", "vtfic-paper", "vtfic", "vtfic-ff", "recommended")
SPEEDS = (0.5, 1.0, 1.5, 2.0)
NO_ATTITUDE = ("ic", "vtfic", "vtfic-ff")


def _summary(run, legs=("RM",)) -> RunSummary:
    """One run's `RunSummary`, its per-leg figures for ``legs``."""
    m = run.metrics
    return RunSummary(
        dev_roll_deg=m.dev_roll_deg,
        dev_pitch_deg=m.dev_pitch_deg,
        max_abs_roll_deg=m.max_abs_roll_deg,
        max_abs_pitch_deg=m.max_abs_pitch_deg,
        non_finite_commands=m.non_finite_commands,
        max_abs_cmd_velocity=m.max_abs_cmd_velocity,
        dev_f={leg: m.dev_f[leg] for leg in legs},
        suspension_s={leg: m.suspension_s[leg] for leg in legs},
        max_pos_err_m={leg: m.max_pos_err_m[leg] for leg in legs},
        target_swing_N={leg: m.target_swing_N[leg] for leg in legs},
        mode_changes=len(m.mode_changes),
        guard_trips=m.guard_trips,
        commands_beyond_limits=m.commands_beyond_limits,
    )


def _slope_row(s: RunSummary, ic: RunSummary) -> SingleSlopeRow:
    """A single-slope row: ``s`` and its ratios to IC's summary ``ic`` at the same speed."""
    return SingleSlopeRow(
        **dict(s),
        ratio_to_ic={ph: ratio(s.dev_f["RM"][ph], ic.dev_f["RM"][ph]) for ph in paper.PHASES},
        attitude_ratio_to_ic=AttitudeRatios(
            roll=ratio(s.dev_roll_deg["all"], ic.dev_roll_deg["all"], 1e-9),
            pitch=ratio(s.dev_pitch_deg["all"], ic.dev_pitch_deg["all"], 1e-9),
        ),
    )


def _plant(plant: str) -> tuple[dict, str]:
    """(scenario edits, figure-name prefix) for a six-leg plant: the reduced hexapod or MuJoCo."""
    return ({"plant.kind": "mujoco"}, "mj_") if plant == "mujoco" else ({}, "")


def single_slope(
    fast: bool = False, progress: Progress = None, workers: int | None = None, plant: str = "hexapod"
) -> tuple[SingleSlope, dict[str, bytes]]:
    """Tables 2 and 3 on a six-leg plant: every preset × speed, plus attitude control off at 1 m/s."""
    speeds = (1.0, 2.0) if fast else SPEEDS
    extra, fig = _plant(plant)
    specs, keys = [], []
    for v in speeds:
        for name in PRESETS:
            specs.append(scenario("single-slope").replace({**extra, "speed": v, "control.preset": name}))
            keys.append((v, name, True))
    for name in NO_ATTITUDE:
        specs.append(
            scenario("single-slope").replace(
                {**extra, "speed": 1.0, "control.preset": name, "control.options.attitude.enabled": False}
            )
        )
        keys.append((1.0, name, False))
    if progress:
        progress(f"six-leg single slope ({plant}): {len(specs)} runs")
    runs = run_many(specs, workers, progress)
    by_key = dict(zip(keys, runs))
    summaries = {key: _summary(run, run.result.leg_names) for key, run in by_key.items()}
    table = {
        v: {name: _slope_row(summaries[(v, name, True)], summaries[(v, "ic", True)]) for name in PRESETS}
        for v in speeds
    }
    figs = {}
    for v in speeds:
        ic, vt = by_key[(v, "ic", True)].result, by_key[(v, "vtfic", True)].result
        x = ic.leg("foot_x", "RM")
        figs[f"{fig}hex_fig17_position_{v:g}mps.png"] = plots.panels(
            [
                (
                    f"RM foot position, {v:g} m/s",
                    {
                        "terrain": (x, ic.leg("terrain_height", "RM")),
                        "ideal ($X^e - F^d/k^e$)": (x, ic.leg("terrain_height", "RM") - 600.0 / 5000.0),
                        "IC": (x, ic.leg("foot_height", "RM")),
                        "VTFIC": (vt.leg("foot_x", "RM"), vt.leg("foot_height", "RM")),
                    },
                )
            ],
            "x [m]",
            "height [m]",
            styles={"terrain": "k-", "ideal ($X^e - F^d/k^e$)": "k:"},
        )
        figs[f"{fig}hex_fig18_force_{v:g}mps.png"] = plots.panels(
            [
                (
                    f"RM foot force, {name}, {v:g} m/s",
                    {
                        "$F^e$": (r.time, r.leg("F_e", "RM")),
                        "$F^{df}$": (r.time, r.leg("F_df", "RM")),
                        "Γ·100 N": (r.time, 100 * r.leg("gamma", "RM")),
                    },
                )
                for name, r in (("IC", ic), ("VTFIC", vt))
            ],
            "time [s]",
            "force [N]",
            hline=600.0,
        )
        figs[f"{fig}hex_forces_{v:g}mps.png"] = plots.panels(
            [
                (
                    f"{leg}, VTFIC, {v:g} m/s",
                    {"$F^e$": (vt.time, vt.leg("F_e", leg)), "target $F^{di}$": (vt.time, vt.leg("F_di", leg))},
                )
                for leg in vt.leg_names
            ],
            "time [s]",
            "force [N]",
            hline=600.0,
        )
        figs[f"{fig}hex_fig19_attitude_{v:g}mps.png"] = plots.panels(
            [
                (
                    f"{a}, {v:g} m/s",
                    {"IC": (ic.time, np.degrees(ic.body[a])), "VTFIC": (vt.time, np.degrees(vt.body[a]))},
                )
                for a in ("roll", "pitch")
            ],
            "time [s]",
            "angle [deg]",
            hline=0.0,
        )
    noatt = {name: by_key[(1.0, name, False)].result for name in NO_ATTITUDE}
    figs[f"{fig}hex_attitude_off_1mps.png"] = plots.panels(
        [("roll, attitude control off, 1 m/s", {n: (r.time, np.degrees(r.body["roll"])) for n, r in noatt.items()})],
        "time [s]",
        "roll [deg]",
        hline=0.0,
    )
    res = SingleSlope(
        speeds=list(speeds),
        presets=list(PRESETS),
        table=table,
        no_attitude={name: summaries[(1.0, name, False)] for name in NO_ATTITUDE},
        paper_table2={v: {k: dict(zip(paper.PHASES, vals)) for k, vals in d.items()} for v, d in paper.TABLE2.items()},
    )
    return res, figs


def muddy_road(
    fast: bool = False, progress: Progress = None, workers: int | None = None, plant: str = "hexapod"
) -> tuple[MuddyRoad, dict[str, bytes]]:
    """Figs. 13–14: VTFIC on the muddy road at 1 m/s with and without the event trigger (and IC)."""
    cases = {"vtfic, trigger on": ("vtfic", True), "vtfic, trigger off": ("vtfic", False), "ic": ("ic", True)}
    extra, fig = _plant(plant)
    specs = [
        scenario("muddy-road").replace({**extra, "control.preset": p, "control.options.fdfe.trigger.enabled": t})
        for p, t in cases.values()
    ]
    if progress:
        progress("muddy road: 3 runs")
    runs = run_many(specs, workers, progress)
    res = MuddyRoad(
        cases={
            label: MuddyRow(
                **dict(_summary(run, run.result.leg_names)),
                max_target_swing_N=largest(run.metrics.target_swing_N.values()),
                mean_dev_f_N=mean(d["all"] for d in run.metrics.dev_f.values()),
            )
            for label, run in zip(cases, runs)
        }
    )
    on, off = runs[0].result, runs[1].result
    figs = {
        f"{fig}hex_fig14_muddy.png": plots.panels(
            [
                (f"RM, {label}", {"$F^e$": (r.time, r.leg("F_e", "RM")), "$F^{df}$": (r.time, r.leg("F_df", "RM"))})
                for label, r in (("trigger on", on), ("trigger off", off))
            ],
            "time [s]",
            "force [N]",
            hline=600.0,
        )
    }
    return res, figs


def _course_row(run, ic: MultiSlopeRow | None = None) -> MultiSlopeRow:
    """A multi-slope row of one run, its ratios to IC's row ``ic`` (to its own figures where ``ic`` is None:
    IC's row itself)."""
    m, r = run.metrics, run.result
    s = _summary(run, r.leg_names)
    mean_dev_f = mean(m.dev_f[leg]["all"] for leg in r.leg_names)
    bump_err = largest(m.max_pos_err_m[leg] for leg in ("RM", "RF", "LM"))
    peak = largest((m.max_abs_roll_deg, m.max_abs_pitch_deg))
    own = (mean_dev_f, peak, bump_err, s.dev_roll_deg["all"], s.dev_pitch_deg["all"])
    ref = (
        own
        if ic is None
        else (
            ic.mean_dev_f_N,
            ic.peak_attitude_deg,
            ic.max_pos_err_bump_legs_m,
            ic.dev_roll_deg["all"],
            ic.dev_pitch_deg["all"],
        )
    )
    q = [ratio(a, b, 1e-9) for a, b in zip(own, ref)]
    return MultiSlopeRow(
        **dict(s),
        mean_dev_f_N=mean_dev_f,
        max_pos_err_bump_legs_m=bump_err,
        max_abs_force_error_N=float(np.max(np.abs(r.signals["F_e"] - 650.0))),
        max_suspension_s=max(m.suspension_s[leg]["all"] for leg in r.leg_names),
        peak_attitude_deg=peak,
        ratio_to_ic=MultiSlopeRatios(
            mean_dev_f_N=q[0],
            peak_attitude_deg=q[1],
            max_pos_err_bump_legs_m=q[2],
            dev_roll_deg=q[3],
            dev_pitch_deg=q[4],
        ),
    )


def multi_slope(
    fast: bool = False, progress: Progress = None, workers: int | None = None, plant: str = "hexapod"
) -> tuple[MultiSlope, dict[str, bytes]]:
    """Table 4, Figs. 21–23: the multi-slope course at 1 m/s, F^d = 650 N, every preset."""
    extra, fig = _plant(plant)
    specs = [scenario("multi-slope").replace({**extra, "control.preset": name}) for name in PRESETS]
    if progress:
        progress(f"multi-slope: {len(specs)} runs")
    runs = run_many(specs, workers, progress)
    by = dict(zip(PRESETS, runs))
    ic = _course_row(by["ic"])
    table = {name: ic if name == "ic" else _course_row(run, ic) for name, run in by.items()}
    ic_r, vt_r = by["ic"].result, by["vtfic"].result
    figs = {
        f"{fig}hex_fig21_positions.png": plots.panels(
            [
                (
                    f"{leg} foot position",
                    {
                        "terrain": (r.leg("foot_x", leg), r.leg("terrain_height", leg)),
                        "IC": (ic_r.leg("foot_x", leg), ic_r.leg("foot_height", leg)),
                        "VTFIC": (vt_r.leg("foot_x", leg), vt_r.leg("foot_height", leg)),
                    },
                )
                for leg in ("RM", "RF", "LM")
                for r in (ic_r,)
            ],
            "x [m]",
            "height [m]",
            styles={"terrain": "k-"},
        ),
        f"{fig}hex_fig22_forces.png": plots.panels(
            [
                (name, {leg: (r.time, r.leg("F_e", leg)) for leg in r.leg_names})
                for name, r in (("IC", ic_r), ("VTFIC", vt_r))
            ],
            "time [s]",
            "$F^e$ [N]",
            hline=650.0,
        ),
        f"{fig}hex_fig23_attitude.png": plots.panels(
            [
                (a, {"IC": (ic_r.time, np.degrees(ic_r.body[a])), "VTFIC": (vt_r.time, np.degrees(vt_r.body[a]))})
                for a in ("roll", "pitch")
            ],
            "time [s]",
            "angle [deg]",
            hline=0.0,
        ),
    }
    return MultiSlope(table=table, paper_table4={k: PaperTable4Row(**row) for k, row in paper.TABLE4.items()}), figs
