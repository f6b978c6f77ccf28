"""docs/controllers.md's tutorial, run as it stands: a controller of the API from a run to a sweep, a tune,
the leaderboard, MuJoCo and the fake hardware, without touching vtfic's source."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vtfic.analysis.tables.leaderboard import Leaderboard
from vtfic.trajectory import read_timeseries

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "controllers.md"


def tutorial() -> str:
    text = DOC.read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    assert len(blocks) == 1, "docs/controllers.md: expected one ```bash block (the tutorial)"
    return blocks[0]


def test_the_tutorial_names_each_place_a_controller_runs():
    block = tutorial()
    for needle in ("vtfic run", "--plant mujoco", "vtfic sweep", "vtfic tune", "vtfic leaderboard", "vtfic fake-hw",
                   "--plant hw"):
        assert needle in block, needle


@pytest.mark.slow
def test_the_tutorial_runs(tmp_path):
    pytest.importorskip("mujoco")
    shutil.copytree(ROOT / "examples" / "controllers", tmp_path / "examples" / "controllers")
    (tmp_path / "out").mkdir()
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", tutorial()], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=1500)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = tmp_path / "out"
    for run in ("pd-run", "pd-mujoco", "pd-best", "pd-hw"):
        assert json.loads((out / run / "manifest.json").read_text())["status"] == "complete", run
    assert "diag.shift_RF" in read_timeseries(out / "pd-run")
    for d in ("pd-sweep", "pd-tune"):
        assert json.loads((out / d / "manifest.json").read_text())["status"] == "complete", d
    board = (out / "pd-leaderboard" / "leaderboard.md").read_text()
    assert re.search(r"\| \d \| ForcePD \| \d", board) and re.search(r"\| \d \| ic \| 1\.000", board)


@pytest.mark.slow
@pytest.mark.timeout(900)   # a leaderboard on both plants: about 4 min alone, more beside the other slow tests
def test_the_examples_are_ranked_on_both_plants(tmp_path):
    pytest.importorskip("mujoco")
    from click.testing import CliRunner
    from vtfic.cli import main
    examples = ROOT / "examples" / "controllers"
    names = ("force_pd.py:ForcePD", "admittance.py:Admittance", "extend_vtfic.py:VTFICPlusPitchDamping",
             "force_pd_numba.py:ForcePDNumba")
    args = ["leaderboard", "--fast", "--plant", "both", "--preset", "ic", "--out", str(tmp_path), "--quiet"]
    for name in names:
        args += ["--controller", str(examples / name)]
    r = CliRunner().invoke(main, args, catch_exceptions=False)
    assert r.exit_code == 0, r.output
    res = Leaderboard.model_validate(json.loads((tmp_path / "leaderboard.json").read_text()))
    for plant in ("hexapod", "mujoco"):
        table = res.plants[plant].table
        for name in names:
            row = table[str(examples / name)]
            assert row.score is not None and row.guard_trips is not None, (plant, name)
