"""``vtfic sweep``: spec validation, rows equal to single runs, resume after SIGKILL, failures, outputs, and
a two-worker local Ray instance that listens on the loopback only."""

import csv
import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

import browser

from vtfic import sweep
from vtfic.cli import main
from vtfic.sim.api import run_many
from vtfic.validation import ConfigError, validated

SMALL = {
    "scenario": "single-slope", "plant": "hexapod", "set": {"run.x_end": 0.5},
    "grid": {"speed": [1.0, 2.0], "control.preset": ["ic", "vtfic"]},
    "random": {"samples": 2, "seed": 3, "params": {"plant.k_e": {"loguniform": [3000, 9000]},
                                                   "seed": {"integers": [0, 50]}}},
    "metrics": ["dev_f.RM.upslope", "dev_f.RM.all", "max_abs_roll_deg"],
    "chunk": 3,
}


def _spec(**changes) -> sweep.SweepSpec:
    return sweep.SweepSpec(**{**SMALL, **changes})


def _write(tmp_path: Path, data: dict, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _rows(path: Path, drop=("wall_s",)) -> list[dict]:
    with open(path) as fh:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(fh)]


@pytest.mark.parametrize("changes, words", [
    ({"grdi": {"speed": [1.0]}}, ["grdi"]),
    ({"grid": {"speed": []}}, ["grid.speed", "at least one"]),
    ({"metrics": []}, ["metrics"]),
    ({"random": {"samples": 0, "params": {}}}, ["random.samples", ">= 1"]),
    ({"random": {"params": {"plant.k_e": {"loguniform": [0, 10]}}}}, ["plant.k_e", "low must be > 0"]),
    ({"random": {"params": {"plant.k_e": {"normal": [0, 1]}}}}, ["plant.k_e", "uniform"]),
    ({"random": {"params": {"speed": {"uniform": [1, 2]}}}}, ["speed", "both in grid and in random"]),
    ({"set": {"speed": 1.0}}, ["speed", "both fixed in set and swept"]),
    ({"keep": "everything"}, ["keep", "'metrics'"]),
])
def test_bad_specs_are_refused_naming_the_key(changes, words):
    with pytest.raises(ConfigError) as exc:
        validated(sweep.SweepSpec, {**SMALL, **changes})
    for w in words:
        assert w in str(exc.value), str(exc.value)


@pytest.mark.parametrize("changes, words", [
    ({"grid": {"speed": [1.0, -2.0]}}, ["speed", "-2.0"]),
    ({"grid": {"plant.k_ee": [1.0]}}, ["k_ee"]),
    ({"metrics": ["dev_f.RM.sideways"]}, ["dev_f.RM.sideways", "metrics.json"]),
])
def test_bad_values_and_metric_paths_exit_with_code_2(tmp_path, changes, words):
    spec = _write(tmp_path, {**SMALL, **changes})
    r = CliRunner().invoke(main, ["sweep", str(spec), "--out", str(tmp_path / "out"), "--quiet"])
    assert r.exit_code == 2, r.output
    for w in words:
        assert w in r.output, r.output
    assert not (tmp_path / "out" / "runs.csv").exists()


def test_runs_ids_and_draws_are_fixed_by_the_spec():
    spec = _spec()
    assert spec.size() == 8 and sweep.run_id(7, 8) == "7" and sweep.run_id(7, 100) == "07"
    vals = [sweep.values(spec, i) for i in range(spec.size())]
    assert [(v["speed"], v["control.preset"]) for v in vals[::2]] == [(1.0, "ic"), (1.0, "vtfic"), (2.0, "ic"),
                                                                     (2.0, "vtfic")]
    assert vals == [sweep.values(spec, i) for i in range(spec.size())]   # deterministic
    assert len({v["plant.k_e"] for v in vals}) == 8 and all(3000 <= v["plant.k_e"] <= 9000 for v in vals)
    assert all(isinstance(v["seed"], int) and 0 <= v["seed"] <= 50 for v in vals)


def test_plot_requests_are_checked_and_all_means_every_metric_against_every_key():
    spec = _spec()
    assert sweep.plot_requests(spec, ()) == []
    assert sweep.plot_requests(spec, ("all",)) == [(m, k) for m in spec.metrics for k in spec.swept]
    assert sweep.plot_requests(spec, ("dev_f.RM.all:speed", "dev_f.RM.all:speed")) == [("dev_f.RM.all", "speed")]
    for bad, needle in (("dev_f.RM.all", "expected METRIC:KEY"), ("nope:speed", "not one of the spec's metrics"),
                        ("dev_f.RM.all:k_e", "not a swept key")):
        with pytest.raises(ConfigError, match=needle):
            sweep.plot_requests(spec, (bad,))


