"""Every CLI command end to end (fast mode), with exit codes and written files."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import browser
from click.testing import CliRunner

from vtfic.analysis.tables.hexapod import MultiSlope, SingleSlope
from vtfic.analysis.tables.mujoco import Clip, MujocoBackend
from vtfic.analysis.tables.single_leg import FcacComparison, LiteralFailure, SlopeTable
from vtfic.cli import main
from vtfic.sim.results import load_run
from vtfic.trajectory import read_timeseries


def invoke(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_list():
    r = invoke("list")
    assert r.exit_code == 0
    for name in ("single-slope", "multi-slope", "muddy-road", "iso8608-road", "flat", "fcac-step", "force-step",
                 "vtfic-paper", "vtfic-ff", "slope-table"):
        assert name in r.output


def test_run_writes_a_complete_result_directory(tmp_path):
    out = tmp_path / "run"
    r = invoke("run", "single-slope", "--plant", "leg", "--controller", "vtfic-ff", "--out", str(out),
               "--set", "speed=1.5", "--set", "run.x_end=1.6")
    assert r.exit_code == 0, r.output
    for name in ("scenario.yaml", "metrics.json", "timeseries.parquet"):
        assert (out / name).stat().st_size > 0
    assert not list(out.glob("*.png")) and not (out / "timeseries.csv").exists()   # figures and CSV: asked for
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) >= {"dev_f", "settling_s", "overshoot_pct", "suspension_s", "max_pos_err_m",
                            "non_finite_commands", "max_abs_cmd_velocity"}
    assert metrics["max_abs_cmd_velocity"] <= 1.0 and metrics["schema_version"] == 1
    header = list(read_timeseries(out))
    for col in ("time", "F_e_RM", "F_d_RM", "F_df_RM", "F_di_RM", "F_dis_RM", "theta_RM", "theta_hat_RM",
                "gamma_RM", "foot_height_RM", "terrain_height_RM", "cmd_velocity_RM"):
        assert col in header
    assert "speed: 1.5" in (out / "scenario.yaml").read_text()
    assert not list(out.glob(".*.tmp"))


def test_run_yaml_path(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("name: mine\nspeed: 0\nterrain: {kind: flat}\ncontrol: {preset: fcac}\n"
                    "run: {duration: 0.5, initial_contact: touching}\n")
    r = invoke("run", str(path), "--out", str(tmp_path / "o"))
    assert r.exit_code == 0, r.output
    assert "settling" in r.output


@pytest.mark.parametrize("args, needle", [
    (["run", "single-slope", "--out", "X", "--set", "speed=-2"], "speed = -2"),
    (["run", "nope", "--out", "X"], "not a built-in scenario"),
    (["run", "single-slope", "--out", "X", "--controller", "pid"], "preset"),
    (["experiment", "nope", "--out", "X"], "experiment = 'nope'"),
    (["stability", "--period-ms", "0"], "--period-ms = 0"),
])
def test_bad_input_exits_2_with_message(args, needle, tmp_path):
    r = CliRunner().invoke(main, [a.replace("X", str(tmp_path / "x")) for a in args])
    assert r.exit_code == 2
    assert needle in r.output


def test_stability_json():
    r = invoke("stability", "--json", "--period-ms", "1", "--period-ms", "5")
    assert r.exit_code == 0
    res = json.loads(r.output)
    p1 = [row for row in res["sampled"] if row["model"] == "P1" and row["discretisation"] == "euler"]
    assert p1[0]["K_max"] == pytest.approx(4.6e-5, rel=0.03)
    assert res["popov"]["P1"]["holds"] is True


def test_experiment_fast(tmp_path):
    r = invoke("experiment", "literal-failure", "--out", str(tmp_path / "e"), "--fast")
    assert r.exit_code == 0, r.output
    res = json.loads((tmp_path / "e" / "results.json").read_text())
    lf = LiteralFailure.model_validate(res["literal_failure"]).cases
    assert lf["vtfic-paper"].dev_f["downslope"] > lf["ic"].dev_f["downslope"]


@pytest.mark.slow
def test_reproduce_fast_report_agrees_with_results(tmp_path):
    """The console script, end to end: report.md and report.html show the numbers of results.json."""
    out = tmp_path / "rep"
    proc = subprocess.run([sys.executable, "-m", "vtfic.cli", "reproduce", "--fast", "--out", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    report = (out / "report.md").read_text()
    res = json.loads((out / "results.json").read_text())
    # single leg, Table 2 row
    row = SlopeTable.model_validate(res["slope_table"]).table["P1"][1.0]["ic"].dev_f
    assert f"| 1 | ic | {row['flat1']:.1f} | {row['upslope']:.1f} | {row['downslope']:.1f} | {row['flat2']:.1f} |" in report
    # six legs, Table 2 and Table 4 rows
    ss = SingleSlope.model_validate(res["hexapod_single_slope"])
    hx = ss.table[2.0]["vtfic"].dev_f["RM"]
    assert f"| 2 | vtfic | {hx['flat1']:.1f} | {hx['upslope']:.1f} | {hx['downslope']:.1f} | {hx['flat2']:.1f} |" in report
    rec = ss.table[2.0]["recommended"].dev_f["RM"]   # beside the paper's row
    assert f"| 2 | recommended | {rec['flat1']:.1f} | {rec['upslope']:.1f} |" in report
    assert f"| 2 | recommended | 25.8 / {rec['flat1']:.1f} | 91.7 / {rec['upslope']:.1f} |" in report
    t4 = MultiSlope.model_validate(res["hexapod_multi_slope"]).table["vtfic"]
    assert f"| vtfic | {t4.dev_roll_deg['all']:.3f} | {t4.dev_pitch_deg['all']:.3f} | {t4.mean_dev_f_N:.1f} |" in report
    cubic = FcacComparison.model_validate(res["fcac"]).paper_K["cubic (m=3)"].settling_s
    assert f"| {cubic:.3f} |" in report
    # one claims row per claim, each with a verdict
    assert [c["id"] for c in res["claims"]] == [f"C{i}" for i in range(1, 12)]
    for c in res["claims"]:
        assert c["verdict"] in ("holds", "partly", "does not hold")
        assert f"| {c['id']} | {c['claim']} |" in report and f"**{c['verdict']}**" in report
    page = (out / "report.html").read_text()
    figures = sorted(p.name for p in (out / "figures").glob("*.json"))   # every figure drawn with its traces
    assert page.count('class="plotly-graph-div"') == len(figures) >= 20 and "<table>" in page
    assert page.count("plotly.js v") == 1 and page.count("data:image/png;base64,") >= 4   # the other PNGs
    assert "hex_forces_2mps.json" in figures and "mj_hex_fig18_force_2mps.json" in figures
    for fig in ("fcac_paper_K.png", "literal_force_vtfic-paper.png", "hex_fig14_muddy.png", "hex_fig23_attitude.png"):
        assert (out / "figures" / fig).stat().st_size > 0
    # the MuJoCo column (the extra is installed): same claim rules, verdicts beside the reduced plant's
    mj = {c["id"]: c for c in res["mujoco_claims"]}
    assert sorted(mj, key=lambda k: int(k[1:])) == ["C1", "C2", "C3", "C4", "C5", "C6", "C7", "C10", "C11"]
    for c in res["claims"]:
        if c["id"] in mj:
            assert f"| {c['id']} | {c['claim']} |" in report and f"**{mj[c['id']]['verdict']}**" in report
    mx = SingleSlope.model_validate(res["mujoco_single_slope"]).table[2.0]["vtfic"].dev_f["RM"]
    assert f"| 2 | vtfic | {mx['flat1']:.1f} | {mx['upslope']:.1f} | {mx['downslope']:.1f} | {mx['flat2']:.1f} |" in report
    assert "## MuJoCo, multi-slope course" in report and "## MuJoCo backend" in report
    for fig in ("mj_hex_fig14_muddy.png", "mj_hex_fig23_attitude.png", "mj_servo_response.png"):
        assert (out / "figures" / fig).stat().st_size > 0
    clip = MujocoBackend.model_validate(res["mujoco_backend"]).clip
    assert isinstance(clip, Clip), clip
    assert (out / "figures" / "mj_clip_single_slope_vtfic_1mps.mp4").stat().st_size > 10_000
    assert "(figures/mj_clip_single_slope_vtfic_1mps.mp4)" in report
    # the page in headless Chromium: every figure drawn, every image decoded, every claim linked
    found = browser.inspect(out / "report.html", screenshot="reproduction-report.png")
    browser.assert_clean(found)
    assert found["figures"] == len(figures) and found["claim_links"] == 11 + 11 + 9   # ids, badges, MuJoCo badges (C8–C9 not there)


def test_run_writes_csv_and_the_overview_figure_when_asked_and_both_formats_hold_the_same_series(tmp_path):
    args = ("run", "single-slope", "--set", "run.x_end=0.3", "--quiet")
    assert invoke(*args, "--out", str(tmp_path / "p")).exit_code == 0
    r = invoke(*args, "--out", str(tmp_path / "c"), "--csv", "--plots")
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "c" / "timeseries.parquet").exists() and load_run(tmp_path / "c").ok
    assert (tmp_path / "c" / "overview.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    parquet, csv = read_timeseries(tmp_path / "p"), read_timeseries(tmp_path / "c")
    assert list(parquet) == list(csv) and len(parquet["time"]) > 100
    for name, values in parquet.items():   # the CSV keeps 9 significant digits; Parquet every bit
        np.testing.assert_allclose(csv[name], values, rtol=1e-8, atol=1e-12, err_msg=name)
    # the same directory written again in the other format: the stale series goes, so no reader mixes them
    assert invoke(*args, "--out", str(tmp_path / "c")).exit_code == 0
    assert not (tmp_path / "c" / "timeseries.csv").exists() and load_run(tmp_path / "c").ok


def test_run_without_out_writes_a_timestamped_directory_under_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(main, ["run", "flat", "--set", "run.x_end=null", "--set", "run.duration=0.05",
                                  "--plant", "leg"])
    assert r.exit_code == 0, r.output
    made = list(Path("runs").iterdir())
    assert len(made) == 1 and made[0].name.startswith("flat-vtfic-") and made[0].name.endswith("Z")
    assert f"written to {made[0]}" in r.output
    assert (made[0] / "manifest.json").exists()


def test_a_misspelt_scenario_is_the_first_error_with_a_suggestion():
    r = CliRunner().invoke(main, ["run", "single-slop"])   # no --out either: the name is checked first
    assert r.exit_code == 2
    assert "did you mean 'single-slope'?" in r.output
    assert "did you mean" not in CliRunner().invoke(main, ["run", "zzzz"]).output


def test_version_names_the_dependencies_that_change_results():
    r = CliRunner().invoke(main, ["--version"])
    assert r.exit_code == 0
    for name in ("vtfic", "numpy", "numba", "mujoco"):
        assert name in r.output


def test_quiet_silences_an_experiments_progress_and_steps_are_counted(tmp_path):
    from vtfic.experiments import registry
    loud = CliRunner().invoke(main, ["experiment", "fcac", "--out", str(tmp_path / "a")])
    quiet = CliRunner().invoke(main, ["experiment", "fcac", "--out", str(tmp_path / "b"), "--quiet"])
    assert loud.exit_code == quiet.exit_code == 0
    done = [line for line in loud.output.splitlines() if " done in " in line]
    assert len(done) == registry.step_count(["fcac"], "hexapod") == 2
    assert "[step 1/2, " in done[0] and done[1].endswith("about 0 s left]")   # the count and the ETA
    assert "…" not in quiet.output and "report:" in quiet.output
    # the reproduction: four six-leg experiments on two plants, five others (the leaderboard runs its plants
    # itself), the MuJoCo backend, the figures; the redundancy experiment is beyond it
    names = [n for n in registry.EXPERIMENTS if n not in registry.BEYOND_REPRODUCTION]
    assert registry.step_count(names, "both") == 4 * 2 + 5 + 1 + 1
    assert registry.step_count(["redundancy"], "both") == 2 + 1 + 1


@pytest.mark.slow
def test_compare_puts_runs_side_by_side_and_refuses_an_incomplete_one(tmp_path):
    pytest.importorskip("plotly", reason="plotly is not installed (pip install 'vtfic[report]')")
    pytest.importorskip("jinja2", reason="jinja2 is not installed (pip install 'vtfic[report]')")
    for name, speed, form in (("a", 1.0, ()), ("b", 1.5, ("--csv",))):   # compare reads either format
        r = invoke("run", "single-slope", "--set", f"speed={speed}", "--set", "run.x_end=0.4", "--out",
                   str(tmp_path / name), "--quiet", *form)
        assert r.exit_code == 0, r.output
    page = tmp_path / "cmp.html"
    r = invoke("compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(page))
    assert r.exit_code == 0, r.output
    html = page.read_text()
    assert html.count("plotly.js v") == 1                       # the library embedded once
    assert html.count('class="plotly-graph-div"') == 6          # one zoomable figure per leg
    assert "-speed: 1.0" in html and "+speed: 1.5" in html       # the scenarios' difference
    assert "dev_f.RM.all" in html and "×)" in html              # metrics with ratios to run 1
    found = browser.inspect(page, screenshot="compare.png")       # and in a real browser
    browser.assert_clean(found)
    assert found["figures"] == 6
    (tmp_path / "b" / "metrics.json").write_text("{}")          # now corrupt
    r = CliRunner().invoke(main, ["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(page)])
    assert r.exit_code == 1 and "refusing" in r.output


def test_shell_completion_offers_commands_scenarios_and_experiments():
    """click's own completion, with the scenario and experiment names filled in."""
    def complete(words: str, cword: int) -> list[str]:
        env = {**__import__("os").environ, "COMP_WORDS": words, "COMP_CWORD": str(cword),
               "_VTFIC_COMPLETE": "bash_complete"}
        proc = subprocess.run([sys.executable, "-c", "from vtfic.cli import main; main(prog_name='vtfic')"],
                              env=env, capture_output=True, text=True, timeout=60)
        return proc.stdout.split()
    assert complete("vtfic rep", 1) == ["plain,report", "plain,reproduce"]
    assert "plain,single-slope" in complete("vtfic run single-s", 2)
    assert complete("vtfic experiment mu", 2) == ["plain,muddy-road", "plain,multi-slope"]


