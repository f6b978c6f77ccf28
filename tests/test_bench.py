"""`vtfic bench --quick` runs end to end and keeps its JSON's key names (README, docs/backends.md)."""

import json
import math
import subprocess
import sys

import pytest

#: the top-level keys of bench.json today; a change here is a change the README must describe
KEYS = {"machine", "quick", "repeats", "rtf", "startup_s", "controller_step_us", "controller_call_us",
        "controller_batch_robot_periods_per_s", "monitor_cost", "batch_robot_periods_per_s", "user_controllers_rtf",
        "peers", "mujoco", "hw", "run_wall_s", "gym", "bench_wall_s"}


def _numbers(node):
    if isinstance(node, dict):
        for v in node.values():
            yield from _numbers(v)
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield node


@pytest.mark.slow
@pytest.mark.timeout(1200)  # its subprocess's own limit: 163 s alone, over 300 s beside the slow set's other worker
def test_bench_quick_runs_and_keeps_its_keys(tmp_path):
    out = tmp_path / "bench.json"
    r = subprocess.run([sys.executable, "-m", "vtfic.cli", "bench", "--quick", "--out", str(out)],
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    assert set(res) >= KEYS - {"mujoco"}, sorted(KEYS - set(res))
    for name in ("ic", "vtfic", "recommended", "lqr-preview"):
        steps = res["controller_step_us"][name]
        assert steps["numba"]["6"] > 0 and steps["numba"]["1000x6"] > 0
        assert set(steps["numpy"]) == {"6"} and steps["numpy"]["6"] > 0   # uncompiled: one robot only
    assert all(math.isfinite(v) for v in _numbers(res["rtf"]))
    assert set(res["user_controllers_rtf"]) >= {"ic_python_loop", "ForcePD", "Admittance", "VTFICPlusPitchDamping",
                                                "ForcePDNumba", "ForcePDNumba_python_loop"}
    assert "controllers of the API (plain Python" in r.stdout
    for plant in ("hexapod", "leg"):   # a run as a user runs it, short and 60 s longer: both timed
        w = res["run_wall_s"][plant]
        # no order between the two is asserted: under the suite's other workers a longer run can time
        # shorter (CI, 2026-12-24: 2.97 s against 3.45 s); the figure is the bench's, never a test's
        assert w["single_slope_60s_more_s"] > 0 and w["single_slope_s"] > 0
        assert w["extra_rtf"] is None or w["extra_rtf"] > 0
    mpc = res["preview_mpc"]  # the mpc extra is in the test extra
    assert 0 < mpc["solve_us_p50"] <= mpc["solve_us_p99"] <= mpc["solve_us_max"] and mpc["rtf"] > 0
    assert "preview-mpc, reduced six-leg robot" in r.stdout
    g = res["gym"]
    assert g["single_step_us"]["hexapod"] > 0 and g["vector"][0]["env_steps_per_s"] > 0
    assert g["onnx_policy"]["inference_us"] > 0 and "Gymnasium environments" in r.stdout
