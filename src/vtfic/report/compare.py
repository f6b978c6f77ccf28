"""``vtfic compare RUN_DIR… --out page.html``: runs side by side on one self-contained page.

The page holds:
- every numeric metric of the runs in one table, with each run's ratio to the first;
- each leg's contact force and target, the runs overlaid in one zoomable Plotly figure per leg;
- the differences of the runs' resolved scenarios, as unified diffs of their YAML against the first.

Plotly's JavaScript is embedded once, so the page works offline.  The traces are decimated (peaks kept,
`vtfic.report.plots.decimate`) to at most ``MAX_POINTS`` points for display; the run directories
keep the full data.  The page is rendered from the run directories alone (a Jinja2 template), never by simulating.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import yaml

from ..io import write_atomic
from ..trajectory import read_timeseries
from ..validation import flat
from .plots import decimate

MAX_POINTS = 2000

TEMPLATE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>vtfic compare: {{ runs|length }} runs</title>
<style>
 body { font-family: system-ui, sans-serif; margin: 1.5rem; max-width: 1200px; }
 table { border-collapse: collapse; font-size: 0.85rem; } td, th { border: 1px solid #ccc; padding: 2px 6px; }
 td.num { text-align: right; font-variant-numeric: tabular-nums; } pre { background: #f6f6f6; padding: 0.5rem; }
 .ratio { color: #666; }
</style>
<script>{{ plotly_js }}</script></head><body>
<h1>{{ runs|length }} runs compared</h1>
<ol>{% for r in runs %}<li><code>{{ r.path }}</code>: {{ r.label }}</li>{% endfor %}</ol>
<h2 id="metrics">Metrics</h2>
<p>Each run's value, and in grey its ratio to run 1.</p>
<table><tr><th>metric</th>{% for r in runs %}<th>run {{ loop.index }}</th>{% endfor %}</tr>
{% for name, cells in metrics %}<tr><td><code>{{ name }}</code></td>
{% for value, ratio in cells %}<td class="num">{{ value }}{% if ratio %} <span class="ratio">({{ ratio }})</span>
{%- endif %}</td>{% endfor %}</tr>
{% endfor %}</table>
<h2 id="traces">Forces per leg</h2>
{% for div in figures %}{{ div }}{% endfor %}
<h2 id="scenarios">Scenario differences</h2>
{% for r in diffs %}<h3>run {{ r.index }} against run 1</h3>
{%- if r.diff %}<pre>{{ r.diff }}</pre>{% else %}<p>The same resolved scenario.</p>{% endif %}{% endfor %}
</body></html>
"""


def _numbers(metrics: dict) -> dict[str, float]:
    """The metrics' numeric leaves under dotted keys."""
    return {k: float(v) for k, v in flat(metrics).items() if isinstance(v, (int, float)) and not isinstance(v, bool)}


def _fmt(v) -> str:
    return "—" if v is None else f"{v:.4g}"


def page(records) -> str:
    """The comparison page of complete runs (``vtfic.sim.results.RunRecord``)."""
    import jinja2
    import plotly.graph_objects as go
    from markupsafe import Markup
    from plotly.offline import get_plotlyjs

    runs = [
        {
            "path": str(r.path),
            "label": f"{r.scenario['name']} / {r.scenario['control']['preset']} at "
            f"{r.scenario['speed']:g} m/s on {r.scenario['plant']['kind']}",
        }
        for r in records
    ]
    flats = [_numbers(r.metrics.to_json()) for r in records]
    names = sorted(set().union(*flats))
    metrics = []
    for name in names:
        first = flats[0].get(name)
        cells = []
        for i, f in enumerate(flats):
            v = f.get(name)
            ratio = f"{v / first:.3g}×" if i and v is not None and first not in (None, 0.0) else ""
            cells.append((_fmt(v), ratio))
        metrics.append((name, cells))
    series = [read_timeseries(r.path) for r in records]
    legs = [k[len("F_e_") :] for k in series[0] if k.startswith("F_e_")]
    figures = []
    for leg in legs:
        fig = go.Figure()
        for i, s in enumerate(series):
            if f"F_e_{leg}" not in s:
                continue
            for signal, line in (("F_e", {}), ("F_d", {"dash": "dot"})):
                x, y = decimate(s["time"], s[f"{signal}_{leg}"], MAX_POINTS)
                fig.add_trace(
                    go.Scatter(x=x, y=y, mode="lines", line=line, name=f"run {i + 1} {signal.replace('_', '^')}")
                )
        fig.update_layout(
            title=f"leg {leg}: contact force and target [N]",
            xaxis_title="time [s]",
            yaxis_title="force [N]",
            height=360,
            margin={"l": 50, "r": 20, "t": 40, "b": 40},
        )
        figures.append(fig.to_html(full_html=False, include_plotlyjs=False))
    # a controller of the API's own diagnostics (diag.<name>_<leg> columns): one figure per name, every run's legs
    names = sorted({k[len("diag.") :].rpartition("_")[0] for s in series for k in s if k.startswith("diag.")})
    for name in names:
        fig = go.Figure()
        for i, s in enumerate(series):
            for leg in legs:
                column = f"diag.{name}_{leg}"
                if column in s:
                    x, y = decimate(s["time"], s[column], MAX_POINTS)
                    fig.add_trace(go.Scatter(x=x, y=y, mode="lines", name=f"run {i + 1} {leg}"))
        fig.update_layout(
            title=f"controller diagnostic diag.{name} (its own unit)",
            xaxis_title="time [s]",
            height=360,
            margin={"l": 50, "r": 20, "t": 40, "b": 40},
        )
        figures.append(fig.to_html(full_html=False, include_plotlyjs=False))
    base = yaml.safe_dump(records[0].scenario, sort_keys=True).splitlines()
    diffs = []
    for i, r in enumerate(records[1:], start=2):
        text = yaml.safe_dump(r.scenario, sort_keys=True).splitlines()
        diffs.append(
            {"index": i, "diff": "\n".join(difflib.unified_diff(base, text, "run 1", f"run {i}", lineterm=""))}
        )
    env = jinja2.Environment(autoescape=jinja2.select_autoescape(default=True))
    template = env.from_string(TEMPLATE)
    return template.render(
        runs=runs, metrics=metrics, figures=[Markup(f) for f in figures], diffs=diffs, plotly_js=Markup(get_plotlyjs())
    )  # our own figures and Plotly's script: trusted


def write(records, out: Path) -> Path:
    """Write `page` of ``records`` to ``out`` atomically; returns the path."""
    write_atomic(Path(out), page(records))
    return Path(out)
