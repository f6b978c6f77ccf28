"""``map-preview`` (issue 23, item 3): the terrain map's feed-forward in ``recommended``'s chain.

The fit against numpy's weighted polyfit; the closed loop against the reactive chain it extends: with a
clean sensor and good odometry it beats ``recommended`` and the paper's printed VTFIC on the middle leg at
2 m/s; with the default (noisy) sensor every leg falls back to its own estimate, so it costs nothing."""

import numpy as np
import pytest

from vtfic import reference
from vtfic.control.map_preview import fit_motion
from vtfic.interfaces import Measurement
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import load_scenario
from vtfic.validation import ConfigError

CONTROLLER = "control.controller=vtfic.control.map_preview:MapPreview"
CLEAN = [
    "sensors.preview.noise_a_mm=0.001",
    "sensors.preview.noise_b_mm=0",
    "sensors.preview.lateral_noise=0",
    "sensors.preview.odometry_slip=0.002",
    "sensors.preview.odometry_std=0.002",
]


def test_fit_motion_is_numpys_weighted_polyfit():
    rng = np.random.default_rng(3)
    offsets = np.arange(-0.1, 0.2001, 0.01)
    heights = 0.02 + 0.3 * offsets + 4.0 * offsets**2 + 1e-3 * rng.standard_normal((6, offsets.size))
    std = 1e-3 * (0.5 + rng.random((6, offsets.size)))
    centre, half = 0.013, 0.05
    slope, curv, slope_std, curv_std = fit_motion(offsets, heights, std, centre, half)
    near = np.abs(offsets - centre) <= half + 1e-12
    for j in range(6):
        coef, cov = np.polyfit(offsets[near] - centre, heights[j, near], 2, w=1 / std[j, near], cov="unscaled")
        assert slope[j] == pytest.approx(coef[1], rel=1e-9)
        assert curv[j] == pytest.approx(2 * coef[0], rel=1e-9)
        assert slope_std[j] == pytest.approx(np.sqrt(cov[1, 1]), rel=1e-9)
        assert curv_std[j] == pytest.approx(2 * np.sqrt(cov[0, 0]), rel=1e-9)
    heights[2, near.nonzero()[0][0]] = np.nan  # a missing sample: no fit for that leg
    assert np.isnan(fit_motion(offsets, heights, std, centre, half)[0][2])


def _rm(sets):
    run = run_scenario(load_scenario("single-slope", ["speed=2.0", *sets]))
    return run.metrics.dev_f["RM"], run.result.diagnostics


@pytest.fixture(scope="module")
def recommended():
    return _rm(["control.preset=recommended"])[0]


def test_a_clean_map_beats_the_reactive_chain_and_the_paper(recommended):
    dev, diag = _rm([CONTROLLER, "sensors.preview.enabled=true", *CLEAN])
    paper = reference.TABLE2[2.0]["vtfic"]
    for phase, printed, gain in zip(("upslope", "downslope"), paper[1:3], (0.8, 0.95)):
        assert dev[phase] < gain * recommended[phase], phase  # measured: 69.8 against 123.0, 108.5 against 120.1
        assert dev[phase] < printed, phase
    assert diag["preview_used"][:, 4].mean() > 0.01  # RM read the map


def test_a_noisy_map_is_not_fed_forward(recommended):
    """The default sensor's height noise (2–12 mm) is far above what a 1 cm kink needs: the gate keeps every
    leg on its own estimate, so the run is recommended's."""
    dev, diag = _rm([CONTROLLER, "sensors.preview.enabled=true"])
    assert diag["preview_used"].max() == 0.0
    for phase in ("flat1", "upslope", "downslope", "flat2"):
        assert dev[phase] == pytest.approx(recommended[phase], rel=1e-9, abs=1e-9), phase


@pytest.mark.parametrize("slip", [0.01, 0.03])
def test_an_odometry_believed_to_drift_is_not_fed_forward(recommended, slip):
    """max_shift: ground seen a metre ago with an odometry of 1 % drift may lie 10 mm off, most of the chain's
    own lag at 2 m/s; such a feed costs more than it gives (1.25× recommended's dev_f at 1 %, measured without
    the gate), so RM, whose ground was seen a metre before it, keeps its own estimate (a front leg's ground is
    younger), and RM's figures are recommended's."""
    drift = [f"sensors.preview.odometry_slip={slip}", f"sensors.preview.odometry_std={slip}"]
    dev, diag = _rm([CONTROLLER, "sensors.preview.enabled=true", *CLEAN, *drift])
    assert diag["preview_used"][:, 4].max() == 0.0
    for phase in ("upslope", "downslope"):
        assert dev[phase] == pytest.approx(recommended[phase], rel=0.01), phase


