"""``python -m vtfic.warm [--tests] MARKER``: compile and cache the numba kernels once, as part of setting up
(``scripts/setup-venv.sh``; ``scripts/test.sh`` adds ``--tests``).

The first use of each kernel after an install or an edit of a kernel source compiles it (about a minute and a
half on the 2-core machine, for every path below); the cache is on disk (`vtfic.kernels`). This runs the
compiled paths the tools use on tiny inputs — the single-leg and six-leg fused loops, a batch of robots, the
runner's loop with the forward sensor (the reduced plant's compiled steps, the map's kernels and the
controller called from Python), the six-leg loop's variant that compiled and called-back plain-Python steps of
the API share (the leaderboard's preview-mpc), and the compiled MuJoCo loop and the runner's MuJoCo loop when
the extra is installed — so that the first reproduction does not pay the compile inside its own time.
``--tests`` adds the paths only the test suite takes: the runner's loop over compiled parts (a run with a
fault), a controller of the API (the wrapped step's two phases, and the single leg's variant for it), and the
Gymnasium environments' batch steps where the extra is installed. Compiled inside it, they made a fresh clone's quick
suite take 187 s, against 116–123 s with them compiled first; a reproduction does not need them. Each level
writes MARKER with the stamp of the sources it compiled, and does nothing while the stamp matches
(idempotent).
"""

from __future__ import annotations

import importlib.util
import multiprocessing as mp
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .kernels import sources_stamp
from .sim.api import run_batch, run_scenario
from .sim.scenario import scenario
from .validation import Params


class NominalTargets:
    """A controller of the API that returns the nominal target on every leg (warms the wrapped step)."""

    level = "target"

    # the base is the module's Params (validation.Params: the class body binds the name only after it);
    # mypy resolves it to this class itself, a false positive
    class Params(Params):  # type: ignore[misc]
        pass

    @staticmethod
    def init(params, plant, obs):
        """No state: the step needs none."""
        return None

    @staticmethod
    def step(params, state, obs):
        """The state unchanged, the nominal target ``obs.target_force`` [N] on every leg (the shape of
        ``obs.force``) and no diagnostics."""
        return state, np.full(np.shape(obs.force), obs.target_force), {}


def _short():
    """The single slope cut to 50 ms: long enough to reach every compiled path."""
    return scenario("single-slope").replace({"run.x_end": 0.05})


FAULT = [{"kind": "force-dropout", "leg": "RM", "start": 0.01, "end": 0.03}]
API_CONTROLLER = {"control.preset": f"{__name__}:NominalTargets"}


def _has(extra_module: str) -> bool:
    return importlib.util.find_spec(extra_module) is not None


def _leg() -> None:
    run_scenario(_short().replace({"plant.kind": "leg"}), backend="numba")


def _hexapod() -> None:
    short = _short()
    run_scenario(short.replace({"plant.kind": "hexapod"}), backend="numba")
    run_batch([short, short.replace({"speed": 1.5})], workers=1)


#: the forward sensor read by map-preview (a controller of the API over a built-in chain), as the preview
#: experiment runs it: the runner's loop, the map's kernels and the wrapped built-in step
PREVIEWED = {"sensors.preview.enabled": True, "control.preset": "map-preview"}


def _hexapod_runner() -> None:
    """The runner's loop over the reduced plant's compiled steps, with the forward sensor (`PREVIEWED`)."""
    run_scenario(_short().replace({"plant.kind": "hexapod", **PREVIEWED}), backend="numba")


def _mujoco_loop() -> None:
    """Fault-free: the compiled MuJoCo loop (`vtfic.sim.mujoco_loop`)."""
    run_scenario(_short().replace({"plant.kind": "mujoco"}), backend="numba")


def _mujoco_runner() -> None:
    """The runner's MuJoCo loop with the forward sensor (`PREVIEWED`): the measurement and the controller called
    from Python."""
    run_scenario(_short().replace({"plant.kind": "mujoco", **PREVIEWED}), backend="numba")


def _faulty(plant: str) -> None:
    """The runner's loop over compiled parts (a fault's injector is Python)."""
    run_scenario(_short().replace({"plant.kind": plant, "faults": FAULT}), backend="numba")


def _api_faulty() -> None:
    """With a fault, the runner's loop: the wrapped step's two phases around the Python step."""
    run_scenario(_short().replace({**API_CONTROLLER, "faults": FAULT}), backend="numba")


def _api(plant: str) -> None:
    """Fault-free, the compiled loops' variant for controllers of the API."""
    run_scenario(_short().replace({**API_CONTROLLER, "plant.kind": plant}), backend="numba")


def _gym(plant: str) -> None:
    """The environments' batch steps."""
    from .gym import VtficEnv

    env = VtficEnv(plant=plant, set={"run.x_end": 0.05})
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))


def paths(tests: bool = False) -> list[tuple[Callable, tuple]]:
    """The compiled paths to run once: the tools' (`warm`), or those the test suite takes beyond them
    (``tests``), each a module-level function and its arguments, the longest compiles first."""
    if not tests:
        tools: list[tuple[Callable, tuple]] = (
            [(_mujoco_loop, ()), (_hexapod, ())] if _has("mujoco") else [(_hexapod, ())]
        )
        # the six-leg loop's variant for controllers of the API: the leaderboard's preview-mpc runs take it (in
        # a fresh clone's first reproduction it compiled inside the leaderboard's time, about 50 s of it)
        tools += [(_api, ("hexapod",)), (_leg, ()), (_hexapod_runner, ())]
        return tools + ([(_mujoco_runner, ())] if _has("mujoco") else [])
    # on MuJoCo a controller of the API takes the runner's loop (vtfic.sim.mujoco_loop): no variant of its own
    out: list[tuple[Callable, tuple]] = [(_api, ("leg",))]
    out += [(_faulty, ("hexapod",)), (_faulty, ("leg",)), (_api_faulty, ())]
    return out + ([(_gym, (plant,)) for plant in ("leg", "hexapod")] if _has("gymnasium") else [])


def _call(item: tuple[Callable, tuple]) -> None:
    fn, args = item
    fn(*args)


def warm(tests: bool = False, workers: int | None = None) -> None:
    """Run every compiled path (`paths`) once on a short scenario, the results discarded; on ``workers``
    processes (default: two where there are two cores), each compiling and caching the kernels its paths
    take.  The paths share the controller's step, which each loop compiles into itself (numba optimises a
    caller with its callees), so two processes do little twice: on the 2-core EPYC, from a cold cache, the
    tools' paths took 170 s one after another and 85 s on two processes, the tests' 75 s more (2026-12-25)."""
    items = paths(tests)
    n = min(workers if workers is not None else 2, os.cpu_count() or 1, len(items))
    if n <= 1:
        for item in items:
            _call(item)
        return
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    with ctx.Pool(n) as pool:
        pool.map(_call, items, chunksize=1)


def main(argv: list[str]) -> int:
    """Run `warm` (the tests' paths with ``--tests``) unless the marker file, the first other
    argument, already holds the current stamp of the kernel sources; then write the stamp there.  Returns 0."""
    tests = "--tests" in argv
    rest = [a for a in argv if a != "--tests"]
    marker = Path(rest[0]) if rest else None
    stamp = sources_stamp()
    if marker is not None and marker.exists() and marker.read_text().strip() == stamp:
        return 0
    warm(tests)
    if marker is not None:
        marker.write_text(stamp + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
