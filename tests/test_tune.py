"""``vtfic tune``: safe expressions, the preset as the first trial, resume, stability and constraint
pruning, and a runnable ``best.yaml``."""

import pytest
import yaml
from click.testing import CliRunner

from vtfic import tune
from vtfic.cli import main
from vtfic.validation import ConfigError, validated

optuna = pytest.importorskip("optuna", reason="Optuna is not installed (pip install 'vtfic[tune]')")

SPEC = {
    "scenarios": ["single-slope", "multi-slope"], "plant": "hexapod", "set": {"run.x_end": 0.6},
    "controller": "vtfic-ff",
    "params": {"fcac.K": {"loguniform": [1.0e-6, 1.0e-3]}, "fdfe.trigger.delta_f_max": {"uniform": [50, 300]}},
    "objective": "mean(dev_f.*.all) + 50 * max_abs_roll_deg",
    "constraints": ["max_abs_roll_deg < 5", "guard_trips == 0"],
    "validate": [{"scenario": "single-slope", "set": {"speed": 1.75}}],
    "trials": 4,
}
METRICS = {"dev_f": {"LF": {"all": 2.0}, "RM": {"all": 4.0}}, "max_abs_roll_deg": 0.5, "guard_trips": 0,
           "settling_s": None}


def _spec(**changes) -> tune.TuneSpec:
    return validated(tune.TuneSpec, {**SPEC, **changes})


def test_expressions_evaluate_metric_paths_with_wildcards():
    e = tune.Expression("mean(dev_f.*.all) + 50 * max_abs_roll_deg - -1", "objective")
    assert e.value(METRICS) == pytest.approx(3.0 + 25.0 + 1.0)
    assert tune.Expression("max(dev_f.*.all) ** 2 / 4", "objective").value(METRICS) == 4.0
    # a number's exponent is not a metric path
    assert tune.Expression("max_abs_roll_deg + 1e-3 * 2.5E2", "objective").value(METRICS) == pytest.approx(0.75)
    assert tune.Expression("guard_trips == 0", "c", comparison=True).value(METRICS) is True
    assert tune.Expression("dev_f.RM.all >= 5", "c", comparison=True).value(METRICS) is False
    with pytest.raises(ValueError, match="reduce it"):
        tune.Expression("dev_f.*.all + 1", "objective").value(METRICS)
    with pytest.raises(ValueError, match="not a number"):
        tune.Expression("settling_s * 2", "objective").value(METRICS)


@pytest.mark.parametrize("text, comparison, words", [
    ("__import__('os').system('true')", False, ["functions are"]),
    ("(max_abs_roll_deg).real", False, ["Attribute is not allowed"]),
    ("[max_abs_roll_deg][0]", False, ["not allowed"]),
    ("lambda: 1", False, ["not an expression"]),
    ("open(max_abs_roll_deg)", False, ["functions are"]),
    ("max_abs_roll_deg < 5", False, ["not a comparison"]),
    ("max_abs_roll_deg", True, ["one comparison"]),
    ("0 < max_abs_roll_deg < 5", True, ["one comparison only"]),
    ("'a' + max_abs_roll_deg", False, ["not a number"]),
])
def test_anything_but_arithmetic_over_metrics_is_refused(text, comparison, words):
    with pytest.raises(ConfigError) as exc:
        tune.Expression(text, "objective", comparison=comparison)
    for w in words:
        assert w in str(exc.value), str(exc.value)


