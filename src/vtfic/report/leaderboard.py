"""The leaderboard's Markdown (``leaderboard.md`` and the reproduction report's section).  Never runs a
simulation: it formats `vtfic.leaderboard.run`'s results."""

from __future__ import annotations

from ..analysis.tables.leaderboard import Leaderboard


def _f(v, fmt=".1f") -> str:
    return "—" if v is None else format(v, fmt)


def label(name: str) -> str:
    """A controller's name in a table: a preset's, or the class of ``file.py:Class`` / ``module:Class``."""
    return name.rpartition(":")[2] if ":" in name else name


def markdown(res: Leaderboard, heading: str = "#") -> str:
    """The leaderboard's tables: one per plant, presets ranked by score, the paper's row last."""
    lines = [
        f"{heading} Leaderboard" + (" (fast)" if res.fast else ""),
        "",
        f"Score: {res.score} (lower is better; docs/leaderboard.md). dev_f [N] is the six-leg mean "
        "over the run, averaged over the terrains; RM's columns are flat1 / upslope / downslope / flat2 "
        "on the single slope; attitude [deg]; heave [m/s²]; lift-off: the longest time a wheel was off the "
        "ground [s]; effort: RMS commanded acceleration [m/s²]; robustness: dev_f on the single slope "
        "with the ground's k^e, b^e halved and doubled.",
        "",
    ]
    bound = res.unsafe_deg
    for plant, data in res.plants.items():
        t = data.table
        lines += [
            f"{heading}# {plant} ({len(data.terrains)} terrains)",
            "",
            "| rank | preset | score | dev_f | front / hind | RM 1 m/s | RM 2 m/s | dev roll / pitch | peak att. "
            "| heave | lift-off | stroke max [m] | effort | guard trips | robustness dev_f | gap to bound |",
            "|" + "---|" * 16,
        ]
        # the order is the leaderboard's (vtfic.leaderboard.ranking)
        for rank, p in enumerate(data.ranking, start=1):
            r = t[p]
            unsafe = r.unsafe_runs
            name = label(p) + (f" **unsafe** ({len(unsafe)} runs > {bound:g}°)" if unsafe else "")
            lines.append(
                f"| {'—' if unsafe else rank} | {name} | {_f(r.score, '.3f')} | {_f(r.dev_f_mean_N)} | "
                f"{_f(r.dev_f_front_N)} / {_f(r.dev_f_hind_N)} | "
                f"{' / '.join(_f(v, '.0f') for v in r.RM_1mps)} | "
                f"{' / '.join(_f(v, '.0f') for v in r.RM_2mps)} | "
                f"{_f(r.dev_roll_deg, '.3f')} / {_f(r.dev_pitch_deg, '.3f')} | "
                f"{_f(r.peak_attitude_deg, '.2f')} | {_f(r.rms_heave_acc, '.3f')} | "
                f"{_f(r.liftoff_s, '.3f')} | {_f(r.stroke_max_m, '.3f')} | "
                f"{_f(r.rms_cmd_acc, '.2f')} | "
                f"{r.guard_trips} | {_f(r.robust_dev_f_mean_N)} | {_f(r.oracle_gap, '.2f')} |"
            )
        pr = res.paper
        lines.append(
            f"| — | paper's VTFIC (printed) | — | multi-slope {pr.multi_slope_dev_f_N:g} | — | "
            f"{' / '.join(f'{v:g}' for v in pr.RM_1mps)} | {' / '.join(f'{v:g}' for v in pr.RM_2mps)} "
            "| — | — | — | — | — | — | — | — | — |"
        )
        b = data.bound
        if b is not None and b.reference not in data.table and b.terrains:
            lines.append(
                f"| — | bound (best found) | — | — | — | {' / '.join(_f(v, '.0f') for v in b.RM_1mps)} | "
                f"{' / '.join(_f(v, '.0f') for v in b.RM_2mps)} | — | — | — | — | — | — | — | — | — |"
            )
        lines.append("")
        if b is not None:
            if b.terrains:
                over = ", ".join(b.terrains) if len(b.terrains) <= 4 else f"{len(b.terrains)} terrains"
                lines.append(f"The bound on {plant}: {b.source}; the gap to it is over {over}.")
            else:
                lines.append(f"The bound on {plant}: {b.source}; none ran on this leaderboard's terrains: no gap.")
            if b.stale:
                lines.append(
                    f"Stale, left out (their scenario changed since the bound was found; rerun `vtfic bound "
                    f"--standard`): {', '.join(b.stale)}."
                )
            lines.append("")
        if data.best is not None:
            lines += [
                f"Best on {plant}: **{label(data.best)}**, the best score among the deployable presets with "
                f"no run above {bound:g}° of roll or pitch (unsafe presets are ranked below, unnumbered).",
                "",
            ]
        for p in data.ranking:
            if t[p].unsafe_runs:
                runs = t[p].unsafe_runs
                lines.append(
                    f"- {label(p)} is unsafe on {plant}: "
                    + "; ".join(runs[:6])
                    + (f"; and {len(runs) - 6} more" if len(runs) > 6 else "")
                )
        if any(t[p].unsafe_runs for p in data.ranking):
            lines.append("")
        if data.goals is not None:
            lines += [f"Goals of `recommended` on {plant} (docs/leaderboard.md):", ""]
            for g in data.goals.in_order():
                verdict = "not judged" if g.met is None else ("met" if g.met else "**not met**")
                more = len(g.misses) - 4
                shown = "; ".join(g.misses[:4]) + (f"; and {more} more" if more > 0 else "")
                lines.append(f"- {g.goal}: {verdict}" + (f" ({shown})" if shown else ""))
            lines.append("")
    return "\n".join(lines) + "\n"


def ratio_grids(res: Leaderboard, plant: str) -> dict:
    """A heat map's grids (``vtfic.report.sweep.heat_map``): each preset's dev_f over IC's, terrain by
    terrain ((dev_f + 1 N)/(IC's + 1 N), the score's ratio)."""
    data = res.plants[plant]
    presets = [p for p in res.presets if p in data.table]
    names = list(data.terrains)
    z = []
    for name in names:
        terrain = data.terrains[name]
        ic = terrain.metric("ic", "summary.dev_f_mean_N")
        z.append(
            [
                None
                if ic is None or (mine := terrain.metric(p, "summary.dev_f_mean_N")) is None
                else (mine + 1.0) / (ic + 1.0)
                for p in presets
            ]
        )
    return {
        "kind": "heatmap",
        "x": [label(p) for p in presets],
        "y": names,
        "xlabel": "preset",
        "ylabel": "terrain",
        "zlabel": "dev_f / IC's",
        "panels": [{"title": f"{plant}: six-leg dev_f against IC's", "z": z}],
    }
