"""``run_batch``: many scenarios, the reduced-plant ones as batched compiled loops over both cores; every
result equals the single run of its scenario exactly (the same loop over the same arithmetic)."""

import numpy as np
import pytest

from vtfic.experiments.faults import fault_case
from vtfic.sim import compiled as sim_compiled
from vtfic.sim.api import run_batch, run_scenario
from vtfic.sim.scenario import scenario


def _mixed() -> list:
    """Scenarios that differ in speed, terrain, seed, gains, plant kind and faults (all short)."""
    slope = scenario("single-slope").replace({"run.x_end": 1.2})
    road = scenario("iso8608-road").replace({"run.x_end": 0.8})
    return [
        slope.replace(speed=0.5),
        slope.replace(speed=2.0, control={"preset": "ic"}),
        slope.replace({"control.options.impedance.B_d": 350.0, "control.options.fdfe.predictor.ar_order": 3}),
        road.replace(seed=1),
        road.replace(seed=2, control={"preset": "vtfic-ff"}),
        slope.with_plant("leg").replace(speed=1.5),
        slope.replace(faults=[fault_case("force-bias", 0.6)]),   # a Python fault injector: the reference loop
        slope.with_plant("leg"),
    ]


def _assert_same_run(a, b):
    assert a.metrics == b.metrics
    assert a.result.signals.keys() == b.result.signals.keys()
    for name in a.result.signals:
        np.testing.assert_array_equal(a.result.signals[name], b.result.signals[name], err_msg=name)
    assert a.result.body.keys() == b.result.body.keys()
    for name in a.result.body:
        np.testing.assert_array_equal(a.result.body[name], b.result.body[name], err_msg=name)
    np.testing.assert_array_equal(a.result.time, b.result.time)
    assert a.result.counters == b.result.counters


@pytest.mark.slow
def test_every_batched_result_equals_its_single_run():
    scs = _mixed()
    assert len({sc.speed for sc in scs}) > 1 and len({sc.seed for sc in scs}) > 1
    batch = run_batch(scs, workers=2)
    assert len(batch) == len(scs)
    for sc, b in zip(scs, batch):
        assert b.scenario == sc
        _assert_same_run(run_scenario(sc), b)


@pytest.mark.slow
def test_a_robot_alone_and_among_others_gives_the_same_trajectory(monkeypatch):
    """Threads share nothing: groups smaller than the batch and one or two threads give the same runs."""
    import vtfic.sim.api as api
    scs = [scenario("single-slope").replace({"run.x_end": 0.8}, speed=s) for s in (0.5, 1.0, 1.5, 2.0, 2.5)]
    whole = run_batch(scs, workers=2)
    monkeypatch.setattr(api, "BATCH_GROUP", 2)
    for a, b in zip(whole, run_batch(scs, workers=1)):
        _assert_same_run(a, b)


@pytest.mark.slow
def test_batched_runs_use_one_compiled_loop_per_group(monkeypatch):
    calls = []
    real = sim_compiled.run_robots
    monkeypatch.setattr(sim_compiled, "run_robots", lambda robots, workers: (calls.append(len(robots)),
                                                                             real(robots, workers)))
    scs = [scenario("single-slope").replace({"run.x_end": 0.6}, speed=s) for s in (0.5, 1.0, 1.5)]
    run_batch(scs + [scs[0].with_plant("leg")], workers=2)
    assert sorted(calls) == [1, 3]


def test_robots_of_two_kinds_in_one_loop_are_refused():
    from vtfic.sim.scenario import build
    robots = []
    for kind in ("hexapod", "leg"):
        b = build(scenario("single-slope").replace({"run.x_end": 0.6}).with_plant(kind))
        robots.append(sim_compiled.prepare(b.plant, b.controller, b.resolved))
    with pytest.raises(TypeError, match="one plant kind"):
        sim_compiled.run_robots(robots, 1)
