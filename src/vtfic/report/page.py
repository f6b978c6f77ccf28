"""``report.html``: the reproduction report as one self-contained page.

The page is rendered from the report's Markdown sections (markdown-it-py, with tables) inside a Jinja2
template, and from nothing else the reproduction wrote: ``results.json`` (for the claims table), the
PNG figures and the figures' traces (``figures/NAME.json``, written by `vtfic.report.plots.panels`).
It never runs a simulation.

What the page adds to ``report.md``:
- a table of contents;
- a claims table with coloured verdict badges, each claim linking to the section that holds its
  evidence (the section's anchor is its results key, e.g. ``#hexapod_single_slope``);
- interactive Plotly figures (zoom, pan, legend toggles) in place of every PNG that has traces; the
  traces are decimated for display (``plots.DISPLAY_POINTS``), the run directories keep the full data.

Self-contained and offline: Plotly's JavaScript is embedded once, every displayed PNG is embedded once
as a data URI, and nothing is fetched from a network.  Links to files that the page does not display
(the single-leg force traces, the MuJoCo clip) stay relative, into the report's ``figures/``.
"""

from __future__ import annotations

import base64
import functools
import importlib.util
import json
import re
from pathlib import PurePosixPath

import numpy as np

TEMPLATE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{{ title }}</title>
<style>
 body { font-family: system-ui, sans-serif; line-height: 1.45; margin: 0; color: #222; }
 main { max-width: 1200px; margin: 0 auto; padding: 1rem 1.5rem 4rem; }
 nav.toc { background: #f7f7f9; border: 1px solid #e2e2e8; padding: 0.5rem 1rem; margin: 1rem 0; }
 nav.toc ul { margin: 0.2rem 0; padding-left: 0.5rem; list-style: none; }
 nav.toc li.l3 { margin-left: 1.2rem; font-size: 0.9rem; }
 table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.82rem; }
 td, th { border: 1px solid #c8c8c8; padding: 2px 6px; vertical-align: top; }
 th { background: #eee; } td { text-align: right; font-variant-numeric: tabular-nums; }
 td:first-child, td:nth-child(2), table.claims td { text-align: left; }
 code { background: #f3f3f3; padding: 0 2px; } img { max-width: 100%; }
 .badge { display: inline-block; border-radius: 0.7rem; padding: 0 0.55rem; font-weight: 600; color: #fff;
          white-space: nowrap; text-decoration: none; }
 .badge.holds { background: #2e7d32; } .badge.partly { background: #c77700; }
 .badge.does-not-hold { background: #c62828; }
 .plot { border: 1px solid #eee; margin: 0.6rem 0; } .png-link { font-size: 0.8rem; color: #666; }
</style>
{% if plotly_js %}<script>{{ plotly_js }}</script>{% endif %}
</head><body><main>
{{ intro }}
<nav class="toc" id="contents"><strong>Contents</strong><ul>
{% for h in toc %}<li class="l{{ h.level }}"><a href="#{{ h.id }}">{{ h.text }}</a></li>
{% endfor %}</ul></nav>
{% if claims %}<h2 id="claims">{{ claims.heading }}</h2>
{{ claims.intro }}
<table class="claims"><thead><tr><th>id</th><th>claim</th><th>paper</th>
{% for col in claims.columns %}<th>{{ col }}</th><th>verdict</th>{% endfor %}<th>why</th></tr></thead><tbody>
{% for row in claims.rows %}<tr id="claim-{{ row.id }}"><td><a href="#{{ row.cells[0].evidence }}">{{ row.id }}</a></td>
<td>{{ row.claim }}</td><td>{{ row.paper }}</td>
{% for c in row.cells %}<td>{{ c.ours }}</td><td>{% if c.verdict -%}
<a class="badge {{ c.verdict|replace(' ', '-') }}" href="#{{ c.evidence }}" title="evidence">{{ c.verdict }}</a>
{%- else %}—{% endif %}</td>{% endfor %}
<td>{{ row.why }}</td></tr>
{% endfor %}</tbody></table>{% endif %}
{% for html in sections %}{{ html }}
{% endfor %}
</main></body></html>
"""

_STYLE_COLORS = {
    "k": "black",
    "b": "#1f77b4",
    "r": "#d62728",
    "g": "#2ca02c",
    "c": "#17becf",
    "m": "#9467bd",
    "y": "#bcbd22",
}
_STYLE_DASHES = {"-": "solid", "--": "dash", ":": "dot", "-.": "dashdot"}


def slug(text: str) -> str:
    """An anchor for a heading: lower case, word characters and hyphens."""
    s = re.sub(r"[^\w\- ]", "", text.lower()).strip()
    return re.sub(r"[\s-]+", "-", s) or "section"


def plain(label: str) -> str:
    """A matplotlib mathtext label (``$F^{df}$``) as Plotly's HTML subset (``F<sup>df</sup>``)."""

    def math(m):
        t = m.group(1).replace(r"\Gamma", "Γ").replace(" - ", " − ")
        t = re.sub(r"\^\{([^}]*)\}", r"<sup>\1</sup>", t)
        t = re.sub(r"\^(\w)", r"<sup>\1</sup>", t)
        t = re.sub(r"_\{([^}]*)\}", r"<sub>\1</sub>", t)
        return re.sub(r"_(\w)", r"<sub>\1</sub>", t)

    return re.sub(r"\$([^$]*)\$", math, label)


#: Plotly's own colour cycle, assigned per curve label so a label keeps its colour in every panel
_PALETTE = ("#636efa", "#ef553b", "#00cc96", "#ab63fa", "#ffa15a", "#19d3f3", "#ff6692", "#b6e880")


def _lines(rows: list[dict]) -> dict[str, dict]:
    """label → Plotly line (colour and dash) from the matplotlib styles of the PNG ("k:", "--", …)."""
    out: dict[str, dict] = {}
    cycled = 0
    for curve in (c for r in rows for c in r["curves"]):
        if curve["label"] in out:
            continue
        style = curve.get("style", "-")
        color = _STYLE_COLORS.get(style[:1])
        if color is None:
            color, cycled = _PALETTE[cycled % len(_PALETTE)], cycled + 1
        dash = _STYLE_DASHES.get(style[1:] if style[:1] in _STYLE_COLORS else style, "solid")
        out[curve["label"]] = {"dash": dash, "width": 1.3, "color": color}
    return out


def _array(values: list) -> np.ndarray:
    """A curve's JSON values as float32 (None → NaN, a gap): Plotly embeds them as base64, 4 bytes each."""
    return np.array([np.nan if v is None else v for v in values], dtype=np.float32)


def _heat_map(traces: dict):
    """The Plotly figure of a sweep's heat map (``vtfic.report.sweep.heat_map_grids``): one panel per facet,
    one colour scale, a cell's value on hover and written in it."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    panels = traces["panels"]
    z = [[[np.nan if v is None else v for v in row] for row in p["z"]] for p in panels]
    finite = [v for grid in z for row in grid for v in row if np.isfinite(v)]
    lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
    fig = make_subplots(rows=1, cols=len(panels), subplot_titles=[p["title"] for p in panels])
    for k, grid in enumerate(z, start=1):
        fig.add_trace(
            go.Heatmap(
                z=grid,
                x=traces["x"],
                y=traces["y"],
                zmin=lo,
                zmax=hi,
                colorscale="Viridis",
                showscale=k == 1,
                colorbar={"title": {"text": traces["zlabel"]}},
                texttemplate="%{z:.3g}",
                hovertemplate=f"{traces['xlabel']} = %{{x}}<br>"
                f"{traces['ylabel']} = %{{y}}<br>{traces['zlabel']} = %{{z:.4g}}<extra></extra>",
            ),
            row=1,
            col=k,
        )
        fig.update_xaxes(title_text=traces["xlabel"], type="category", row=1, col=k)
        fig.update_yaxes(title_text=traces["ylabel"] if k == 1 else None, type="category", row=1, col=k)
    fig.update_layout(height=460, margin={"l": 60, "r": 20, "t": 40, "b": 60}, template="plotly_white")
    return fig


def figure_html(name: str, traces: dict) -> str:
    """One interactive figure (a Plotly ``<div>`` and its script) of a figure's traces: for curves
    (`vtfic.report.plots.panels`) one panel per row, sharing x, with the reference lines of the
    PNG; for a heat map (``"kind": "heatmap"``) one panel per facet."""
    if traces.get("kind") == "heatmap":
        return _heat_map(traces).to_html(
            full_html=False,
            include_plotlyjs=False,
            div_id="plot-" + slug(name),
            config={"displaylogo": False, "responsive": True},
        )
    rows = traces["rows"]
    n = len(rows)
    layout = _rows_layout(n)
    for annotation, row in zip(layout["annotations"], rows):
        annotation["text"] = plain(row["title"])
    shapes: list[dict] = []
    lines, shown, data = _lines(rows), set(), []
    for i, row in enumerate(rows, start=1):
        axis = "" if i == 1 else str(i)
        for curve in row["curves"]:
            label = curve["label"]
            data.append(
                {
                    "type": "scatter",
                    "x": _typed(curve["x"]),
                    "y": _typed(curve["y"]),
                    "mode": "lines",
                    "name": plain(label),
                    "legendgroup": label,
                    "showlegend": label not in shown,
                    "line": lines[label],
                    "xaxis": "x" + axis,
                    "yaxis": "y" + axis,
                }
            )
            shown.add(label)
        layout["yaxis" + axis]["title"] = {"text": plain(traces["ylabel"])}
        if traces.get("hline") is not None:
            shapes.append(
                {
                    "type": "line",
                    "line": {"color": "black", "dash": "dash", "width": 0.8},
                    "xref": f"x{axis} domain",
                    "x0": 0,
                    "x1": 1,
                    "yref": "y" + axis,
                    "y0": traces["hline"],
                    "y1": traces["hline"],
                }
            )
        for label, xv in traces.get("vlines", {}).items():
            shapes.append(
                {
                    "type": "line",
                    "line": {"dash": "dot", "width": 1},
                    "xref": "x" + axis,
                    "x0": xv,
                    "x1": xv,
                    "yref": f"y{axis} domain",
                    "y0": 0,
                    "y1": 1,
                }
            )
            if i == 1:  # the mark's name once, at the top of the first panel
                layout["annotations"].append(
                    {
                        "text": plain(label),
                        "showarrow": False,
                        "xref": "x",
                        "x": xv,
                        "xanchor": "left",
                        "yref": "y domain",
                        "y": 1,
                        "yanchor": "top",
                    }
                )
    layout["xaxis" + ("" if n == 1 else str(n))]["title"] = {"text": plain(traces["xlabel"])}
    height = 90 + 230 * n
    if shapes:
        layout["shapes"] = shapes
    layout |= {
        "height": height,
        "margin": {"l": 60, "r": 20, "t": 40, "b": 45},
        "legend": {"orientation": "h", "y": 1.0 + 40 / height, "x": 0, "yanchor": "bottom"},
        "template": _white_template(),
    }
    import plotly.io as pio

    return pio.to_html(
        {"data": data, "layout": layout},
        validate=False,
        full_html=False,
        include_plotlyjs=False,
        div_id="plot-" + slug(name),
        config={"displaylogo": False, "responsive": True},
    )


def _typed(values: list) -> dict:
    """A curve's values (`_array`) as Plotly's typed-array spec: float32, base64 (as the figure objects embed
    them, 4 bytes a value)."""
    return {"dtype": "f4", "bdata": base64.b64encode(_array(values).tobytes()).decode()}


@functools.cache
def _rows_layout_cached(n: int) -> str:
    from plotly.subplots import make_subplots

    fig = make_subplots(
        rows=n,
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.12 / (n - 1) if n > 1 else 0.0,
        subplot_titles=[f"row {i}" for i in range(n)],
    )
    layout = fig.to_plotly_json()["layout"]
    layout.pop("template", None)
    return json.dumps(layout)


def _rows_layout(n: int) -> dict:
    """A fresh copy of Plotly's layout of ``n`` panels in a column sharing x (make_subplots': the axes'
    domains, the shared x, each panel's title annotation, to be given its text).  Built once per n: the figure
    objects validate every property as it is set, which cost the report 3 s for its 50 figures."""
    return json.loads(_rows_layout_cached(n))


@functools.cache
def _white_template() -> dict:
    """Plotly's ``plotly_white`` template as the figure's JSON carries it."""
    import plotly.io as pio

    return pio.templates["plotly_white"].to_plotly_json()


def has_plotly() -> bool:
    """Whether Plotly (the ``report`` extra) is installed; without it the page shows the PNGs."""
    return importlib.util.find_spec("plotly") is not None


def plotly_script() -> str:
    """Plotly's JavaScript, to embed once in a page (needs the ``report`` extra: `has_plotly`)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode()


class _Renderer:
    """markdown-it-py with tables; images become interactive figures or embedded PNGs, headings get anchors."""

    def __init__(self, figures: dict[str, bytes], traces: dict[str, dict]):
        from markdown_it import MarkdownIt

        self.md = MarkdownIt("commonmark", {"html": False}).enable("table")
        self.figures, self.traces = figures, traces
        self.interactive = bool(traces) and has_plotly()
        self.ids: set[str] = set()
        self.toc: list[dict] = []
        self.md.add_render_rule("image", lambda renderer, *args: self._image(renderer, *args))

    def _image(self, renderer, tokens, idx, options, env):
        token = tokens[idx]
        src = token.attrGet("src") or ""
        name = PurePosixPath(src).name
        alt = "".join(t.content for t in (token.children or [])) or token.content
        traces = self.traces.get(name.removesuffix(".png") + ".json") if self.interactive else None
        if traces is not None:
            return (
                f'<div class="plot">{figure_html(name.removesuffix(".png"), traces)}'
                f'<a class="png-link" href="{src}">PNG: {name}</a></div>'
            )
        if name in self.figures:
            return f'<img alt="{self.md.utils.escapeHtml(alt)}" src="{_data_uri(self.figures[name])}">'
        return renderer.image(tokens, idx, options, env)

    def _unique(self, anchor: str) -> str:
        base, n = anchor, 1
        while anchor in self.ids:
            n += 1
            anchor = f"{base}-{n}"
        self.ids.add(anchor)
        return anchor

    def section(self, key: str, text: str, toc: bool = True) -> str:
        """HTML of one section; its first heading's anchor is ``key``."""
        tokens = self.md.parse(text)
        first = True
        for i, tok in enumerate(tokens):
            if tok.type == "heading_open":
                title = tokens[i + 1].content
                anchor = self._unique(key if first else slug(title))
                first = False
                tok.attrSet("id", anchor)
                if toc:
                    self.toc.append({"level": int(tok.tag[1]), "id": anchor, "text": re.sub(r"[`*]", "", title)})
            elif (
                tok.type == "inline"
                and tok.children
                and len(tok.children) == 1
                and tok.children[0].type == "image"
                and i
                and tokens[i - 1].type == "paragraph_open"
            ):
                tokens[i - 1].hidden = tokens[i + 1].hidden = True  # a figure is a block, not a paragraph
        return self.md.renderer.render(tokens, self.md.options, {})


def render(
    sections: list[tuple[str, str]], claims: dict | None, figures: dict[str, bytes], traces: dict[str, dict], title: str
) -> str:
    """The page.  ``sections``: (anchor, Markdown) in order, the first the report's title and introduction;
    ``claims``: the claims table (`vtfic.report.reproduction.claims_table`) or None."""
    import jinja2
    from markupsafe import Markup

    r = _Renderer(figures, traces)
    (_, intro_md), rest = sections[0], sections[1:]
    intro = r.section("top", intro_md, toc=False)
    if claims:
        r.ids.add("claims")
        r.toc.append({"level": 2, "id": "claims", "text": claims["heading"]})
        claims = {**claims, "intro": Markup(r.md.render(claims["intro"]))}
    body = [Markup(r.section(key, text)) for key, text in rest]
    if traces and not r.interactive:
        intro += (
            "<p><em>The figures are static: install the <code>report</code> extra "
            "(<code>pip install 'vtfic[report]'</code>) for interactive ones.</em></p>"
        )
    env = jinja2.Environment(autoescape=True)
    return env.from_string(TEMPLATE).render(
        title=title,
        intro=Markup(intro),
        toc=r.toc,
        claims=claims,
        sections=body,
        plotly_js=Markup(plotly_script()) if r.interactive else "",
    )  # our own HTML, Plotly's script: trusted
