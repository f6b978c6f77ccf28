"""The six-leg sections of the reproduction report (Markdown): single slope, muddy road, multi-slope course,
on either six-leg plant, each from its experiment's typed table (`vtfic.analysis.tables.hexapod`).
Never runs a simulation."""

from __future__ import annotations

from .. import reference as paper
from ..analysis.tables.hexapod import MuddyRoad, MultiSlope, SingleSlope
from .markdown import LITERAL_IN_THE_SAFETY_LAYER, PLANT_TEXT
from .markdown import cell_text as _f
from .markdown import plant_title as _title
from .markdown import table as _table


def hex_single_slope_section(res: SingleSlope, plant: str = "hexapod") -> str:
    """The six-leg single-slope section (Markdown) on ``plant`` (``hexapod`` or ``mujoco``): RM's dev_f [N] and
    ratio to IC per phase, speed and preset, beside the paper's Table 2; the attitude [deg] (Table 3); the runs
    without attitude control; links to the figures."""
    fig, text = PLANT_TEXT[plant]
    lines = [
        f"## {_title(plant)}, single slope (Tables 2 and 3, Figs. 17–19)",
        "",
        f"{text}, slope 0.3 m wide on RM's track. dev_f of RM [N] per phase (phases by RM's foot x); "
        "ratio = preset/IC.",
        "",
    ]
    if "vtfic-paper" in res.presets:
        lines += [LITERAL_IN_THE_SAFETY_LAYER, ""]
    rows: list[list] = []
    for v, row in res.table.items():
        for name in res.presets:
            r = row[name]
            d, q = r.dev_f["RM"], r.ratio_to_ic
            rows.append([f"{v:g}", name] + [d[p] for p in paper.PHASES] + [_f(q[p], ".2f") for p in paper.PHASES])
    lines.append(
        _table(
            ["v0 [m/s]", "preset"] + [f"dev_f {p}" for p in paper.PHASES] + [f"ratio {p}" for p in paper.PHASES], rows
        )
    )
    lines += ["", "### Beside the paper's Table 2", ""]
    rows = []
    for v, theirs in res.paper_table2.items():
        ours = res.table.get(v)
        if ours:
            for name, pk in (("ic", "ic"), ("vtfic", "vtfic"), ("vtfic-ff", "vtfic"), ("recommended", "vtfic")):
                rows.append(
                    [f"{v:g}", name] + [f"{theirs[pk][p]:.1f} / {_f(ours[name].dev_f['RM'][p])}" for p in paper.PHASES]
                )
    lines.append(_table(["v0 [m/s]", "ours (paper: IC or VTFIC)"] + [f"{p}: paper / ours" for p in paper.PHASES], rows))
    t3 = paper.TABLE3_TEXT
    lines += [
        "",
        "### Body attitude (Table 3; its body is lost — the paper's text: IC dev_α ≥ "
        f"{t3['ic_dev_min_deg']}° (max {t3['ic_dev_max_deg']}°), VTFIC < {t3['vtfic_dev_max_deg']}°; "
        f"IC beyond ±{t3['ic_peak_deg']}°, VTFIC within ±{t3['vtfic_peak_deg']}°)",
        "",
    ]
    rows = []
    for v, row in res.table.items():
        for name in res.presets:
            r = row[name]
            rows.append(
                [
                    f"{v:g}",
                    name,
                    _f(r.dev_roll_deg["all"], ".3f"),
                    _f(r.dev_pitch_deg["all"], ".3f"),
                    _f(r.max_abs_roll_deg, ".3f"),
                    _f(r.max_abs_pitch_deg, ".3f"),
                    _f(r.attitude_ratio_to_ic.roll, ".2f"),
                    r.non_finite_commands,
                ]
            )
    lines.append(
        _table(
            [
                "v0 [m/s]",
                "preset",
                "dev roll [deg]",
                "dev pitch [deg]",
                "max |roll| [deg]",
                "max |pitch| [deg]",
                "roll ratio",
                "non-finite cmds",
            ],
            rows,
        )
    )
    lines += [
        "",
        "### Attitude control off (1 m/s)",
        "",
        "Without the attitude controller the body's heave, pitch and roll are neutral modes "
        "(docs/equations.md §3): any net impulse of the target modifications shifts the pose.",
        "",
    ]
    rows = [
        [
            name,
            r.dev_f["RM"]["upslope"],
            r.dev_f["RM"]["downslope"],
            r.dev_f["RM"]["flat2"],
            _f(r.max_abs_roll_deg, ".3f"),
            _f(r.dev_roll_deg["all"], ".3f"),
        ]
        for name, r in res.no_attitude.items()
    ]
    lines.append(
        _table(
            ["preset", "dev_f upslope", "dev_f downslope", "dev_f flat2", "max |roll| [deg]", "dev roll [deg]"], rows
        )
    )
    lines.append("")
    for v in res.speeds:
        lines.append(f"![RM position {v:g} m/s](figures/{fig}hex_fig17_position_{v:g}mps.png)\n")
        lines.append(f"![RM force {v:g} m/s](figures/{fig}hex_fig18_force_{v:g}mps.png)\n")
        lines.append(f"![six legs' forces {v:g} m/s](figures/{fig}hex_forces_{v:g}mps.png)\n")
        lines.append(f"![attitude {v:g} m/s](figures/{fig}hex_fig19_attitude_{v:g}mps.png)\n")
    lines.append(f"![attitude control off](figures/{fig}hex_attitude_off_1mps.png)\n")
    return "\n".join(lines)


