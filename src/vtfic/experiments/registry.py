"""Named experiments (``vtfic experiment NAME``) and the single-leg reproduction."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Optional

from .. import __version__
from ..analysis import stability
from ..control import ContactModelParams, ImpedanceParams
from ..report import single_leg as report
from . import single_leg

EXPERIMENTS: dict[str, tuple[str, Callable]] = {
    "fcac": ("FCAC comparison, 600 N step from zero (C8)", single_leg.fcac_comparison),
    "slope-table": ("every preset × speed × contact model on the single slope (C1–C3)", single_leg.slope_table),
    "literal-failure": ("the paper-literal FDFE beside IC, and the flaw isolated", single_leg.literal_failure),
}
STABILITY_PERIODS = (1e-3, 2e-3, 5e-3, 7e-3, 10e-3)


def stability_results(error: float = 600.0, power: float = 3.0) -> dict:
    res = stability.analysis_table(ImpedanceParams(), ContactModelParams(), STABILITY_PERIODS, (1.0,), error, power)
    res["error_N"], res["power"] = error, power
    return res


def run(names: list[str], out: Path, fast: bool = False,
        progress: Optional[Callable[[str], None]] = None, command: str = "reproduce") -> Path:
    """Run the named experiments and write the report into ``out``."""
    t0 = time.perf_counter()
    results, figures = {}, {}
    for name in names:
        key = name.replace("-", "_")
        key = "slope_table" if name == "slope-table" else key
        res, figs = EXPERIMENTS[name][1](fast=fast, progress=progress)
        results[key] = res
        figures.update(figs)
    results["stability"] = stability_results()
    meta = {"command": command, "version": __version__, "fast": fast, "wall_s": time.perf_counter() - t0}
    return report.write(out, results, figures, meta)
