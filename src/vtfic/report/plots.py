"""Figures (PNG bytes) in the style of the paper's.  Never runs a simulation."""

from __future__ import annotations

import io
from contextlib import contextmanager

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..parallel import parallel_map  # noqa: E402


def _render(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


class PendingFigure:
    """A figure drawn inside `deferred`, its PNG rendered later with the others (`render`).

    ``traces``: the figure's data for an interactive version (`interactive`), or None.
    """

    def __init__(self, fig, traces: dict | None = None):
        self.fig = fig
        self.traces = traces


_pending: list | None = None  # inside deferred(): the figures still to render


def png(fig, traces: dict | None = None):
    """The figure's PNG bytes; inside `deferred`, a `PendingFigure` for `render` that also
    keeps ``traces`` (the data behind the figure, for the report's interactive version)."""
    if _pending is None:
        return _render(fig)
    item = PendingFigure(fig, traces)
    _pending.append(item)
    return item


@contextmanager
def deferred():
    """Figures drawn in this block are rendered by `render`, on every core at once: saving a PNG is
    most of a figure's cost (about 0.2 s), and the reproduction draws about 60."""
    global _pending
    outer, _pending = _pending, []
    try:
        with matplotlib.rc_context({"figure.max_open_warning": 0}):  # they stay open until render()
            yield
    finally:
        _pending = outer


@contextmanager
def immediate():
    """Figures drawn in this block are rendered at once, even inside `deferred` (a sweep run by an
    experiment writes its own files)."""
    global _pending
    outer, _pending = _pending, None
    try:
        yield
    finally:
        _pending = outer


_to_render: list = []


def _render_one(index: int) -> bytes:
    return _render(_to_render[index].fig)  # a forked worker sees the parent's figures


def render(figures: dict, workers: int | None = None) -> dict:
    """``figures`` with every `PendingFigure` rendered to PNG bytes (in worker processes)."""
    global _to_render
    names = [k for k, v in figures.items() if isinstance(v, PendingFigure)]
    _to_render = [figures[k] for k in names]
    try:
        pngs = parallel_map(_render_one, range(len(names)), workers)
    finally:
        for item in _to_render:
            plt.close(item.fig)
        _to_render = []
    return {**figures, **dict(zip(names, pngs))}


#: at most this many points per curve in an interactive figure; the run directories keep the full data
DISPLAY_POINTS = 1200


def decimate(x: np.ndarray, y: np.ndarray, points: int = DISPLAY_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most ``points`` samples of the curve (x, y) for display: each of ``points // 2`` equal runs of
    samples keeps its smallest and its largest y, in their order, so that peaks and spikes survive."""
    n = len(y)
    if n <= points:
        return np.asarray(x), np.asarray(y)
    bounds = np.linspace(0, n, points // 2 + 1).astype(int)
    keep: list[int] = []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        seg = y[lo:hi]
        a, b = lo + int(np.argmin(seg)), lo + int(np.argmax(seg))
        keep.extend((a, b) if a <= b else (b, a))
    idx = np.array(keep)
    return np.asarray(x)[idx], np.asarray(y)[idx]


def _round(values: np.ndarray) -> list:
    """Five significant digits (the display's precision), NaN as None: the JSON of an interactive figure."""
    return [None if not np.isfinite(v) else float(f"{v:.5g}") for v in np.asarray(values, float)]


def interactive(figures: dict) -> dict[str, dict]:
    """name → traces of every figure in ``figures`` drawn with its data kept (`panels`), with
    ``.json`` in place of ``.png``: what the report's interactive figures are drawn from."""
    return {
        name.removesuffix(".png") + ".json": v.traces
        for name, v in figures.items()
        if isinstance(v, PendingFigure) and v.traces is not None
    }


def force_tracking(result, leg: str, title: str = "") -> bytes:
    """F^e, F^d, F^df, F^di against time, with the event-trigger output Γ."""
    t = result.time
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(t, result.leg("F_e", leg), label="$F^e$ contact force", lw=1.4)
    ax.plot(t, result.leg("F_d", leg), "k--", label="$F^d$ target", lw=1)
    ax.plot(t, result.leg("F_df", leg), label="$F^{df}$ (FDFE)", lw=0.9, alpha=0.8)
    ax.plot(t, result.leg("F_di", leg), label="$F^{di}$ (FCAC)", lw=0.7, alpha=0.6)
    f = result.leg("F_e", leg)
    lo, hi = min(np.min(f), 0.0), np.max(f)
    ax.set_ylim(lo - 0.1 * (hi - lo + 1), hi + 0.25 * (hi - lo + 1))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [N]")
    ax2 = ax.twinx()
    ax2.fill_between(t, 0, result.leg("gamma", leg), color="tab:red", alpha=0.12, step="post", label="Γ")
    ax2.set_ylim(0, 4)
    ax2.set_yticks([0, 1])
    ax2.set_ylabel("Γ")
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    ax.set_title(title or f"foot force, leg {leg}")
    ax.grid(alpha=0.3)
    return png(fig)


def foot_position(result, leg: str, k_e: float, target_force: float, title: str = "") -> bytes:
    """Foot height and terrain against the foot's x (Fig. 17 style)."""
    x = result.leg("foot_x", leg)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(x, result.leg("terrain_height", leg), "k-", label="terrain $X^e$", lw=1.2)
    ax.plot(
        x, result.leg("terrain_height", leg) - target_force / k_e, "k:", label="ideal foot path ($X^e - F^d/k^e$)", lw=1
    )
    ax.plot(x, result.leg("foot_height", leg), label="foot $X^a$", lw=1.4)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("height [m]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title(title or f"foot position vs terrain, leg {leg}")
    return png(fig)


def run_overview(result, k_e: float, target_force: float, title: str = "") -> bytes:
    """One compact figure of a whole run (``vtfic run --plots``): per leg a row of two panels, the contact
    force F^e with its targets F^d and F^di [N] against time [s], and the foot height against the terrain
    and the ideal path X^e − F^d/k^e [m] against the foot's x [m]; then the body's pitch and roll [°] when
    the plant has a body.  Curves are decimated for display (`decimate`, peaks kept)."""
    t, has_body = result.time, "pitch" in result.body
    rows = len(result.leg_names) + (1 if has_body else 0)
    fig, axes = plt.subplots(rows, 2, figsize=(11, 1.55 * rows + 0.7), squeeze=False)
    for row, leg in enumerate(result.leg_names):
        ax_f, ax_x = axes[row]
        for name, style, label in (("F_e", "-", "$F^e$"), ("F_d", "k--", "$F^d$"), ("F_di", "-", "$F^{di}$")):
            ax_f.plot(*decimate(t, result.leg(name, leg)), style, lw=0.9, label=label)
        ax_f.set_ylabel(f"{leg} [N]", fontsize=8)
        x, ground = result.leg("foot_x", leg), result.leg("terrain_height", leg)
        ax_x.plot(*decimate(x, ground), "k-", lw=0.9, label="terrain $X^e$")
        ax_x.plot(*decimate(x, ground - target_force / k_e), "k:", lw=0.8, label="ideal path")
        ax_x.plot(*decimate(x, result.leg("foot_height", leg)), lw=0.9, label="foot $X^a$")
        ax_x.set_ylabel(f"{leg} [m]", fontsize=8)
    if has_body:
        ax_a, ax_z = axes[-1]
        for name in ("pitch", "roll"):
            ax_a.plot(*decimate(t, np.degrees(result.body[name])), lw=0.9, label=name)
        ax_a.set_ylabel("attitude [°]", fontsize=8)
        ax_z.plot(*decimate(t, result.body["body_height"]), lw=0.9, label="body height")
        ax_z.set_ylabel("z [m]", fontsize=8)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in axes[0]:
        ax.legend(fontsize=6, ncol=3, loc="upper right")
    if has_body:
        for ax in axes[-1]:
            ax.legend(fontsize=6, ncol=2, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]", fontsize=8)
    axes[-2 if has_body else -1, 1].set_xlabel("foot x [m]", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return png(fig)


def overlay(
    curves: dict[str, tuple[np.ndarray, np.ndarray]],
    xlabel: str,
    ylabel: str,
    title: str,
    hline: float | None = None,
    band: float | None = None,
) -> bytes:
    """Several labelled curves on one axis (e.g. FCAC orders)."""
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for label, (x, y) in curves.items():
        ax.plot(x, y, label=label, lw=1.2)
    if hline is not None:
        ax.axhline(hline, color="k", ls="--", lw=0.8)
        if band is not None:
            ax.axhspan(hline - band, hline + band, color="k", alpha=0.07)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return png(fig)


def panels(
    rows: list[tuple[str, dict[str, tuple[np.ndarray, np.ndarray]]]],
    xlabel: str,
    ylabel: str,
    hline: float | None = None,
    styles: dict[str, str] | None = None,
    vlines: dict[str, float] | None = None,
) -> bytes:
    """Stacked panels sharing x, each with labelled curves (paper-style comparison figures)."""
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 2.3 * len(rows) + 0.6), sharex=True, squeeze=False)
    for ax, (title, curves) in zip(axes[:, 0], rows):
        for label, (x, y) in curves.items():
            ax.plot(x, y, (styles or {}).get(label, "-"), label=label, lw=1.1)
        if hline is not None:
            ax.axhline(hline, color="k", ls="--", lw=0.7)
        for i, (label, xv) in enumerate((vlines or {}).items()):
            ax.axvline(xv, color=f"C{i + 3}", ls=":", lw=1, label=label if ax is axes[0, 0] else None)
        ax.set_title(title, fontsize=9)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
    axes[-1, 0].set_xlabel(xlabel)
    fig.tight_layout()
    traces = {
        "xlabel": xlabel,
        "ylabel": ylabel,
        "hline": hline,
        "vlines": vlines or {},
        "rows": [
            {
                "title": title,
                "curves": [
                    {
                        "label": label,
                        "style": (styles or {}).get(label, "-"),
                        **dict(zip(("x", "y"), map(_round, decimate(np.asarray(x), np.asarray(y))))),
                    }
                    for label, (x, y) in curves.items()
                ],
            }
            for title, curves in rows
        ],
    }
    return png(fig, traces)
