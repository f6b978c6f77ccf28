"""The terrain-preview section of the reproduction report (Markdown; `vtfic.experiments.preview`).  Never runs a
simulation."""

from __future__ import annotations

from .. import reference as paper
from ..analysis.tables.preview import PreviewResults
from .markdown import cell_text as _f
from .markdown import table as _table

#: the cost above which a row is marked as preview doing harm: "never worse than recommended without it", to
#: half a percent (a leg that reads the map for a few periods moves the six legs' mean by a few 0.01 %)
HARM = 1.005


def _up_down(v: tuple[float, float]) -> str:
    return f"{v[0]:.1f} / {v[1]:.1f}"


def preview_section(res: PreviewResults) -> str:
    """Terrain preview on one plant: per speed, ``map-preview`` under each sensor setting against
    ``recommended`` without the sensor (and the paper's printed VTFIC, and on MuJoCo the bound), then the
    preview faults with their detection latency."""
    lines = [
        f"## Terrain preview on the {res.plant} plant",
        "",
        "`map-preview` reads each leg's wheel-centre path from the forward sensor's terrain map and falls back to "
        "`recommended`'s own estimate wherever the map is missing, stale or too uncertain (docs/preview.md). "
        "Single slope; each setting is changed alone from the clean sensor (noise-free, 0.2 % slip), but the "
        "first, which is the sensor at its defaults (the D435-type noise model, 30 ms, 1 % slip). Cost: the "
        "six legs' mean dev_f over `recommended`'s without the sensor; RM reads the map in the last column's "
        "share of periods. The last rows are `preview-mpc`, a per-leg MPC over the same map, solved by OSQP "
        "every period (docs/preview.md).",
        "",
    ]
    for speed, settings in res.robustness.items():
        printed = paper.TABLE2[speed]["vtfic"] if speed in paper.TABLE2 else None
        body = [
            [
                r.setting,
                _up_down(r.dev_f_RM_up_down),
                _f(r.cost, ".3f") + (" **worse**" if r.cost > HARM else ""),
                _f(100 * r.preview_used_RM, ".0f"),
            ]
            for r in settings
        ]
        if printed is not None:
            body.append(["the paper's VTFIC (printed, Table 2)", f"{printed[1]:g} / {printed[2]:g}", "—", "—"])
        if speed in res.bound_RM_up_down:
            body.append(
                ["the MuJoCo bound (best found, docs/bound.md)", _up_down(res.bound_RM_up_down[speed]), "—", "—"]
            )
        lines += [
            f"At {speed:g} m/s:",
            "",
            _table(["setting", "RM dev_f up / down [N]", "cost", "RM reads the map [% of periods]"], body),
            "",
        ]
    faults = [
        [
            name,
            _f(None if r.detected_s is None else 1e3 * r.detected_s, ".0f"),
            _f(r.cost, ".3f"),
            _up_down(r.dev_f_RM_up_down),
            _f(100 * r.preview_used_RM, ".0f"),
        ]
        for name, r in res.faults.items()
    ]
    lines += [
        "Preview faults at 2 m/s with the clean sensor, each from 0.15 s to the end (docs/faults.md); detected: "
        "from the onset to RM's first period distrusting the map (goal: within 100 ms; cost at most 1.1).",
        "",
        _table(["case", "detected after [ms]", "cost", "RM dev_f up / down [N]", "RM reads the map [%]"], faults),
        "",
    ]
    return "\n".join(lines)
