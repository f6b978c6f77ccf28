"""Write tests/golden/controllers/runs.json: the figures of a sample of runs, to catch a change of any
controller's behaviour in a refactor (tests/test_golden.py).

    python tests/golden/controllers/make_golden.py
    python tests/golden/controllers/make_golden.py PRESET "why"   # that preset's cases only

Rerun it only for a change of behaviour that is meant, and say why in the commit.  The file records the
commit it was made at and the package versions (numpy, numba: round-off may differ across them).
"""

import json
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np

from vtfic.control import PRESET_OPTIONS
from vtfic.sim.api import run_batch
from vtfic.sim.scenario import scenario

HERE = Path(__file__).parent
CASES = [("single-slope", "hexapod"), ("single-slope", "leg"), ("multi-slope", "hexapod"), ("iso8608-road", "hexapod")]
FIGURES = ("dev_f", "max_abs_pitch_deg", "max_abs_roll_deg", "max_pos_err_m", "guard_trips")
SECONDS = 1.5


def scenarios():
    """(key, scenario) of every preset over CASES, each cut to its first SECONDS of simulated time."""
    out = []
    for name, plant in CASES:
        for preset in PRESET_OPTIONS:
            sc = scenario(name).replace({"plant.kind": plant, "control.preset": preset})
            if sc.run.x_end is not None:
                sc = sc.replace({"run.x_end": sc.run.x_start + SECONDS * sc.speed})
            else:
                sc = sc.replace({"run.duration": SECONDS})
            out.append((f"{name}/{plant}/{preset}", sc))
    return out


def figures(run) -> dict:
    """What is compared: dev_f per leg and phase [N], the peak pitch and roll [deg], the largest position
    error [m], the guard trips, the mode changes and the last command [m/s]."""
    m = run.metrics.to_json()
    out = {k: m[k] for k in FIGURES if k in m}
    out["mode_changes"] = len(run.result.counters["mode_changes"])
    out["final_velocity"] = [float(v) for v in run.result.signals["cmd_velocity"][-1]]
    return out


def remake(preset: str, why: str) -> None:
    """Rerun one preset's cases and store them over the old ones, with ``why`` in the file's "remade"."""
    data = json.loads((HERE / "runs.json").read_text())
    cases = [(key, sc) for key, sc in scenarios() if key.endswith(f"/{preset}")]
    if not cases:
        raise SystemExit(f"no preset {preset!r} among {sorted(PRESET_OPTIONS)}")
    runs = run_batch([sc for _, sc in cases], workers=1)
    data["runs"].update({key: figures(run) for (key, _), run in zip(cases, runs)})
    data.setdefault("remade", {})[f"*/{preset}"] = f"{why} (numpy {np.__version__}, numba {numba.__version__})"
    (HERE / "runs.json").write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"{len(cases)} runs of {preset} rewritten in {HERE / 'runs.json'}")


if __name__ == "__main__":
    if len(sys.argv) == 3:  # make_golden.py PRESET "why": that preset's cases only
        remake(sys.argv[1], sys.argv[2])
        raise SystemExit
    cases = scenarios()
    runs = run_batch([sc for _, sc in cases], workers=1)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    data = {"made_at": commit, "numpy": np.__version__, "numba": numba.__version__,
            "runs": {key: figures(run) for (key, _), run in zip(cases, runs)}}
    (HERE / "runs.json").write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"{len(cases)} runs written to {HERE / 'runs.json'} (commit {commit})")
