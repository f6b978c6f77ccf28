"""Named experiments (``vtfic experiment NAME``) and the full reproduction (``vtfic reproduce``)."""

from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Callable, Optional

from .. import __version__
from ..analysis import stability
from ..control import ContactModelParams, ImpedanceParams
from ..report import reproduction as report
from . import claims, hexapod, single_leg

#: name → (results key, description, function)
EXPERIMENTS: dict[str, tuple[str, str, Callable]] = {
    "single-slope": ("hexapod_single_slope", "six-leg robot, single slope, every preset × 4 speeds "
                     "(Tables 2–3, Figs. 17–19)", hexapod.single_slope),
    "muddy-road": ("hexapod_muddy_road", "six-leg robot, muddy road with/without event trigger (Figs. 13–14)",
                   hexapod.muddy_road),
    "multi-slope": ("hexapod_multi_slope", "six-leg robot, multi-slope course at 1 m/s (Table 4, Figs. 21–23)",
                    hexapod.multi_slope),
    "literal-failure": ("literal_failure", "single leg: the paper-literal FDFE beside IC, and the flaw isolated",
                        single_leg.literal_failure),
    "slope-table": ("slope_table", "single leg: every preset × speed × contact model on the single slope",
                    single_leg.slope_table),
    "fcac": ("fcac", "single leg: FCAC comparison, 600 N step from zero (C8)", single_leg.fcac_comparison),
}
STABILITY_PERIODS = (1e-3, 2e-3, 5e-3, 7e-3, 10e-3)


def stability_results(error: float = 600.0, power: float = 3.0) -> dict:
    res = stability.analysis_table(ImpedanceParams(), ContactModelParams(), STABILITY_PERIODS, (1.0,), error, power)
    res["error_N"], res["power"] = error, power
    return res


def run(names: list[str], out: Path, fast: bool = False, progress: Optional[Callable[[str], None]] = None,
        command: str = "reproduce", workers: int | None = None) -> Path:
    """Run the named experiments and write the report into ``out``."""
    t0 = time.perf_counter()
    results, figures, walls = {}, {}, {}
    for name in names:
        key, _, fn = EXPERIMENTS[name]
        t1 = time.perf_counter()
        results[key], figs = fn(fast=fast, progress=progress, workers=workers)
        walls[name] = time.perf_counter() - t1
        figures.update(figs)
        if progress:
            progress(f"{name} done in {walls[name]:.1f} s")
    results["stability"] = stability_results()
    results["claims"] = claims.evaluate(results)
    meta = {"command": command, "version": __version__, "fast": fast, "wall_s": time.perf_counter() - t0,
            "experiment_wall_s": walls,
            "python": platform.python_version(), "machine": platform.machine()}
    return report.write(out, results, figures, meta)
