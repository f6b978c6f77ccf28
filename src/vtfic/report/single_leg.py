"""Single-leg sections of the reproduction report (Markdown), each from its experiment's typed table
(`vtfic.analysis.tables.single_leg`).  Never runs a simulation."""

from __future__ import annotations

from .. import reference as paper
from ..analysis.tables.single_leg import FcacComparison, LiteralFailure, SlopeTable, StabilityTable
from .markdown import LITERAL_IN_THE_SAFETY_LAYER
from .markdown import cell_text as _f
from .markdown import table as _table


def slope_section(res: SlopeTable) -> str:
    """The single-leg slope table (Markdown): per contact model, RM's dev_f [N] and its ratio to IC per phase,
    speed and preset, with the non-finite commands; then the P1 rows beside the paper's Table 2."""
    lines = [
        "## Single slope, leg RM (claims C1–C3)",
        "",
        "dev_f [N] per phase (eq. 23, true contact force at 1 kHz, against the constant "
        "F^d = 600 N; phases by foot x: flat1 [0, 0.57), upslope [0.57, 0.995), downslope "
        "[0.995, 1.42), flat2 [1.42, 2.42] m). Ratio = preset / IC in the same phase. `recommended`, "
        "`lqr-preview` (`recommended`'s legs) and `oracle` are made for the six-leg robots' P2 contact: on "
        "P1 their FCAC gain exceeds the sampled loop's K_max, and their P1 rows show it "
        "(`vtfic stability --preset recommended`, docs/controller.md).",
        "",
        LITERAL_IN_THE_SAFETY_LAYER,
        "",
    ]
    for cm, by_speed in res.table.items():
        lines.append(f"### Contact model {cm}")
        lines.append("")
        rows: list[list] = []
        for v, row in by_speed.items():
            for name, r in row.items():
                rows.append(
                    [f"{v:g}", name]
                    + [r.dev_f[p] for p in paper.PHASES]
                    + [_f(r.ratio_to_ic[p], ".2f") for p in paper.PHASES]
                    + [r.non_finite_commands]
                )
        lines.append(
            _table(
                ["v0 [m/s]", "preset"]
                + [f"dev_f {p}" for p in paper.PHASES]
                + [f"ratio {p}" for p in paper.PHASES]
                + ["non-finite cmds"],
                rows,
            )
        )
        lines.append("")
    lines += ["### Beside the paper's Table 2 (P1)", ""]
    rows = []
    for v, d in paper.TABLE2.items():
        ours = res.table["P1"].get(v)
        if ours is None:
            continue
        for ours_name in ("ic", "vtfic", "vtfic-ff"):
            paper_vals = d["ic"] if ours_name == "ic" else d["vtfic"]
            rows.append(
                [f"{v:g}", ours_name]
                + [f"{paper_vals[i]:.1f} / {_f(ours[ours_name].dev_f[p])}" for i, p in enumerate(paper.PHASES)]
            )
    lines.append(_table(["v0 [m/s]", "ours (paper: IC or VTFIC)"] + [f"{p}: paper / ours" for p in paper.PHASES], rows))
    lines.append("")
    return "\n".join(lines)


def fcac_section(res: FcacComparison) -> str:
    """The FCAC section (Markdown, claim C8): per feed-forward the paper's settling time [s] beside ours at the
    paper's K (settling [s], overshoot [%], chatter) and at the tuned K (K, settling [s], overshoot [%]); links
    to the two figures."""
    lines = [
        "## FCAC: target 600 N from zero contact force (claim C8)",
        "",
        "Settling time to the 10 % band (±60 N), overshoot in % of the step. Paper's K = 4.5e-5 "
        "for every power (log: K = 1, the paper prints no K); tuned K: fastest settling on a log "
        f"grid without chatter (at most {res.chatter_extrema} local extrema of F^e in the last second).",
        "",
    ]
    paper_map = {
        "none": "6.3 (Fig. 10/11)",
        "linear (m=1)": "2.3 (Fig. 10)",
        "log": "5.0 (Fig. 10)",
        "quadratic (m=2)": "5.4 (Fig. 10) / 2.3 (Fig. 11)",
        "cubic (m=3)": "1.3 (Fig. 11)",
        "m=4": "3.4 (Fig. 11)",
        "m=0 (relay)": "6.3 (Fig. 11)",
    }
    rows = []
    for name, a in res.paper_K.items():
        b = res.tuned_K[name]
        rows.append(
            [
                name,
                paper_map.get(name, "—"),
                _f(a.settling_s, ".3f"),
                a.overshoot_pct,
                a.chatter,
                _f(b.K, ".3g"),
                _f(b.settling_s, ".3f"),
                b.overshoot_pct,
            ]
        )
    lines.append(
        _table(
            [
                "feed-forward",
                "paper settling [s]",
                "ours, paper K: settling [s]",
                "overshoot [%]",
                "chatter",
                "tuned K",
                "tuned: settling [s]",
                "overshoot [%]",
            ],
            rows,
        )
    )
    lines.append("")
    lines.append("![FCAC, paper K](figures/fcac_paper_K.png)\n\n![FCAC, tuned K](figures/fcac_tuned_K.png)\n")
    return "\n".join(lines)


