"""The reproduction report: report.md, report.html (self-contained), results.json, figures/.

Never runs a simulation: it formats the experiments' results.  Every number in
the tables comes from ``results`` and is written to results.json as well.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

from .. import reference as paper
from ..analysis.verdict import Verdict
from ..interfaces import MODE_NAMES
from ..io import write_atomic, write_json
from . import single_leg as sl
from .single_leg import _f, _table

CLAIMS_HEADING = "Claims of the paper (C1–C11)"


def _claims_intro(mujoco: bool) -> str:
    return (
        "Judged on the six-leg reduced-order plant with the project's default repair `vtfic` "
        "(single-leg results for C8–C9). The rules are in `src/vtfic/experiments/claims.py`."
        + (
            " The MuJoCo columns apply the same rules to the same experiments on the 3D robot "
            "(C8–C9 are single-leg and analytical: not run there)."
            if mujoco
            else ""
        )
    )


def claims_section(verdicts: list[Verdict], mujoco: list[Verdict] | None = None) -> str:
    """report.md's claims section: one table row per :class:`~vtfic.experiments.claims.Verdict`, with the
    MuJoCo robot's result and verdict beside the reduced plant's when ``mujoco`` is given."""
    lines = [f"## {CLAIMS_HEADING}", "", _claims_intro(mujoco is not None), ""]
    if mujoco is None:
        lines.append(
            _table(
                ["id", "claim", "paper", "ours", "verdict", "why"],
                [[v.id, v.claim, v.paper, v.ours, f"**{v.verdict}**", v.why] for v in verdicts],
            )
        )
    else:
        mj = {v.id: v for v in mujoco}
        lines.append(
            _table(
                [
                    "id",
                    "claim",
                    "paper",
                    "ours (reduced)",
                    "verdict (reduced)",
                    "ours (MuJoCo)",
                    "verdict (MuJoCo)",
                    "why (reduced)",
                ],
                [
                    [
                        v.id,
                        v.claim,
                        v.paper,
                        v.ours,
                        f"**{v.verdict}**",
                        mj[v.id].ours if v.id in mj else "not run (single-leg / analysis)",
                        f"**{mj[v.id].verdict}**" if v.id in mj else "—",
                        v.why,
                    ]
                    for v in verdicts
                ],
            )
        )
    lines.append("")
    return "\n".join(lines)


def claims_table(verdicts: list[Verdict], mujoco: list[Verdict] | None = None) -> dict:
    """The claims table of report.html (:mod:`vtfic.report.page`): per claim its verdict on each plant and
    the anchor of the section with the evidence (the experiment's results key)."""
    mj = {v.id: v for v in mujoco or []}
    out = []
    for v in verdicts:
        cells: list[dict[str, Any]] = [{"ours": v.ours, "verdict": v.verdict, "evidence": v.evidence}]
        if mujoco is not None:
            m = mj.get(v.id)
            cells.append(
                {"ours": m.ours, "verdict": m.verdict, "evidence": mujoco_key(m.evidence)}
                if m
                else {"ours": "not run (single-leg / analysis)", "verdict": None, "evidence": v.evidence}
            )
        out.append({"id": v.id, "claim": v.claim, "paper": v.paper, "why": v.why, "cells": cells})
    return {
        "heading": CLAIMS_HEADING,
        "intro": _claims_intro(mujoco is not None),
        "rows": out,
        "columns": ["ours (reduced)", "ours (MuJoCo)"] if mujoco is not None else ["ours"],
    }


def stored_verdicts(results: dict, key: str) -> list[Verdict] | None:
    """The verdicts results.json stores under ``key`` (``claims``, ``mujoco_claims``), or None."""
    rows = results.get(key)
    return [Verdict.from_dict(r) for r in rows] if rows else None


def mujoco_key(key: str) -> str:
    """The results key of a six-leg experiment's MuJoCo run (``hexapod_single_slope`` → ``mujoco_single_slope``)."""
    return "mujoco_" + key.removeprefix("hexapod_")


PLANT_TEXT = {
    "hexapod": (
        "",
        "Reduced-order hexapod (l = 1.2 m, m = 6·F^d/g = 367 kg, I_roll = 70, I_pitch = 125 kg·m², "
        "spring-damper contact k^e = 5000 N/m, b^e = 4000 N·s/m, 50 Hz leg actuators, attitude control)",
    ),
    "mujoco": (
        "mj_",
        "MuJoCo robot (docs/mujoco.md: six inverted Stewart legs of six cylinders, tendon struts, "
        "PD cylinder servos, soft ground as a passive k^e/b^e slide per wheel, wheels driven at v0, "
        "same controller and attitude control)",
    ),
}


def _title(plant: str) -> str:
    return "MuJoCo" if plant == "mujoco" else "Six-leg robot"


def hex_single_slope_section(res: dict, plant: str = "hexapod") -> str:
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
    rows = []
    for v, row in res["table"].items():
        for name in res["presets"]:
            r = row[name]
            d, q = r["dev_f"]["RM"], r["ratio_to_ic"]
            rows.append(
                [f"{float(v):g}", name] + [d[p] for p in paper.PHASES] + [_f(q[p], ".2f") for p in paper.PHASES]
            )
    lines.append(
        _table(
            ["v0 [m/s]", "preset"] + [f"dev_f {p}" for p in paper.PHASES] + [f"ratio {p}" for p in paper.PHASES], rows
        )
    )
    lines += ["", "### Beside the paper's Table 2", ""]
    rows = []
    for v, d in paper.TABLE2.items():
        ours = res["table"].get(str(v))
        if ours:
            for name, pk in (("ic", "ic"), ("vtfic", "vtfic"), ("vtfic-ff", "vtfic"), ("recommended", "vtfic")):
                rows.append(
                    [f"{v:g}", name]
                    + [f"{d[pk][i]:.1f} / {_f(ours[name]['dev_f']['RM'][p])}" for i, p in enumerate(paper.PHASES)]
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
    for v, row in res["table"].items():
        for name in res["presets"]:
            r = row[name]
            rows.append(
                [
                    f"{float(v):g}",
                    name,
                    _f(r["dev_roll_deg"]["all"], ".3f"),
                    _f(r["dev_pitch_deg"]["all"], ".3f"),
                    _f(r["max_abs_roll_deg"], ".3f"),
                    _f(r["max_abs_pitch_deg"], ".3f"),
                    _f(r["attitude_ratio_to_ic"]["roll"], ".2f"),
                    r["non_finite_commands"],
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
            r["dev_f"]["RM"]["upslope"],
            r["dev_f"]["RM"]["downslope"],
            r["dev_f"]["RM"]["flat2"],
            _f(r["max_abs_roll_deg"], ".3f"),
            _f(r["dev_roll_deg"]["all"], ".3f"),
        ]
        for name, r in res["no_attitude"].items()
    ]
    lines.append(
        _table(
            ["preset", "dev_f upslope", "dev_f downslope", "dev_f flat2", "max |roll| [deg]", "dev roll [deg]"], rows
        )
    )
    lines.append("")
    for v in res["speeds"]:
        lines.append(f"![RM position {v:g} m/s](figures/{fig}hex_fig17_position_{v:g}mps.png)\n")
        lines.append(f"![RM force {v:g} m/s](figures/{fig}hex_fig18_force_{v:g}mps.png)\n")
        lines.append(f"![six legs' forces {v:g} m/s](figures/{fig}hex_forces_{v:g}mps.png)\n")
        lines.append(f"![attitude {v:g} m/s](figures/{fig}hex_fig19_attitude_{v:g}mps.png)\n")
    lines.append(f"![attitude control off](figures/{fig}hex_attitude_off_1mps.png)\n")
    return "\n".join(lines)


def muddy_section(res: dict, plant: str = "hexapod") -> str:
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
        [label, r["max_target_swing_N"], r["target_swing_N"]["RM"], r["mean_dev_f_N"], _f(r["max_abs_roll_deg"], ".2f")]
        for label, r in res.items()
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


def multi_section(res: dict, plant: str = "hexapod") -> str:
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
    rows = []
    p4 = paper.TABLE4
    for name, r in res["table"].items():
        q = r["ratio_to_ic"]
        rows.append(
            [
                name,
                _f(r["dev_roll_deg"]["all"], ".3f"),
                _f(r["dev_pitch_deg"]["all"], ".3f"),
                r["mean_dev_f_N"],
                _f(r["peak_attitude_deg"], ".2f"),
                _f(r["max_pos_err_bump_legs_m"], ".4f"),
                r["max_abs_force_error_N"],
                _f(r["max_suspension_s"], ".3f"),
                _f(q["mean_dev_f_N"], ".2f"),
                _f(q["peak_attitude_deg"], ".2f"),
            ]
        )
    for name in ("ic", "vtfic"):
        t = p4[name]
        rows.append(
            [
                f"paper {name}",
                _f(t["dev_roll_deg"], ".2f"),
                _f(t["dev_pitch_deg"], ".2f"),
                t["dev_f_N"],
                _f(t["peak_attitude_deg"], ".2f"),
                _f(t["max_pos_err_m"], ".4f"),
                "—",
                "—",
                _f(p4[name]["dev_f_N"] / p4["ic"]["dev_f_N"], ".2f"),
                _f(p4[name]["peak_attitude_deg"] / p4["ic"]["peak_attitude_deg"], ".2f"),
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


def sections(results: dict, figures: dict, meta: dict) -> list[tuple[str, str]]:
    """The report's sections in order, as (anchor, Markdown): the anchor of an experiment's section is its
    results key (the claims table links there)."""
    out = [
        (
            "top",
            "\n".join(
                [
                    "# vtfic — reproduction of the VTFIC paper",
                    "",
                    f"Generated by `vtfic {meta.get('command', 'reproduce')}` (vtfic {meta.get('version')}, Python "
                    f"{meta.get('python', '?')}), wall time {meta.get('wall_s', 0):.1f} s"
                    + (" — **fast mode** (fewer speeds and K values)" if meta.get("fast") else "")
                    + ". Control period "
                    "1 ms. Every number here is also in `results.json`; the option choices are in "
                    "docs/controller.md, the terrain shapes in docs/terrain.md.",
                    "",
                ]
            ),
        )
    ]
    if results.get("claims"):  # so stored_verdicts(results, "claims") is not None
        out.append(
            (
                "claims",
                claims_section(
                    cast(list[Verdict], stored_verdicts(results, "claims")), stored_verdicts(results, "mujoco_claims")
                ),
            )
        )
    six_leg = (
        ("hexapod_single_slope", hex_single_slope_section),
        ("hexapod_muddy_road", muddy_section),
        ("hexapod_multi_slope", multi_section),
    )
    for key, section in six_leg:
        if key in results:
            out.append((key, section(results[key])))
    if "leaderboard" in results:
        from .leaderboard import markdown as leaderboard_markdown

        out.append(
            (
                "leaderboard",
                leaderboard_markdown(results["leaderboard"], heading="##")
                + "\nThe terrains, columns and score are defined in docs/leaderboard.md; every run is in "
                "`leaderboard/` beside this report. Terrain by terrain, each preset's dev_f against IC's:\n\n"
                + "\n".join(
                    f"![leaderboard {plant}](figures/leaderboard_{plant}.png)\n"
                    for plant in results["leaderboard"]["plants"]
                ),
            )
        )
    if "faults" in results:
        out.append(("faults", faults_section(results["faults"], results.get("false_mode_changes", {}))))
    for key in ("redundancy", mujoco_key("redundancy")):
        if key in results:
            out.append((key, redundancy_section(results[key])))
    if "mujoco_backend" in results:
        out.append(("mujoco_backend", mujoco_backend_section(results["mujoco_backend"])))
    for key, section in six_leg:
        if mujoco_key(key) in results:
            out.append((mujoco_key(key), section(results[mujoco_key(key)], "mujoco")))
    out.append(
        (
            "single_leg",
            "# Single-leg experiments\n\nReduced single-leg plant: body at constant height "
            "moving at v0, ideal actuator, plant step 0.25 ms.\n",
        )
    )
    if "literal_failure" in results:
        out.append(("literal_failure", sl.literal_section(results["literal_failure"])))
    if "slope_table" in results:
        out.append(
            (
                "slope_table",
                sl.slope_section(results["slope_table"])
                + "\n"
                + "Force traces: "
                + ", ".join(f"[{n}](figures/{n})" for n in sorted(figures) if n.startswith("slope_"))
                + "\n",
            )
        )
    if "fcac" in results:
        out.append(("fcac", sl.fcac_section(results["fcac"])))
    if "stability" in results:
        out.append(("stability", sl.stability_section(results["stability"])))
    return out


def markdown(results: dict, figures: dict, meta: dict) -> str:
    """report.md: every section of :func:`sections`, in order."""
    return "\n".join(text for _, text in sections(results, figures, meta))


def html(results: dict, figures: dict[str, bytes], traces: dict[str, dict], meta: dict) -> str:
    """report.html (:mod:`vtfic.report.page`): the sections with a table of contents, the claims table with
    verdict badges, interactive figures where traces exist."""
    from . import page

    parts = [s for s in sections(results, figures, meta) if s[0] != "claims"]
    # stored_verdicts(results, "claims") is not None where results.get("claims") is truthy
    claims = (
        claims_table(cast(list[Verdict], stored_verdicts(results, "claims")), stored_verdicts(results, "mujoco_claims"))
        if results.get("claims")
        else None
    )
    return page.render(parts, claims, figures, traces, "vtfic reproduction")


def write(
    out: Path, results: dict, figures: dict[str, bytes], meta: dict, traces: dict[str, dict] | None = None
) -> Path:
    """Write figures/ (the PNGs and, for figures drawn with their data, NAME.json traces), results.json,
    then report.md and report.html rendered from them (:func:`render_from`)."""
    out = Path(out)
    data: bytes | dict  # a figure's PNG, then a trace
    for name, data in figures.items():
        write_atomic(out / "figures" / name, data)
    for name, data in (traces or {}).items():
        write_json(out / "figures" / name, data)
    write_json(out / "results.json", {"meta": meta, **results})
    return render_from(out / "results.json")


def render_from(results_path: Path, out: Path | None = None) -> Path:
    """report.md and report.html from a results.json and the figures beside it; never simulates.

    ``out``: the folder to write them into (default: the results' own); figures are copied there so
    that report.md's links hold.  Returns the path of report.md.
    """
    import json

    from ..validation import ConfigError

    results_path = Path(results_path)
    try:
        results = json.loads(results_path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--from = {str(results_path)!r}: not a readable results.json ({exc})") from None
    if not isinstance(results, dict) or "meta" not in results:
        raise ConfigError(f"--from = {str(results_path)!r}: not a reproduction's results.json (no 'meta' key)")
    meta = results.pop("meta")
    src = results_path.parent / "figures"
    figures = {p.name: p.read_bytes() for p in sorted(src.glob("*.png"))} if src.is_dir() else {}
    traces = {p.name: json.loads(p.read_text()) for p in sorted(src.glob("*.json"))} if src.is_dir() else {}
    out = Path(out) if out is not None else results_path.parent
    if out.resolve() != results_path.parent.resolve():
        for p in sorted(src.glob("*")) if src.is_dir() else ():
            write_atomic(out / "figures" / p.name, p.read_bytes())
    md = markdown(results, figures, meta)
    write_atomic(out / "report.html", html(results, figures, traces, meta))
    report = out / "report.md"
    write_atomic(report, md)
    return report


def faults_section(res: dict, false_modes: dict) -> str:
    """The reliability section (Markdown) of the faults experiment: the summary figures (with ``false_modes``,
    the fault-free runs' mode changes per preset), a row per fault case (latency and recovery [ms], worst mode,
    non-finite and out-of-limit commands, guard trips, roll [deg], dev_f [N]), the packet-loss and jitter sweeps,
    and links to the fault timelines."""
    t = res["totals"]
    sf = res["sensor_failed"]
    cr = res["config_rejection"]
    kt = res.get("kill_test")
    worst_other = max((v for v in sf["other_legs_dev_ratio"].values() if v is not None), default=None)
    lines = [
        "## Reliability: faults, degraded modes, results that are never lost",
        "",
        "Six-leg robot, single slope, 1 m/s, `vtfic`; each fault lasts 0.3 s and starts in the phase named "
        "(leg faults on RM). Latency: first rejected sample or mode change of the faulty leg after onset "
        "(— : never detected); recovery: back to `vtfic` after the fault ends. The supervisor's rules are in "
        "docs/faults.md.",
        "",
        "| figure | value |",
        "|---|---|",
        f"| non-finite commands, all {t['cases']} fault cases | {t['non_finite_commands']} |",
        f"| commands beyond the velocity or stroke limit, all fault cases | {t['commands_beyond_limits']} |",
        f"| runs that completed | {'all' if t['all_completed'] else 'not all'} |",
        "| false mode changes in the fault-free runs (per preset) | "
        + ", ".join(f"{k} {v}" for k, v in false_modes.items())
        + " |",
        f"| RM force sensor failed from 0.3 s: run completes, max attitude | {sf['max_abs_attitude_deg']:.2f}° "
        f"({'within' if sf['max_abs_attitude_deg'] <= 5 else 'beyond'} ±5°) |",
        f"| … other legs' dev_f / fault-free (worst) | {_f(worst_other, '.2f')} "
        f"({'within' if worst_other is not None and worst_other <= 1.25 else 'beyond'} 1.25×) |",
        f"| config rejection cases rejected with a message naming the key | {cr['rejected_with_key']}/{cr['cases']} |",
    ]
    sd = res.get("sensor_dead")
    if sd:
        lines.insert(
            -1,
            f"| RM force sensor dead (reads 0 N) from 0.3 s: worst mode, other legs' dev_f / fault-free "
            f"(worst) | {MODE_NAMES[sd['worst_mode']]}, {_f(sd['other_legs_dev_ratio'], '.2f')} "
            f"({'within' if (sd['other_legs_dev_ratio'] or 0) <= 1.25 else 'beyond'} 1.25×) |",
        )
    if kt:
        lines.append(
            f"| SIGKILL at random moments ({kt['trials']} runs) | {kt['complete']} complete and verified, "
            f"{kt['incomplete']} marked incomplete, {kt['corrupt']} corrupt |"
        )
    lines += ["", "### Fault cases", ""]
    rows = []
    for name, r in res["cases"].items():
        rows.append(
            [
                name,
                _f(None if r.get("latency_s") is None else 1e3 * r["latency_s"], ".0f"),
                r.get("named", "—"),
                _f(None if r.get("recovery_s") is None else 1e3 * r["recovery_s"], ".0f"),
                MODE_NAMES[r.get("max_mode", 0)],
                r["non_finite_commands"],
                r["commands_beyond_limits"],
                r["guard_trips"],
                _f(r["max_abs_roll_deg"], ".2f"),
                r["dev_f_RM_N"],
                _f(r.get("others_dev_ratio"), ".2f"),
            ]
        )
    lines.append(
        _table(
            [
                "case",
                "latency [ms]",
                "named",
                "recovery [ms]",
                "worst mode",
                "non-finite cmds",
                "beyond limits",
                "guard trips",
                "max |roll| [deg]",
                "dev_f RM [N]",
                "other legs' dev_f × (worst)",
            ],
            rows,
        )
    )
    lines += [
        "",
        "Named: what the first mode change blames (a leg, the IMU, or the whole robot); the body monitor "
        "(docs/redundancy.md) names biased, drifting and dead sensors the supervisor alone cannot see.",
        "",
        "### Packet loss and control-period jitter",
        "",
    ]
    rows = []
    for preset, d in res["sweeps"]["packet_loss"].items():
        for rate, v in d.items():
            rows.append([preset, f"loss {100 * float(rate):g} %", v["dev_f_RM_N"], _f(v["dev_roll_deg"], ".3f")])
    for preset, d in res["sweeps"]["jitter"].items():
        for j, v in d.items():
            rows.append([preset, f"jitter ±{j} × 0.25 ms", v["dev_f_RM_N"], _f(v["dev_roll_deg"], ".3f")])
    lines.append(_table(["preset", "link", "dev_f RM [N]", "dev roll [deg]"], rows))
    lines.append("")
    for name in ("force-nan", "force-stuck", "force-dropout", "imu-nan"):
        lines.append(f"![{name} timeline](figures/faults_timeline_{name}.png)\n")
    return "\n".join(lines)


def redundancy_section(res: dict) -> str:
    """The body monitor: noise levels, the fault cases, the false-detection sweep (docs/redundancy.md)."""
    cal, fd = res["calibration"], res["false_detections"]
    lines = [
        f"## Body monitor on the {res['plant']} plant",
        "",
        "Six forces, the IMU and the body equations as one sensor (docs/redundancy.md). Fault cases on the "
        "single slope at 1 m/s with `vtfic`, each fault from 0.3 s to the end.",
        "",
        "Noise levels re-measured over the calibration runs: " + ", ".join(f"{k} {v:g}" for k, v in cal.items()) + ".",
        "",
    ]
    rows = []
    for name, r in res["cases"].items():
        if name == "baseline":
            continue
        ratio = max(r["other_legs_dev_ratio"].values()) if r["other_legs_dev_ratio"] else None
        rows.append(
            [
                name,
                _f(None if r["latency_s"] is None else 1e3 * r["latency_s"], ".0f"),
                r["named"] or "—",
                "yes" if r["isolated"] else "no",
                r["max_mode"],
                _f(ratio, ".2f"),
                _f(r["peak_attitude_deg"], ".2f"),
            ]
        )
    lines.append(
        _table(
            [
                "case",
                "detected after [ms]",
                "named",
                "right",
                "worst mode",
                "other legs' dev_f × (worst)",
                "peak attitude [deg]",
            ],
            rows,
        )
    )
    lines += [
        "",
        f"Fault-free sweep: {fd['runs']} runs, {fd['detections']} alarms "
        f"({len(fd['runs_with_detections'])} runs), {fd['envelope']} envelope activations "
        f"({len(fd['runs_with_envelope'])} runs), largest residual {fd['peak_residual']:.2f} noise levels, "
        f"peak attitude {fd['peak_attitude_deg']:.1f}°.",
        "",
    ]
    if fd["runs_with_detections"] or fd["runs_with_envelope"]:
        lines.append(
            "Runs with an alarm or an envelope activation: "
            + ", ".join(sorted(set(fd["runs_with_detections"]) | set(fd["runs_with_envelope"]))[:40])
            + "."
        )
    return "\n".join(lines)


def mujoco_backend_section(res: dict) -> str:
    """Servo bandwidths, the cross-check against the reduced plant, real-time factors, the clip."""
    lines = [
        "## MuJoCo backend: servos, cross-check, speed",
        "",
        "The 3D robot of docs/mujoco.md (model counts in src/vtfic/mujoco/README.md). Foot height measured "
        "through the forward kinematics of the sensed cylinder lengths; the servo response is that of all six "
        "legs' feet to a 2 mm sinusoidal reference, robot standing on the soft ground.",
        "",
    ]
    rows = []
    for name, r in res["servo"].items():
        if "error" in r:
            rows.append([name, "fails: " + r["error"][:90], "—", "—"])
        else:
            k10 = r["freq_hz"].index(10.0) if 10.0 in r["freq_hz"] else 0
            rows.append(
                [
                    name,
                    _f(r["bandwidth_hz"], ".1f") if r["bandwidth_hz"] else f"> {r['freq_hz'][-1]:g}",
                    _f(max(r["gain"]), ".2f"),
                    _f(r["phase_deg"][k10], ".0f"),
                ]
            )
    lines.append(_table(["legs, servo", "−3 dB bandwidth [Hz]", "peak gain", "phase at 10 Hz [deg]"], rows))
    lines.append("\n![servo response](figures/mj_servo_response.png)\n")
    cc = res["cross_check"]
    inertia = ", ".join(f"{x:.1f}" for x in cc["composite_inertia_kgm2"])
    lines += [
        "### Cross-check against the reduced plant (0.5 m/s)",
        "",
        f"The reduced hexapod runs with MuJoCo's composite inertia (roll, pitch, yaw: {inertia} kg·m²). "
        "Tolerances (tests/test_mujoco.py): static loads within 3 %, RM's dev_f on the up- and downslope "
        "within a factor 1.6, peak roll within a factor 2. Where they differ by design: MuJoCo's wheel is a "
        "wheel rolling over the profile (its hub path rounds corners), the legs have inertia, the "
        "measurement is one step (1 ms) old, and the wheels drive the robot (traction and slope reactions "
        "pitch it); the reduced plant's foot is a point moved at exactly v0.",
        "",
    ]
    rows = []
    for case, d in cc["cases"].items():
        for plant in ("hexapod", "mujoco"):
            r = d[plant]
            rows.append(
                [case, plant, " / ".join(f"{x:.0f}" for x in r["static_load_N"])]
                + [_f(r["dev_f_RM"].get(p), ".1f") for p in ("upslope", "downslope", "flat2")]
                + [_f(r["max_abs_roll_deg"], ".2f"), _f(r["max_abs_pitch_deg"], ".2f")]
            )
    lines.append(
        _table(
            [
                "case",
                "plant",
                "static loads (last 0.3 s) [N]",
                "dev_f RM upslope",
                "dev_f RM downslope",
                "dev_f RM flat2",
                "max |roll| [deg]",
                "max |pitch| [deg]",
            ],
            rows,
        )
    )
    lm = res["leg_models"]
    lines += [
        "",
        "### Closed-chain against tendon legs (single slope, VTFIC, 1 m/s)",
        "",
        "Loop-closure residual: distance between each rod's end and its ball on the plate, sampled every "
        "10 ms (the tendon legs have none).",
        "",
    ]
    lines.append(
        _table(
            [
                "legs",
                "dev_f RM upslope",
                "dev_f RM downslope",
                "dev_f RM flat2",
                "max |roll| [deg]",
                "max |pitch| [deg]",
                "closure mean [mm]",
                "closure max [mm]",
            ],
            [
                [
                    legs,
                    _f(r["dev_f_RM"]["upslope"], ".1f"),
                    _f(r["dev_f_RM"]["downslope"], ".1f"),
                    _f(r["dev_f_RM"]["flat2"], ".1f"),
                    _f(r["max_abs_roll_deg"], ".2f"),
                    _f(r["max_abs_pitch_deg"], ".2f"),
                    _f(1e3 * r["loop_closure_m"]["mean_m"], ".3f") if legs == "closed" else "—",
                    _f(1e3 * r["loop_closure_m"]["max_m"], ".3f") if legs == "closed" else "—",
                ]
                for legs, r in lm.items()
            ],
        )
    )
    rtf = res["realtime_factor"]
    lines += [
        "",
        "### Real-time factor (simulated time / wall time, control period 1 ms)",
        "",
        "Goals: ≥ 5× for the closed-chain legs, ≥ 15× for the tendon legs, with the controller in the loop "
        "(not met: docs/mujoco.md, Speed).  Median of 3 repeats (1 with --fast), leg models interleaved, "
        "in the main process with no other run going; the closed loop excludes the plant's 0.3 s settling.",
        "",
    ]
    lines.append(
        _table(
            ["legs", "MuJoCo step alone", "plant (zero command)", "closed loop, IC", "closed loop, VTFIC"],
            [
                [legs, *(f"{r[k]:.2f}×" for k in ("mujoco_step", "plant", "closed_loop_ic", "closed_loop_vtfic"))]
                for legs, r in rtf.items()
            ],
        )
    )
    c = res.get("clip", {})
    lines += [
        "",
        "### Clip",
        "",
        (
            f"[Single slope, VTFIC, 1 m/s, MuJoCo (MP4)](figures/{Path(c['path']).name}): contact-force arrows and "
            "one force bar per leg (LF, LM, LH, RH, RM, RF; full bar 1200 N, tick at 600 N)."
            if "path" in c
            else f"Not rendered on this machine: {c.get('error', 'no clip requested')}."
        ),
        "",
    ]
    return "\n".join(lines)