@pytest.mark.parametrize("changes, words", [
    ({"controler": "vtfic"}, ["controler"]),
    ({"controller": "pid"}, ["controller", "'pid'", "vtfic"]),
    ({"params": {"fcac.K": {"loguniform": [-1, 1]}}}, ["fcac.K", "low must be > 0"]),
    ({"objective": "mean(dev_f.*.all"}, ["objective", "not an expression"]),
    ({"constraints": ["max_abs_roll_deg"]}, ["constraints.0", "one comparison"]),
])
def test_bad_tune_specs_exit_with_code_2_naming_the_key(tmp_path, changes, words):
    path = tmp_path / "tune.yaml"
    path.write_text(yaml.safe_dump({**SPEC, **changes}))
    r = CliRunner().invoke(main, ["tune", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert r.exit_code == 2, r.output
    for w in words:
        assert w in r.output, r.output


def test_an_unknown_metric_or_option_is_refused_before_any_trial(tmp_path):
    with pytest.raises(ConfigError, match="dev_f.RM.nowhere"):
        tune.run(_spec(objective="dev_f.RM.nowhere"), tmp_path / "a")
    with pytest.raises(ConfigError, match="fcac.KK"):
        tune.run(_spec(params={"fcac.KK": {"uniform": [0, 1]}}), tmp_path / "b")


def test_the_first_trial_is_the_preset_and_a_study_resumes(tmp_path):
    out = tmp_path / "out"
    res = tune.run(_spec(), out, trials=3)
    assert res["trials"] == 3
    study = tune._study(_spec(), out)
    first = study.trials[0]
    assert first.params == tune.preset_values(_spec()) == {"fcac.K": 4.5e-5, "fdfe.trigger.delta_f_max": 150.0}
    assert first.value == pytest.approx(tune.evaluate(_spec(), first.params)["objective"], rel=1e-12)
    assert res["best_value"] <= first.value
    before = [(t.number, t.params, t.value) for t in study.trials]
    res = tune.run(_spec(), out, trials=5)
    study = tune._study(_spec(), out)
    assert len(study.trials) == 5
    assert [(t.number, t.params, t.value) for t in study.trials[:3]] == before
    with pytest.raises(ConfigError, match="another spec"):
        tune.run(_spec(objective="max_abs_roll_deg"), out)
    import pyarrow.parquet as pq
    assert [r["number"] for r in pq.read_table(out / "trials.parquet").to_pylist()] == list(range(5))
    report = (out / "report.md").read_text()
    assert "the preset (trial 0)" in report and "Held-out validation" in report


def test_a_gain_beyond_the_sampled_loop_bound_is_pruned_unsimulated(tmp_path, monkeypatch):
    spec = _spec(params={"fcac.K": {"loguniform": [1.0e-2, 1.0e-1]}})   # K_max(1 ms, 500 N) ≈ 2.3e-3
    calls = []
    import vtfic.sim.api as api
    monkeypatch.setattr(api, "run_batch", lambda scs, workers=1, _r=api.run_batch: (calls.append(len(scs)),
                                                                                    _r(scs, workers))[1])
    tune.run(spec, tmp_path / "out", trials=4)
    study = tune._study(spec, tmp_path / "out")
    later = study.trials[1:]
    assert all(t.state == optuna.trial.TrialState.PRUNED for t in later)
    assert all("K_max" in t.user_attrs["unstable"] for t in later)
    assert study.trials[0].state == optuna.trial.TrialState.COMPLETE   # the preset's gain is stable
    # one batch for the spec check, one for the preset's trial, two for the held-out runs: none for the
    # pruned trials
    assert len(calls) == 4, calls


def test_a_broken_constraint_prunes_the_trial_with_the_constraint_recorded():
    spec = _spec(constraints=["max_abs_roll_deg < 0"])
    res = tune.evaluate(spec, tune.preset_values(spec))
    assert res["violated"] == ["max_abs_roll_deg < 0"] and res["objective"] is not None
    trial = optuna.trial.FixedTrial(tune.preset_values(spec))
    with pytest.raises(optuna.TrialPruned, match="max_abs_roll_deg < 0"):
        tune._objective(spec, tune.cases(spec))(trial)
    assert trial.user_attrs["violated"] == ["max_abs_roll_deg < 0"]


def test_best_yaml_runs_with_the_best_options(tmp_path):
    out = tmp_path / "out"
    res = tune.run(_spec(validate=[]), out, trials=3)
    best = yaml.safe_load((out / "best.yaml").read_text())
    assert best["control"]["preset"] == "vtfic-ff"
    assert best["control"]["options"]["fcac"]["K"] == res["best_params"]["fcac.K"]
    r = CliRunner().invoke(main, ["run", str(out / "best.yaml"), "--out", str(tmp_path / "run")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "run" / "metrics.json").exists()


def test_two_worker_processes_share_one_study(tmp_path):
    spec = _spec(validate=[])
    res = tune.run(spec, tmp_path / "out", trials=5, workers=2)
    study = tune._study(spec, tmp_path / "out")
    assert res["trials"] == len(study.trials) == 5
    assert study.trials[0].params == tune.preset_values(spec)
    assert len({tuple(sorted(t.params.items())) for t in study.trials}) == 5   # no trial drawn twice


def test_a_whole_loop_that_is_unstable_is_pruned_though_its_fcac_gain_is_within_k_max():
    """The dob Q filter at ω_q = 1300 rad/s with M^d = 0.35 kg·s: FCAC's K is fine, the whole loop is not."""
    spec = _spec(controller="recommended", params={"fdfe.dob.omega": {"uniform": [1300, 1400]}})
    trial = optuna.trial.FixedTrial({"fdfe.dob.omega": 1300.0})
    with pytest.raises(optuna.TrialPruned, match="spectral radius"):
        tune._objective(spec, tune.cases(spec))(trial)
    assert "spectral radius" in trial.user_attrs["unstable"]
    assert tune.unstable_loop(tune.with_options(tune.cases(spec)[0], {"fdfe.dob.omega": 1000.0})) is None


def test_a_scenario_may_carry_its_own_overrides():
    """`scenarios` takes {scenario, set} beside names: the single slope at 2 m/s beside the course at its own."""
    spec = _spec(scenarios=[{"scenario": "single-slope", "set": {"speed": 2.0}}, "multi-slope"],
                 grid={"seed": [1, 2]})
    got = [(sc.name, sc.speed, sc.seed) for sc in tune.cases(spec)]
    multi = tune.cases(_spec(scenarios=["multi-slope"]))[0].speed
    assert got == [("single-slope", 2.0, 1), ("single-slope", 2.0, 2), ("multi-slope", multi, 1),
                   ("multi-slope", multi, 2)]


@pytest.mark.parametrize("name", ["tune-vtfic.yaml", "tune-recommended.yaml"])
def test_the_shipped_tune_specs_are_valid(name):
    from pathlib import Path
    spec = tune.load_spec(Path(__file__).parent.parent / "examples" / "sweeps" / name)
    assert tune.cases(spec)


def test_the_whole_loop_is_checked_when_fcac_is_off_too():
    """ic-adaptive has no FCAC: its loop is still checked (η = 0.15 on the softest ground with the 50 Hz
    actuator has a spectral radius above 1; vtfic stability --preset ic-adaptive)."""
    sc = tune._base(_spec(controller="ic-adaptive"), "single-slope",
                    {"plant.k_e": 2500.0, "plant.b_e": 2000.0})
    assert tune.unstable_gain(tune.with_options(sc, {"adaptive.eta": 0.05})) is None
    assert "spectral radius" in tune.unstable_gain(tune.with_options(sc, {"adaptive.eta": 0.3}))


def test_a_study_begun_by_other_code_is_refused_not_resumed(tmp_path, monkeypatch):
    out = tmp_path / "out"
    tune.run(_spec(validate=[]), out, trials=2)
    monkeypatch.setattr(tune, "code_sha256", lambda: "f" * 64)
    with pytest.raises(ConfigError, match="begun by other vtfic code"):
        tune.run(_spec(validate=[]), out, trials=3)
    assert len(tune._study(_spec(validate=[]), out).trials) == 2   # nothing added, nothing discarded


def test_a_tune_worker_with_other_code_refuses_its_share(tmp_path):
    job = {"spec": _spec().model_dump(mode="json", by_alias=True), "out": str(tmp_path), "trials": 1,
           "worker": 0, "code_sha256": "0" * 64}
    with pytest.raises(ConfigError, match="worker runs other vtfic code"):
        tune._worker(job)
