"""The MuJoCo bound (`vtfic.bound`, `vtfic.mujoco.bound`) and the `replay` controller it is checked with."""

import importlib.util
import json

import numpy as np
import pytest

from vtfic import bound as bounds
from vtfic import leaderboard as lb
from vtfic.analysis.tables.leaderboard import Terrain
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import load_scenario
from vtfic.validation import ConfigError

NO_MUJOCO = importlib.util.find_spec("mujoco") is None


def _short(speed=2.0, x_end=0.8):
    return load_scenario("single-slope", [f"speed={speed}", f"run.x_end={x_end}"]).with_plant("mujoco")


def test_replay_refuses_a_bad_file_in_one_line(tmp_path):
    """No file, a wrong shape and a NaN are each refused naming control.options.commands."""
    bad = tmp_path / "u.npy"
    np.save(bad, np.zeros((10, 5)))
    nan = tmp_path / "n.npy"
    np.save(nan, np.full((10, 6), np.nan))
    for path, words in ((tmp_path / "none.npy", "no such file"), (bad, "shape (10, 5)"), (nan, "non-finite")):
        sc = load_scenario("single-slope", [], control={"preset": "replay", "options": {"commands": str(path)}})
        run = run_scenario(sc)
        msg = run.result.failure["message"]
        assert "control.options.commands" in msg and words in msg and "\n" not in msg


@pytest.mark.mujoco
@pytest.mark.skipif(NO_MUJOCO, reason="MuJoCo is not installed (pip install 'vtfic[mujoco]')")
def test_a_rollout_gives_the_plant_s_own_forces_to_the_last_bit():
    """The bound's chain and mujoco.rollout against MujocoPlant.step from the same state: the same per-leg cost
    (to round-off), so the optimiser optimises the plant the runner runs."""
    from vtfic.interfaces import Command
    from vtfic.mujoco.bound import Chain, Rollouts
    from vtfic.sim.scenario import build

    built = build(_short())
    plant, period = built.plant, built.resolved.params.period
    rng = np.random.default_rng(3)
    u = 0.05 * np.cumsum(rng.normal(0, 0.1, (300, 6)), axis=0)
    chain = Chain(plant, 1.0, 200 * period, period)
    u = chain.project(u[None], np.zeros(6))[0]
    plant.reset()
    for k in range(100):
        plant.step(Command.of_velocity(u[k]), period)
    forces, attitude, peak, *_ = Rollouts(plant, 600.0, 2).costs(chain.controls(u[None, 100:200]))
    seen = [plant.step(Command.of_velocity(u[k]), period) for k in range(100, 200)]
    theirs = np.sum((np.array([m.force for m in seen]) - 600.0) ** 2, axis=0)
    np.testing.assert_allclose(forces[0], theirs, rtol=1e-12)
    angles = np.degrees([[m.pitch, m.roll] for m in seen])
    assert attitude[0] == pytest.approx(np.sum(angles**2), rel=1e-9) and attitude[0] > 0
    assert peak[0] == pytest.approx(np.abs(angles).max(), rel=1e-9)


def test_the_projection_keeps_the_guard_s_limits_and_leaves_a_compliant_sequence_alone():
    class _Plant:  # the projection reads no plant state
        pass

    from vtfic.mujoco.bound import Chain

    chain = Chain(_Plant(), 1.0, 0.2, 1e-3)  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    wild = rng.normal(0, 2.0, (4, 50, 6))
    out = chain.project(wild, np.zeros(6))
    steps = np.diff(np.concatenate([np.zeros((4, 1, 6)), out], axis=1), axis=1)
    assert np.abs(out).max() <= 1.0 and np.abs(steps).max() <= 0.2 + 1e-12
    assert np.abs(out - wild).max() > 0.5  # it did change the wild one
    np.testing.assert_array_equal(chain.project(out, np.zeros(6)), out)


def test_a_perturbation_is_zero_for_the_incumbent_and_linear_between_its_knots():
    from vtfic.mujoco.bound import perturbations

    d = perturbations(np.random.default_rng(1), 5, 45, 10, 0.3)
    assert d.shape == (5, 45, 6) and np.all(d[0] == 0.0)
    np.testing.assert_allclose(d[:, 5], 0.5 * (d[:, 0] + d[:, 10]))
    assert np.std(d[1:, ::10]) > 0.1


@pytest.mark.mujoco
@pytest.mark.skipif(NO_MUJOCO, reason="MuJoCo is not installed (pip install 'vtfic[mujoco]')")
def test_the_bound_improves_on_its_warm_start_and_its_replay_reproduces_it(tmp_path):
    """A small search on a short slope: no guard trip, the replay's cost equal to the optimiser's, and the
    six-leg dev_f below the warm start's (the search keeps its incumbent, so it cannot end above it)."""
    settings = bounds.BoundSettings(samples=8, iterations=2, passes=1, horizon_ms=60)
    res = bounds.optimise(_short(), settings, tmp_path)
    assert res["guard_trips"] == 0 and res["replay_match"] < 1e-9
    assert res["improved"] and res["bound"] == res["search"]
    assert res["bound"]["dev_f_mean_N"] < 0.97 * res["warm_start"]["dev_f_mean_N"]
    assert (tmp_path / "run" / "metrics.json").is_file()
    assert json.loads((tmp_path / "bound.json").read_text())["bound"] == res["bound"]