@pytest.mark.slow
def test_the_preview_experiment_s_rows_never_cost_more_than_recommended():
    """experiments.preview.robustness (the report's table): every sensor setting costs at most recommended's
    dev_f without the sensor (to 1 %), and the clean sensor saves a fifth of it."""
    from vtfic.experiments.preview import robustness

    rows = {r["setting"]: r for r in robustness("hexapod", 2.0, fast=True, workers=2)}
    assert rows["recommended, no sensor"]["cost"] == 1.0
    assert rows["clean sensor, 0.2 % slip"]["cost"] < 0.8 and rows["clean sensor, 0.2 % slip"]["preview_used_RM"] > 0.5
    worst = max(r["cost"] for r in rows.values())
    assert worst <= 1.01, rows
    assert set(rows) >= {"default sensor", "noise × 3", "latency 100 ms", "drift 3 %"}


def test_reading_the_preview_needs_the_sensor():
    with pytest.raises(ConfigError, match="sensors.preview.enabled"):
        run_scenario(load_scenario("single-slope", [CONTROLLER]))


def test_the_preview_faults_change_the_scans_as_named():
    from vtfic.sensors.preview import Scan
    from vtfic.sim.faults import FaultInjector
    from vtfic.sim.scenario import Scenario

    def injector(kind, **params):
        spec = Scenario.model_validate({"run": {"duration": 1.0}, "faults": [
            {"kind": kind, "start": 0.1, "end": 0.5, **params}]})
        return FaultInjector(spec.faults, 0, ("RM",), 1e-3, 2.5e-4)

    def meas(t, scans):
        return Measurement(np.zeros(1), np.zeros(1), np.zeros(1), 1.0, t, scans=scans)

    points = np.zeros((1, 2, 3))
    scan = lambda t, x=0.0: Scan(t, points + np.array([x, 0.0, 0.0]))  # noqa: E731
    bias = injector("preview-bias", bias_mm=20.0)
    assert bias.measure(meas(0.05, (scan(0.04),))).scans[0].points[0, 0, 2] == 0.0  # before the window
    assert bias.measure(meas(0.2, (scan(0.19),))).scans[0].points[0, 0, 2] == pytest.approx(0.02)
    shift = injector("preview-misregistration", shift=0.05)
    assert shift.measure(meas(0.2, (scan(0.19),))).scans[0].points[0, 0, 0] == pytest.approx(0.05)
    assert injector("preview-dropout").measure(meas(0.2, (scan(0.19),))).scans == ()
    late = injector("preview-latency", latency_ms=200.0)
    assert late.measure(meas(0.2, (scan(0.19),))).scans == ()
    assert late.measure(meas(0.399, ())).scans == ()
    held = late.measure(meas(0.4, ())).scans
    assert len(held) == 1 and held[0].time == pytest.approx(0.19)  # its stamp kept
    frozen = injector("preview-frozen")
    frozen.measure(meas(0.05, (scan(0.04, x=1.0),)))
    out = frozen.measure(meas(0.2, (scan(0.19, x=2.0),))).scans[0]
    assert out.time == pytest.approx(0.19) and out.points[0, 0, 0] == 1.0  # the old ground, stamped afresh
    assert frozen.injected == 1


@pytest.mark.parametrize("plant", ["hexapod", pytest.param("mujoco", marks=pytest.mark.slow)])
def test_each_preview_fault_is_detected_within_100_ms_and_costs_at_most_a_tenth(plant):
    """Every preview-* fault from 0.15 s to the end, a clean sensor at 2 m/s (the setting in which the map is
    read at all): detected within 0.1 s (measured: 14 ms, 47 ms for the silent ones), and its run's mean dev_f
    at most 1.1× recommended's without preview (measured: ≤ 1.009 on the reduced robot)."""
    from vtfic.experiments.preview import preview_faults
    from vtfic.sim.faults import PREVIEW_FAULT_KINDS

    table = preview_faults(plant, 2.0)
    if plant == "hexapod":
        assert table["none"]["cost"] < 0.9  # the clean map helps
    for kind in PREVIEW_FAULT_KINDS:
        row = table[kind]
        assert row["detected_s"] is not None and row["detected_s"] <= 0.1, (kind, row)
        assert row["cost"] <= 1.1, (kind, row)