def stability_section(st: StabilityTable) -> str:
    """The stability section (Markdown, claim C9) of `vtfic.analysis.stability.analysis_table`'s table:
    the continuous poles [1/s] and the Popov and circle checks per contact model, then per model, discretisation
    and period [ms] the spectral radius at g = 1, g_max and K_max."""
    lines = [
        "## Stability of the FCAC loop (claim C9)",
        "",
        "The paper's Lyapunov proof (22) is invalid (V̇ is indefinite); in continuous time the loop is "
        "nevertheless stable for every K ≥ 0 (Popov), and the real limit is the sampling.",
        "",
    ]
    for model, poles in st.continuous.items():
        pop = st.popov[model]
        shown = ", ".join(_f(p, ".3f") if isinstance(p, float) else p for p in poles)
        lines.append(
            f"- {model}: continuous poles {shown} "
            f"1/s; Popov holds: {_f(pop.holds)} (q = {pop.q:.3g}), circle: {_f(pop.circle_holds)}"
        )
    lines.append("")
    rows = [
        [
            r.model,
            r.discretisation,
            f"{r.period_s * 1e3:g}",
            _f(r.rho.get(1.0), ".4f"),
            _f(r.g_max, ".4g"),
            _f(r.K_max, ".3g"),
        ]
        for r in st.sampled
    ]
    lines.append(
        _table(
            [
                "contact",
                "discretisation",
                "T [ms]",
                "spectral radius (g = 1)",
                "g_max",
                f"K_max (|e| = {st.error_N:g} N, m = {st.power:g})",
            ],
            rows,
        )
    )
    lines.append("")
    return "\n".join(lines)


def literal_section(res: LiteralFailure) -> str:
    """The paper-literal FDFE section (Markdown): per controller dev_f [N] per phase, the total suspension [s]
    and the largest foot position error [m]; links to the two figures."""
    lines = [
        "## The paper-literal FDFE fails",
        "",
        "Eq. (7) takes the slope of the foot's own path, so with the printed force form "
        "F^dis ≈ 0.94·b^e·Ẋ^a: positive velocity feedback that cancels the terrain damping. At 1 m/s on P1: "
        "`vtfic-paper` is the paper as printed (v0/sinθ, m^e·g·cosθ feed-through): its target force runs "
        "away to kilonewtons and the foot is driven into the terrain; `foot-path + printed form` isolates "
        "the flaw (v0·sinθ, no feed-through, only the slope source left literal) and is worse than IC in "
        "every non-flat phase; `foot-path + relative impact` has an approach speed of zero by construction, "
        "so F^dis ≈ 0 and FCAC alone does the work (compare the `fcac` rows below). These three run without "
        "the safety layer's target check (`safety.target_limit`, 10⁶ N), to show the laws themselves: "
        "with it, the default everywhere else, a leg whose target leaves ±10⁶ N runs IC's law from that "
        "period until its targets are plausible for `safety.recovery_time`.",
        "",
    ]
    rows = [
        [label] + [r.dev_f[p] for p in paper.PHASES] + [_f(r.suspension_s["all"], ".3f"), _f(r.max_pos_err_m, ".3f")]
        for label, r in res.cases.items()
    ]
    lines.append(
        _table(["controller"] + [f"dev_f {p} [N]" for p in paper.PHASES] + ["suspension [s]", "max pos err [m]"], rows)
    )
    lines.append("")
    lines.append(
        "![paper-literal force](figures/literal_force_vtfic-paper.png)\n\n"
        "![paper-literal position](figures/literal_position_vtfic-paper.png)\n"
    )
    return "\n".join(lines)
