"""``python -m vtfic.warm [--tests] MARKER``: compile and cache the numba kernels once, as part of setting up
(``scripts/setup-venv.sh``; ``scripts/test.sh`` adds ``--tests``).

The first use of each kernel after an install or an edit of a kernel source compiles it (about a minute and a
half on the 2-core machine, for every path below); the cache is on disk (`vtfic.kernels`). This runs the
compiled paths the tools use on tiny inputs — the single-leg and six-leg fused loops, a batch of robots, the
compiled MuJoCo loop and the runner's MuJoCo loop (with the forward sensor: its compiled measurement and the
controller called from Python), when the extra is installed — so that the first reproduction does not pay the
compile inside its own time. ``--tests`` adds the paths only the test suite takes: the runner's loop over
compiled parts (a run with a fault), a controller of the API (the wrapped step's two phases, and the compiled
loops' variant that compiled and called-back plain-Python steps share, about a minute more), and the Gymnasium
environments' batch steps where the extra is installed. Compiled inside it, they made a fresh clone's quick
suite take 187 s, against 116–123 s with them compiled first; a reproduction does not need them. Each level
writes MARKER with the stamp of the sources it compiled, and does nothing while the stamp matches
(idempotent).
"""

from __future__ import annotations

import importlib.util
import sys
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


def warm() -> None:
    """Run every compiled path of the tools once on a short scenario (the results are discarded)."""
    short = _short()
    for plant in ("leg", "hexapod"):
        run_scenario(short.replace({"plant.kind": plant}), backend="numba")
    run_batch([short, short.replace({"speed": 1.5})], workers=1)
    if importlib.util.find_spec("mujoco") is None:  # the MuJoCo extra is not installed
        return
    mujoco = short.replace({"plant.kind": "mujoco"})
    run_scenario(mujoco, backend="numba")  # fault-free: the compiled MuJoCo loop (vtfic.sim.mujoco_loop)
    # with the forward sensor: the runner's loop, the measurement and the controller called from Python
    run_scenario(mujoco.replace({"sensors.preview.enabled": True}), backend="numba")


def warm_tests() -> None:
    """The compiled paths the test suite takes beyond `warm`'s."""
    short = _short()
    fault = [{"kind": "force-dropout", "leg": "RM", "start": 0.01, "end": 0.03}]
    for plant in ("leg", "hexapod"):
        run_scenario(short.replace({"plant.kind": plant, "faults": fault}), backend="numba")
    api_controller = {"control.preset": f"{__name__}:NominalTargets"}
    # with a fault, the runner's loop: the wrapped step's two phases around the Python step
    run_scenario(short.replace({**api_controller, "faults": fault}), backend="numba")
    plants = ("leg", "hexapod", "mujoco") if importlib.util.find_spec("mujoco") is not None else ("leg", "hexapod")
    for plant in plants:  # fault-free, the compiled loops' variant for controllers of the API
        run_scenario(short.replace({**api_controller, "plant.kind": plant}), backend="numba")
    if importlib.util.find_spec("gymnasium") is None:  # the gym extra is not installed
        return
    from .gym import VtficEnv

    for plant in ("leg", "hexapod"):  # the environments' batch steps
        env = VtficEnv(plant=plant, set={"run.x_end": 0.05})
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, np.float32))


def main(argv: list[str]) -> int:
    """Run `warm` (or `warm_tests` with ``--tests``) unless the marker file, the first other
    argument, already holds the current stamp of the kernel sources; then write the stamp there.  Returns 0."""
    tests = "--tests" in argv
    rest = [a for a in argv if a != "--tests"]
    marker = Path(rest[0]) if rest else None
    stamp = sources_stamp()
    if marker is not None and marker.exists() and marker.read_text().strip() == stamp:
        return 0
    if tests:
        warm_tests()
    else:
        warm()
    if marker is not None:
        marker.write_text(stamp + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
