"""A sweep's ``summary.md``, ``summary.html`` and the figures ``--plot`` asks for: a metric against a swept
key (``METRIC:KEY``; ``all``: every metric against every key), and heat maps.

Renders from the rows alone (never runs a simulation).  A numeric key is the x axis of a scatter of
every ok run with the mean per value on top; a key of names (a preset) gets one box per value.  A heat
map (``--plot METRIC:X:Y``) shows the mean of the metric over the runs in each (X, Y) cell, one panel per
value of the other grid keys (say, one per preset).  ``summary.html`` is the same summary as one
self-contained page (`vtfic.report.page`) whose heat maps are interactive (hover for a cell's value),
drawn from ``figures/heat_….json``.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..io import write_atomic, write_json
from . import page, plots

plt = plots.plt


def _numeric(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def metric_against_key(rows: list[dict], metric: str, key: str) -> bytes:
    """PNG of ``metric`` against the swept ``key`` over the ok runs with a numeric value: a scatter, with the mean
    per value when values repeat, for a numeric key; one box per value otherwise (module docstring)."""
    ok = [r for r in rows if r["status"] == "ok" and isinstance(r.get(metric), (int, float))]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    xs = [r[key] for r in ok]
    ys = [r[metric] for r in ok]
    if xs and _numeric(xs):
        ax.plot(xs, ys, ".", alpha=0.35, label="runs")
        groups = defaultdict(list)
        for x, y in zip(xs, ys):
            groups[x].append(y)
        if len(groups) < len(xs):  # repeated values: a grid key, show the mean per value
            gx = sorted(groups)
            ax.plot(gx, [float(np.mean(groups[x])) for x in gx], "o-", label="mean")
        ax.legend(fontsize=8)
    elif xs:
        names = sorted({str(x) for x in xs})
        ax.boxplot([[y for x, y in zip(xs, ys) if str(x) == n] for n in names], tick_labels=names)
    ax.set_xlabel(key)
    ax.set_ylabel(metric)
    ax.set_title(f"{metric} against {key} ({len(ok)} runs)")
    ax.grid(alpha=0.3)
    return plots.png(fig)


def heat_map_grids(rows: list[dict], metric: str, x: str, y: str, facets: Sequence[str] = ()) -> dict:
    """The mean of ``metric`` in each (x, y) cell, one grid per combination of the ``facets`` keys' values
    (the other grid keys, e.g. one per preset): what the PNG and the interactive heat map show."""
    ok = [r for r in rows if r["status"] == "ok" and isinstance(r.get(metric), (int, float))]
    order = lambda v: (str(type(v)), v)  # noqa: E731
    xs = sorted({r[x] for r in ok}, key=order)
    ys = sorted({r[y] for r in ok}, key=order)
    groups = sorted({tuple(r[f] for f in facets) for r in ok}, key=lambda t: tuple(map(order, t))) or [()]
    label = lambda v: f"{v:g}" if isinstance(v, float) else str(v)  # noqa: E731
    panels = []
    for g in groups:
        cells = defaultdict(list)
        for r in ok:
            if tuple(r[f] for f in facets) == g:
                cells[(r[x], r[y])].append(r[metric])
        grid = np.full((len(ys), len(xs)), np.nan)
        for (a, b), vals in cells.items():
            grid[ys.index(b), xs.index(a)] = float(np.mean(vals))
        panels.append(
            {
                "title": ", ".join(f"{f} = {label(v)}" for f, v in zip(facets, g)) or f"mean {metric}",
                "z": [[None if not np.isfinite(v) else float(v) for v in row] for row in grid],
            }
        )
    return {
        "kind": "heatmap",
        "x": [label(v) for v in xs],
        "y": [label(v) for v in ys],
        "xlabel": x,
        "ylabel": y,
        "zlabel": f"mean {metric}",
        "panels": panels,
    }


def heat_map(grids: dict) -> bytes:
    """The PNG of `heat_map_grids`: one panel per facet, every cell's value written in it."""
    xs, ys, panels = grids["x"], grids["y"], grids["panels"]
    arrays = [
        np.array([[np.nan if v is None else v for v in row] for row in p["z"]], float).reshape(len(ys), len(xs))
        for p in panels
    ]
    finite = [v for grid in arrays for v in grid[np.isfinite(grid)]]
    lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels) + 0.8, 4.2), squeeze=False)
    for ax, panel, grid in zip(axes[0], panels, arrays):
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", vmin=lo, vmax=hi)
        ax.set_xticks(range(len(xs)), xs, rotation=45)
        ax.set_yticks(range(len(ys)), ys)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", fontsize=7, color="w")
        ax.set_xlabel(grids["xlabel"])
        ax.set_ylabel(grids["ylabel"])
        ax.set_title(panel["title"], fontsize=9)
    fig.colorbar(im, ax=list(axes[0]), label=grids["zlabel"])
    return plots.png(fig, grids)  # inside plots.deferred() the grids come along for the interactive page