def muddy_section(res: MuddyRoad, plant: str = "hexapod") -> str:
    """The muddy-road section (Markdown) on ``plant``: per controller the target-force swings [N] (worst leg and
    RM), the mean dev_f of the six legs [N] and the largest roll [deg]; a link to the figure."""
    fig = PLANT_TEXT[plant][0]
    lines = [
        f"## {_title(plant)}, muddy road (Figs. 13–14)",
        "",
        "Soft ground with small stones (seeded), 1 m/s. Target swing = max − min of F^df; the paper reports "
        f"±{paper.FIG14_SWING_N:g} N without the trigger and small swings with it.",
        "",
    ]
    rows = [
        [label, r.max_target_swing_N, r.target_swing_N["RM"], r.mean_dev_f_N, _f(r.max_abs_roll_deg, ".2f")]
        for label, r in res.cases.items()
    ]
    lines.append(
        _table(
            [
                "controller",
                "max target swing [N]",
                "RM target swing [N]",
                "mean dev_f (6 legs) [N]",
                "max |roll| [deg]",
            ],
            rows,
        )
    )
    lines.append(f"\n![muddy road](figures/{fig}hex_fig14_muddy.png)\n")
    return "\n".join(lines)


def multi_section(res: MultiSlope, plant: str = "hexapod") -> str:
    """The multi-slope section (Markdown) on ``plant``: per preset, and for the paper's Table 4, the attitude
    deviations and peak [deg], the force deviation [N], the bump legs' foot error [m], the force error [N], the
    suspension [s] and the ratios to IC; links to the figures."""
    fig = PLANT_TEXT[plant][0]
    lines = [
        f"## {_title(plant)}, multi-slope course (Table 4, Figs. 21–23)",
        "",
        "1 m/s, F^d = 650 N (m = 397.6 kg); bumps on RM (12 cm), RF (7 cm), LM (12 cm) — the paper does not "
        "say which bump has which height. dev over the whole run; force dev = mean of the six legs' dev_f.",
        "",
    ]
    if "vtfic-paper" in res.table:
        lines += [LITERAL_IN_THE_SAFETY_LAYER, ""]
    rows = []
    for name, r in res.table.items():
        q = r.ratio_to_ic
        rows.append(
            [
                name,
                _f(r.dev_roll_deg["all"], ".3f"),
                _f(r.dev_pitch_deg["all"], ".3f"),
                r.mean_dev_f_N,
                _f(r.peak_attitude_deg, ".2f"),
                _f(r.max_pos_err_bump_legs_m, ".4f"),
                r.max_abs_force_error_N,
                _f(r.max_suspension_s, ".3f"),
                _f(q.mean_dev_f_N, ".2f"),
                _f(q.peak_attitude_deg, ".2f"),
            ]
        )
    ic = res.paper_table4["ic"]
    for name in ("ic", "vtfic"):
        t = res.paper_table4[name]
        rows.append(
            [
                f"paper {name}",
                _f(t.dev_roll_deg, ".2f"),
                _f(t.dev_pitch_deg, ".2f"),
                t.dev_f_N,
                _f(t.peak_attitude_deg, ".2f"),
                _f(t.max_pos_err_m, ".4f"),
                "—",
                "—",
                _f(t.dev_f_N / ic.dev_f_N, ".2f"),
                _f(t.peak_attitude_deg / ic.peak_attitude_deg, ".2f"),
            ]
        )
    lines.append(
        _table(
            [
                "preset",
                "dev roll [deg]",
                "dev pitch [deg]",
                "force dev [N]",
                "peak attitude [deg]",
                "max foot Z err RM/RF/LM [m]",
                "max |F^e − F^d| [N]",
                "max suspension [s]",
                "force ratio",
                "peak ratio",
            ],
            rows,
        )
    )
    lines.append(
        f"\n![positions](figures/{fig}hex_fig21_positions.png)\n\n![forces](figures/{fig}hex_fig22_forces.png)"
        f"\n\n![attitude](figures/{fig}hex_fig23_attitude.png)\n"
    )
    return "\n".join(lines)
