"""A tune's ``report.md`` and figures: history, parameter importances, the best trial against the
preset's own values (the first trial), and the held-out validation runs.  Never runs a simulation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import write_atomic
from . import plots

plt = plots.plt


def history(rows: list[dict]) -> bytes:
    """PNG of the optimisation history: each complete trial's objective and the best (lowest) so far; pruned
    trials as crosses at the height of the largest objective."""
    done = [r for r in rows if r["state"] == "complete"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    if done:
        n = [r["number"] for r in done]
        v = [r["value"] for r in done]
        ax.plot(n, v, ".", alpha=0.5, label="trial")
        ax.plot(n, np.minimum.accumulate(v), "-", label="best so far")
    pruned = [r["number"] for r in rows if r["state"] == "pruned"]
    if pruned and done:
        ax.plot(pruned, [max(v)] * len(pruned), "x", color="tab:red", alpha=0.5, label="pruned")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective")
    ax.set_title("optimisation history")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return plots.png(fig)


def importances(values: dict) -> bytes:
    """PNG of the parameter importances (fANOVA), ``values``: parameter → importance, one bar each, the first on top."""
    fig, ax = plt.subplots(figsize=(6, 0.5 + 0.45 * max(1, len(values))))
    names = list(values)
    ax.barh(names, [values[k] for k in names])
    ax.invert_yaxis()
    ax.set_xlabel("importance (fANOVA)")
    ax.set_title("parameter importances")
    return plots.png(fig)


def _fmt(v) -> str:
    if v is None:
        return "—"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def write_report(
    out: Path, spec, rows: list[dict], best, first, start: dict, validation: dict | None, importance: dict
) -> None:
    """``validation``: {"rows": [(label, preset objective, best objective)], "notes": [...]}, or None."""
    out = Path(out)
    done = [r for r in rows if r["state"] == "complete"]
    unstable = sum(1 for r in rows if r["unstable"])
    violated = sum(1 for r in rows if r["violated"])
    over = ", ".join(f"`{s}`" if isinstance(s, str) else s.label() for s in spec.scenarios)
    lines = [
        f"# Tune of `{spec.controller}` over {over}",
        "",
        f"{len(rows)} trials: {len(done)} complete, {unstable} pruned as unstable (FCAC gain beyond "
        f"K_max), {violated} pruned for a broken constraint.",
        "",
        f"Objective (minimised): `{spec.objective}`"
        + (f"; constraints: {', '.join(f'`{c}`' for c in spec.constraints)}" if spec.constraints else "")
        + ".",
        "",
        "| | objective | " + " | ".join(f"`{k}`" for k in spec.params) + " |",
        "|---|---|" + "---|" * len(spec.params),
        f"| the preset (trial {first.number}) | {_fmt(first.value)} | "
        + " | ".join(_fmt(start[k]) for k in spec.params)
        + " |",
        f"| best (trial {best.number}) | {_fmt(best.value)} | "
        + " | ".join(_fmt(best.params[k]) for k in spec.params)
        + " |",
        "",
        "`best.yaml` holds the first scenario with the best values: `vtfic run best.yaml --out DIR`.",
        "",
    ]
    figures = {"tune_history.png": history(rows)}
    if "error" in importance:
        lines.append(f"Parameter importances: not available ({importance['error']}).")
    else:
        figures["tune_importances.png"] = importances(importance)
        lines += ["| parameter | importance |", "|---|---|"] + [f"| `{k}` | {v:.3f} |" for k, v in importance.items()]
    if validation:
        lines += ["", "## Held-out validation", "", "| run | objective, preset | objective, best |", "|---|---|---|"]
        lines += [f"| {label} | {_fmt(a)} | {_fmt(b)} |" for label, a, b in validation["rows"]]
        lines += [f"\n{note}" for note in validation["notes"]]
    lines += ["", "## Figures", ""] + [f"![{n}](figures/{n})" for n in figures]
    for name, data in figures.items():
        write_atomic(out / "figures" / name, data)
    write_atomic(out / "report.md", "\n".join(lines) + "\n")