def write_summary(out: Path, spec, rows: list[dict], requests: Sequence[tuple[str, ...]] = ()) -> None:
    """``summary.md`` and ``figures/`` of a finished sweep (every file written atomically); ``requests``:
    ``(METRIC, KEY)`` and ``(METRIC, X, Y)`` requests (`vtfic.sweep.plot_requests`)."""
    out = Path(out)
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] != "ok"]
    lines = [
        f"# Sweep of `{spec.scenario}`",
        "",
        f"{len(rows)} runs: {len(ok)} ok, {len(failed)} failed.  Swept: "
        + (", ".join(f"`{k}`" for k in spec.swept) or "nothing")
        + ".  Rows: `runs.csv`, `runs.parquet`.",
        "",
        "| metric | min | median | max |",
        "|---|---|---|---|",
    ]
    for m in spec.metrics:
        vals = [r[m] for r in ok if isinstance(r.get(m), (int, float))]
        if vals:
            lines.append(f"| `{m}` | {min(vals):.4g} | {float(np.median(vals)):.4g} | {max(vals):.4g} |")
        else:
            lines.append(f"| `{m}` | — | — | — |")
    with plots.immediate():
        figures, traces = _figures(spec, rows, requests)
    for name, data in figures.items():
        write_atomic(out / "figures" / name, data)
    for name, data in traces.items():
        write_json(out / "figures" / name, data)
    md = "\n".join(lines + _figure_lines(figures, failed)) + "\n"
    write_atomic(out / "summary.html", page.render([("top", md)], None, figures, traces, f"sweep of {spec.scenario}"))
    write_atomic(out / "summary.md", md)


def _figures(spec, rows: list[dict], requests) -> tuple[dict, dict]:
    figures, traces = {}, {}
    for request in requests:
        if len(request) == 2:
            m, k = request
            figures[f"{_slug(m)}__{_slug(k)}.png"] = metric_against_key(rows, m, k)
            continue
        m, x, y = request
        facets = [k for k in spec.grid if k not in (x, y) and len(spec.grid[k]) > 1]
        name = f"heat_{_slug(m)}__{_slug(x)}__{_slug(y)}"
        traces[f"{name}.json"] = heat_map_grids(rows, m, x, y, facets)
        figures[f"{name}.png"] = heat_map(traces[f"{name}.json"])
    return figures, traces


def _figure_lines(figures: dict, failed: list[dict]) -> list[str]:
    lines = []
    if figures:
        lines += ["", "## Figures", ""] + [f"![{n}](figures/{n})" for n in figures]
    if failed:
        lines += ["", "## Failed runs", "", "| run | error |", "|---|---|"]
        lines += [f"| {r['run_id']} | {str(r['error']).replace('|', '/')[:300]} |" for r in failed[:200]]
        if len(failed) > 200:
            lines.append(f"| … | {len(failed) - 200} more in runs.csv |")
    return lines