@pytest.mark.slow
@pytest.mark.mujoco
@pytest.mark.skipif(NO_MUJOCO, reason="MuJoCo is not installed (pip install 'vtfic[mujoco]')")
def test_an_interrupted_search_resumes_to_the_same_commands(tmp_path):
    """Stopped half-way (after a checkpoint), then rerun: the same commands as a search never stopped."""
    settings = bounds.BoundSettings(samples=6, iterations=1, passes=2, horizon_ms=40, checkpoint_s=1e-6)
    whole = bounds.optimise(_short(x_end=0.6), settings, tmp_path / "whole")

    class Stop(Exception):
        pass

    def interrupt(done):
        if done > 0.7:  # in the second pass
            raise Stop

    with pytest.raises(Stop):
        bounds.optimise(_short(x_end=0.6), settings, tmp_path / "cut", progress=interrupt)
    resumed = bounds.optimise(_short(x_end=0.6), settings, tmp_path / "cut")
    np.testing.assert_array_equal(np.load(tmp_path / "cut" / "commands.npy"),
                                  np.load(tmp_path / "whole" / "commands.npy"))
    assert resumed["bound"] == whole["bound"]


def test_the_leaderboard_uses_a_stored_bound_only_while_its_scenario_is_unchanged(tmp_path, monkeypatch):
    """mujoco_bound: a fresh entry enters the terrain as the bound and the gap is measured against it; an entry
    whose scenario fingerprint no longer matches is named stale and left out."""
    sc = load_scenario("single-slope", ["speed=2.0"]).with_plant("mujoco")
    fresh = bounds.scenario_fingerprint(sc.model_dump(mode="json"))
    figures = {"dev_f_mean_N": 19.0, "peak_attitude_deg": 0.3,
               "dev_f_RM_N": {"flat1": 1.0, "upslope": 99.0, "downslope": 120.0, "flat2": 5.0, "all": 50.0}}
    store = tmp_path / "bounds.json"
    store.write_text(json.dumps({
        "single slope 2 m/s": {"scenario": "single-slope", "sets": ["speed=2.0"], "scenario_fingerprint": fresh,
                               "bound": figures},
        "muddy road": {"scenario": "muddy-road", "sets": [], "scenario_fingerprint": "0" * 16, "bound": figures},
    }))
    monkeypatch.setattr(bounds, "STORE", store)
    cell = {"summary.dev_f_mean_N": 39.0}
    terrains = {"single slope 2 m/s": Terrain(family="single-slope", robustness=False, presets={"ic": dict(cell)}),
                "muddy road": Terrain(family="muddy-road", robustness=False, presets={"ic": dict(cell)})}
    row = lb.mujoco_bound(terrains)
    assert row.terrains == ["single slope 2 m/s"] and row.stale == ["muddy road"]
    assert row.RM_2mps == [1.0, 99.0, 120.0, 5.0]
    assert lb.MUJOCO_BOUND not in terrains["muddy road"].presets
    table = lb._table(terrains, ("ic",), row.reference)
    assert table["ic"].oracle_gap == pytest.approx(40.0 / 20.0)


def test_bad_settings_are_refused_with_field_range_and_unit():
    from vtfic.validation import validated

    with pytest.raises(ConfigError, match=r"samples.*1.*rollouts"):
        validated(bounds.BoundSettings, {"samples": 1}, "bound")


def test_every_standard_bound_is_a_terrain_of_the_fast_leaderboard():
    """The stored bounds are matched to the leaderboard's terrains by label: each STANDARD label must be one the
    fast leaderboard gives (its grid's values as the sweep's rows hold them: numbers as floats)."""
    import itertools

    labels = set()
    for fam in lb.families(fast=True):
        keys = list(fam["grid"])
        for values in itertools.product(*(fam["grid"][k] for k in keys)):
            row = {k: float(v) if isinstance(v, int | float) else v for k, v in zip(keys, values)}
            labels.add(fam["label"](row))
    assert {label for label, _, _ in bounds.STANDARD} <= labels


def test_the_command_refuses_a_bad_request_in_one_line(tmp_path):
    from click.testing import CliRunner

    from vtfic.cli import main

    for args, words in ((["single-slope", "--standard"], "not both"), ([], "name a SCENARIO"),
                        (["single-slope", "--option", "passes=0"], "bound.passes = 0"),
                        (["--standard", "--set", "speed=2"], "--set goes with a SCENARIO")):
        res = CliRunner().invoke(main, ["bound", "--out", str(tmp_path), *args])
        assert res.exit_code != 0 and words in res.output and "Traceback" not in res.output, res.output
        assert len(res.output.strip().splitlines()) == 1, res.output


def test_a_progress_file_made_by_other_code_is_not_resumed(tmp_path, monkeypatch):
    sc, settings = _short().model_dump(mode="json"), bounds.BoundSettings()
    path = tmp_path / "progress.npz"
    bounds.Progress(0, np.zeros((3, 6)), 1, 2.0, np.ones(6), 0.5, []).save(path, bounds.progress_key(sc, settings))
    assert bounds.Progress.load(path, bounds.progress_key(sc, settings)).cost == 2.0
    monkeypatch.setattr(bounds, "code_sha256", lambda: "f" * 64)
    assert bounds.Progress.load(path, bounds.progress_key(sc, settings)) is None