def test_stability_takes_a_presets_impedance():
    """--preset: the oracle's shorter M^d lowers the sampled loop's K_max on P1 below FCAC's K."""
    def k_max(*extra):
        r = invoke("stability", "--period-ms", "1", "--json", *extra)
        rows = json.loads(r.output)["sampled"]
        return next(x["K_max"] for x in rows if x["model"] == "P1" and x["discretisation"] == "euler")
    from vtfic.control import preset
    assert k_max("--preset", "oracle") < preset("oracle").fcac.K < k_max()
    r = CliRunner().invoke(main, ["stability", "--preset", "nope"])
    assert r.exit_code == 2 and "nope" in r.output


def test_the_eta_weighs_the_steps_by_their_expected_sizes(monkeypatch, capsys):
    """A reproduction's steps differ 30-fold in size: after a small first step, the time left is its time
    scaled by the expected sizes of the steps still to come, not by their count."""
    import vtfic.cli as cli
    from vtfic.experiments import registry

    clock = iter([0.0, 2.0, 2.0])
    monkeypatch.setattr(cli.time, "perf_counter", lambda: next(clock))
    steps = cli._Steps(3, quiet=False, weights=[1.0, 6.0, 3.0])
    steps.bar.quiet = True   # lines, as on a pipe
    steps("a done in 2.0 s")
    assert "about 18 s left]" in capsys.readouterr().err   # 2 s × (6 + 3) / 1
    names = [n for n in registry.EXPERIMENTS if n not in registry.BEYOND_REPRODUCTION]
    weights = registry.step_weights(names, "both")
    assert len(weights) == registry.step_count(names, "both") and max(weights) > 10 * min(weights)
    # --fast has its own sizes: its leaderboard is three presets on one terrain, not the fast set on both plants
    fast = registry.step_weights(names, "both", fast=True)
    board = registry.step_labels(names, "both").index("leaderboard")
    assert len(fast) == len(weights) and fast[board] < weights[board] / 10