@pytest.mark.slow
def test_local_rows_equal_single_runs_and_every_output_is_written(tmp_path):
    spec = _spec()
    res = sweep.run(spec, tmp_path / "out", workers=2, plots=("dev_f.RM.all:speed:control.preset", "dev_f.RM.all:speed"))
    assert res == {**res, "runs": 8, "failed": 0, "done_before": 0}
    out = tmp_path / "out"
    rows = _rows(out / "runs.csv", drop=())
    assert [r["run_id"] for r in rows] == [str(i) for i in range(8)]
    assert list(rows[0]) == sweep.columns(spec)
    base = sweep.base_scenario(spec)
    scenarios = [sweep.scenario_of(base, sweep.values(spec, i)) for i in range(8)]
    for row, run in zip(rows, run_many(scenarios, workers=1)):
        assert row["status"] == "ok" and row["error"] == ""
        for m in spec.metrics:
            assert row[m] == sweep._csv_value(sweep.metric(run.metrics.to_json(), m))   # repr round-trips: exact
    import pyarrow.parquet as pq
    table = pq.read_table(out / "runs.parquet").to_pylist()
    assert [t["run_id"] for t in table] == [r["run_id"] for r in rows]
    assert [t["dev_f.RM.all"] for t in table] == [float(r["dev_f.RM.all"]) for r in rows]
    assert any(r["dev_f.RM.all"] != "" for r in rows)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["runs"] == 8
    for name in ("runs.csv", "runs.parquet", "sweep.yaml", "summary.md",
                 "figures/heat_dev_f_RM_all__speed__control_preset.png", "figures/dev_f_RM_all__speed.png"):
        assert name in manifest["files"], name
    assert sorted((out / "figures").glob("*.png")) == sorted(out / n for n in manifest["files"] if n.endswith(".png"))
    assert len(list((out / "figures").glob("*.png"))) == 2   # only what --plot asked for
    assert "8 runs: 8 ok, 0 failed" in (out / "summary.md").read_text()
    assert "summary.html" in manifest["files"] and "figures/heat_dev_f_RM_all__speed__control_preset.json" in \
        manifest["files"]
    grids = json.loads((out / "figures" / "heat_dev_f_RM_all__speed__control_preset.json").read_text())
    cells = [v for p in grids["panels"] for row in p["z"] for v in row]
    means = [np.mean([float(r["dev_f.RM.all"]) for r in rows if (r["speed"], r["control.preset"]) == key])
             for key in {(r["speed"], r["control.preset"]) for r in rows}]
    assert sorted(cells) == pytest.approx(sorted(means), abs=1e-12)   # each cell the mean of its draws
    if importlib.util.find_spec("plotly"):                        # the heat map, interactive, in a browser
        found = browser.inspect(out / "summary.html", screenshot="sweep-summary.png")
        browser.assert_clean(found)
        assert found["figures"] == 1


def test_a_resumed_sweep_does_again_the_runs_that_other_code_made(tmp_path):
    out = tmp_path / "out"
    spec = _spec(grid={"control.preset": ["ic"]}, random={"samples": 2, "params": {}}, chunk=1)
    sweep.run(spec, out, workers=1)
    first = _rows(out / "runs.csv")
    older = out / "chunks" / "0-0.json"                      # as if an earlier vtfic had made run 0
    chunk = json.loads(older.read_text())
    assert chunk["code_sha256"] == sweep.code_sha256()
    chunk["code_sha256"], chunk["rows"][0]["dev_f.RM.all"] = "0" * 64, 12345.0
    older.write_text(json.dumps(chunk))
    res = sweep.run(spec, out, workers=1)
    assert (res["done_before"], res["stale"]) == (1, 1)
    assert _rows(out / "runs.csv") == first                  # the old row is gone, run 0 made again
    assert json.loads(older.read_text())["code_sha256"] == sweep.code_sha256()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["code_sha256"] == sweep.code_sha256()


def test_a_worker_with_other_code_refuses_its_chunk():
    job = {"spec": _spec().model_dump(mode="json"), "indices": [0], "total": 8, "keep_runs": False,
           "code_sha256": "0" * 64}
    with pytest.raises(ConfigError, match="worker runs other vtfic code .*install the same vtfic on every node"):
        sweep.run_chunk(job)


@pytest.mark.slow
def test_the_same_spec_resumes_and_another_is_refused(tmp_path):
    out = tmp_path / "out"
    sweep.run(_spec(), out, workers=1)
    first = (out / "runs.csv").read_text()
    res = sweep.run(_spec(), out, workers=1)
    assert res["done_before"] == 8
    assert _rows(out / "runs.csv") == [{k: v for k, v in r.items() if k != "wall_s"}
                                        for r in csv.DictReader(first.splitlines())]
    with pytest.raises(ConfigError, match="another spec"):
        sweep.run(_spec(metrics=["dev_f.RM.all"]), out, workers=1)


