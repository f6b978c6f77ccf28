"""``python -m vtfic.warm``: compile and cache the numba kernels once, as part of setting up
(``scripts/setup-venv.sh``).

The first use of each kernel after an install or an edit of a kernel source compiles it (about a minute
and a half on the 2-core machine, for every path below); the cache is on disk (:mod:`vtfic.kernels`).
This runs the compiled paths the tools and the tests use on tiny inputs — the controller alone, the
single-leg and six-leg fused loops, a batch of robots, the MuJoCo measurement when the extra is installed
— so that the first test run, or the first reproduction, does not pay the compile inside its own time.
It writes ``.venv/.vtfic-kernels`` with the stamp of the sources it compiled, and does nothing while the
stamp matches (idempotent).
"""

from __future__ import annotations

import sys
from pathlib import Path


def warm() -> None:
    """Run every compiled path once on a short scenario (the results are discarded)."""
    from .sim.api import run_batch, run_scenario
    from .sim.scenario import scenario
    short = scenario("single-slope").replace({"run.x_end": 0.05})
    for plant in ("leg", "hexapod"):
        run_scenario(short.replace({"plant.kind": plant}), backend="numba")
    run_batch([short, short.replace({"speed": 1.5})], workers=1)
    import importlib.util
    if importlib.util.find_spec("mujoco") is None:   # the MuJoCo extra is not installed
        return
    run_scenario(short.replace({"plant.kind": "mujoco"}), backend="numba")


def main(argv: list[str]) -> int:
    from .kernels import sources_stamp
    marker = Path(argv[0]) if argv else None
    stamp = sources_stamp()
    if marker is not None and marker.exists() and marker.read_text().strip() == stamp:
        return 0
    warm()
    if marker is not None:
        marker.write_text(stamp + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