@pytest.mark.slow
def test_a_sweep_killed_at_any_moment_and_resumed_gives_the_same_table(tmp_path):
    spec = _write(tmp_path, {**SMALL, "chunk": 1})
    ref = tmp_path / "ref"
    sweep.run(sweep.load_spec(spec), ref, workers=1)   # the uninterrupted sweep, in this process
    expected = _rows(ref / "runs.csv")
    cmd = [sys.executable, "-m", "vtfic.cli", "sweep", str(spec), "--quiet", "--workers", "1", "--out"]
    for trial, wait_for in enumerate((0, 3)):   # killed before any chunk is stored, and after three
        out = tmp_path / f"killed{trial}"
        proc = subprocess.Popen(cmd + [str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list((out / "chunks").glob("*.json"))) >= wait_for and (wait_for or (out / "sweep.yaml").exists()):
                break
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert proc.returncode == -signal.SIGKILL, "the kill must land while the sweep runs"
        assert not (out / "manifest.json").exists()
        subprocess.run(cmd + [str(out)], check=True, capture_output=True)
        assert _rows(out / "runs.csv") == expected, trial
        assert json.loads((out / "manifest.json").read_text())["status"] == "complete"


def test_failed_runs_are_recorded_with_their_error_and_exit_1(tmp_path):
    data = {**SMALL, "grid": {"speed": [1.0]}, "random": {"samples": 6, "seed": 0, "params": {
        "control.target_force": {"uniform": [-400.0, 800.0]}}}}
    seed = next(s for s in range(100) if sweep.draw(sweep.SweepSpec(**{
        **data, "random": {**data["random"], "seed": s}}), 0)["control.target_force"] > 100)
    data["random"]["seed"] = seed
    spec = sweep.SweepSpec(**data)
    bad = [i for i in range(6) if sweep.values(spec, i)["control.target_force"] <= 0]
    assert bad, "the draws must include a refused target force"
    path = _write(tmp_path, data)
    r = CliRunner().invoke(main, ["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert r.exit_code == 1, r.output
    rows = _rows(tmp_path / "out" / "runs.csv")
    assert [i for i, row in enumerate(rows) if row["status"] == "failed"] == bad
    assert all("target_force" in rows[i]["error"] for i in bad)
    assert all(rows[i]["status"] == "ok" for i in range(6) if i not in bad)


def test_keep_run_writes_every_run_directory(tmp_path):
    from vtfic.sim.results import load_run
    spec = _spec(grid={"speed": [1.0]}, random=None, keep="run")
    sweep.run(spec, tmp_path / "out", workers=1)
    rec = load_run(tmp_path / "out" / "runs" / "0")
    assert rec.status == "complete", rec.reason


def _listening() -> set:
    out = set()
    for fam, path in ((socket.AF_INET, "/proc/net/tcp"), (socket.AF_INET6, "/proc/net/tcp6")):
        for line in Path(path).read_text().splitlines()[1:]:
            parts = line.split()
            if parts[3] != "0A":   # LISTEN
                continue
            addr, port = parts[1].split(":")
            raw = bytes.fromhex(addr)
            if fam == socket.AF_INET:
                ip = socket.inet_ntop(fam, raw[::-1])
            else:
                ip = socket.inet_ntop(fam, b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
            out.add((ip, int(port, 16)))
    return out


@pytest.mark.slow
def test_a_local_ray_instance_gives_the_local_rows_retries_a_dead_worker_and_listens_on_the_loopback(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'vtfic[ray]')")
    if not Path("/proc/net/tcp").exists():
        pytest.skip("needs /proc/net/tcp to list listening sockets")
    sweep.run(_spec(), tmp_path / "local", workers=2)
    before = _listening()
    saved = os.environ.get(sweep.LOCAL_ONLY_ENV[0])
    os.environ[sweep.DIE_ONCE_ENV] = str(tmp_path)   # the worker taking run 1's chunk dies once
    try:
        assert sweep.ray_init("auto", 2)
        sweep.run(_spec(), tmp_path / "ray", workers=2, ray="auto")
        assert (tmp_path / "died").exists(), "a worker died mid-task and its task was retried"
        opened = _listening() - before
        assert opened, "Ray listens somewhere"
        loopback = {"127.0.0.1", "::1", "::ffff:127.0.0.1"}
        assert {ip for ip, _ in opened} <= loopback, sorted(opened)
        other = {"spec": _spec().model_dump(mode="json"), "indices": [0], "total": _spec().size(),
                 "keep_runs": False, "code_sha256": "0" * 64}
        with pytest.raises(ConfigError) as refused:   # as itself, in one line: not Ray's wrapped traceback
            sweep.ray_get(ray.remote(sweep.run_chunk).remote(other))
        assert "worker runs other vtfic code" in str(refused.value) and "\n" not in str(refused.value)
    finally:
        ray.shutdown()
        os.environ.pop(sweep.DIE_ONCE_ENV, None)
        if saved is None:
            os.environ.pop(sweep.LOCAL_ONLY_ENV[0], None)
        else:
            os.environ[sweep.LOCAL_ONLY_ENV[0]] = saved
    assert _rows(tmp_path / "ray" / "runs.csv") == _rows(tmp_path / "local" / "runs.csv")
    assert np.isfinite([float(r["dev_f.RM.all"]) for r in _rows(tmp_path / "ray" / "runs.csv")]).all()


@pytest.mark.slow
def test_a_local_worker_that_dies_mid_task_has_its_chunk_retried(tmp_path, monkeypatch):
    sweep.run(_spec(), tmp_path / "ref", workers=1)
    monkeypatch.setenv(sweep.DIE_ONCE_ENV, str(tmp_path))
    sweep.run(_spec(), tmp_path / "out", workers=2)
    assert (tmp_path / "died").exists()
    assert _rows(tmp_path / "out" / "runs.csv") == _rows(tmp_path / "ref" / "runs.csv")


def test_an_unresolved_range_is_refused_not_drawn_as_a_choice():
    """A spec built in code keeps `{range: [uniform]}` as it is; drawing from it once picked the word
    "uniform" as a choice.  load_spec resolves the range to the field's bounds."""
    spec = _spec(random={"samples": 1, "params": {"plant.k_e": {"range": ["uniform"]}}})
    with pytest.raises(ConfigError, match=r"random.params.plant.k_e .*range is not resolved"):
        sweep.draw(spec, 0)


def test_a_sweep_of_fewer_chunks_than_workers_runs_each_chunk_on_every_worker(tmp_path, monkeypatch):
    """The leaderboard's families are one chunk each: a chunk run as one pool task ran its batch on one core
    (MuJoCo's runs one after another, the other core idle).  Such a chunk's batch now gets every worker."""
    from vtfic.sim import api as sim_api

    seen: list[int | None] = []
    real = sim_api.run_batch

    def spy(scenarios, workers=None, progress=None):
        if len(scenarios) > 1:   # not the spec check's one-run probe
            seen.append(workers)
        return real(scenarios, workers, progress)

    monkeypatch.setattr(sim_api, "run_batch", spy)
    one = _spec(chunk=10_000)   # every run in one chunk
    sweep.run(one, tmp_path / "one", workers=2)
    assert seen == [2]
    seen.clear()
    sweep.run(one, tmp_path / "ref", workers=1)
    assert seen == [1]
    assert _rows(tmp_path / "one" / "runs.csv") == _rows(tmp_path / "ref" / "runs.csv")


def test_sweeps_run_together_give_each_its_own_rows_in_one_batch_and_resume(tmp_path, monkeypatch):
    """`sweep.run_together` (the leaderboard's families): each sweep's directory holds what `sweep.run` would
    write there, all their runs went through one `run_batch`, and a second call finds every run done."""
    from vtfic.sim import api as sim_api

    specs = [_spec(), _spec(grid={"speed": [1.5], "control.preset": ["ic", "recommended"]})]
    for k, spec in enumerate(specs):
        sweep.run(spec, tmp_path / f"alone{k}", workers=1)
    sizes: list[int] = []
    real = sim_api.run_batch

    def spy(scenarios, workers=None, progress=None):
        if len(scenarios) > 1:   # not the spec check's one-run probe
            sizes.append(len(scenarios))
        return real(scenarios, workers, progress)

    monkeypatch.setattr(sim_api, "run_batch", spy)
    res = sweep.run_together([(spec, tmp_path / f"together{k}") for k, spec in enumerate(specs)], workers=2)
    assert [r["runs"] for r in res] == [8, 4] and [r["done_before"] for r in res] == [0, 0]
    assert sizes == [12]
    for k in range(2):
        assert _rows(tmp_path / f"together{k}" / "runs.csv") == _rows(tmp_path / f"alone{k}" / "runs.csv")
        assert json.loads((tmp_path / f"together{k}" / "manifest.json").read_text())["status"] == "complete"
    again = sweep.run_together([(spec, tmp_path / f"together{k}") for k, spec in enumerate(specs)], workers=2)
    assert [r["done_before"] for r in again] == [8, 4] and sizes == [12]
    monkeypatch.setattr(sweep, "TOGETHER_MAX", 8)   # whole chunks (3, 3, 2 | 3, 1 runs) up to 8 runs a batch
    sizes.clear()
    sweep.run_together([(spec, tmp_path / f"grouped{k}") for k, spec in enumerate(specs)], workers=2)
    assert sizes == [8, 4]
    for k in range(2):
        assert _rows(tmp_path / f"grouped{k}" / "runs.csv") == _rows(tmp_path / f"alone{k}" / "runs.csv")
