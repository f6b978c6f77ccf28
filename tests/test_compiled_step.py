"""A controller of the API runs inside the compiled loop, one run or a batch: a compiled step
(vtfic.control.api.compiled_step) in the loop itself, a plain-Python one called back from it
(api.python_bridge).  examples/controllers/force_pd_numba.py and force_pd.py, two sources of one law, give
the same run, inside the loop and through the runner's Python loop."""

from pathlib import Path

import numpy as np
import pytest

from vtfic.control import api
from vtfic.sim.api import run_batch, run_scenario
from vtfic.sim.scenario import build, scenario
from vtfic.validation import ConfigError, Params, field

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "controllers"
FAULTY = Path(__file__).resolve().parent / "controllers" / "faulty.py"
PLAIN = f"{EXAMPLES / 'force_pd.py'}:ForcePD"
NUMBA = f"{EXAMPLES / 'force_pd_numba.py'}:ForcePDNumba"
CASES = {
    "hexapod": scenario("multi-slope").replace({"run.x_end": 0.8}),
    "leg": scenario("single-slope").replace({"run.x_end": 0.6}),
}


def with_controller(case, name, **options):
    return CASES[case].replace({"control.preset": name, "control.options": {"k_pitch": 20000.0, **options}})


def assert_same_run(a, b):
    assert set(a.result.signals) == set(b.result.signals)
    for name, values in a.result.signals.items():
        np.testing.assert_array_equal(values, b.result.signals[name], err_msg=name)
    assert set(a.result.diagnostics) == set(b.result.diagnostics) == {"shift"}
    np.testing.assert_array_equal(a.result.diagnostics["shift"], b.result.diagnostics["shift"])


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_compiled_step_runs_in_the_compiled_loop_and_equals_the_law_in_python(case):
    plain, numba = with_controller(case, PLAIN), with_controller(case, NUMBA)
    assert build(numba).compiled_loop and build(plain).compiled_loop
    a, b = run_scenario(plain), run_scenario(numba)
    assert_same_run(a, b)
    # the law did act: the gain moves the run (a vacuous equality of two idle controllers would not)
    if case == "hexapod":
        assert np.max(np.abs(b.result.diagnostics["shift"])) > 1.0
        c = run_scenario(with_controller(case, NUMBA, k_pitch=0.0, k_roll=0.0))
        assert not np.array_equal(c.result.signals["F_e"], b.result.signals["F_e"])


def test_a_batch_of_compiled_steps_equals_its_runs_one_by_one():
    scenarios = [with_controller("hexapod", NUMBA, k_pitch=k) for k in (0.0, 5000.0, 40000.0)]
    scenarios.append(with_controller("leg", NUMBA))
    for one, batched in zip((run_scenario(s) for s in scenarios), run_batch(scenarios, workers=2)):
        assert_same_run(one, batched)


@pytest.mark.parametrize("name", [NUMBA, PLAIN])
def test_the_same_step_outside_the_compiled_loop_gives_the_same_run(name):
    """A fault at the run's end sends it through the runner's Python loop, which calls the step from Python;
    before the fault, the loop inside numba and the loop in Python agree exactly."""
    sc = with_controller("hexapod", name)
    late = sc.replace({"faults": [{"kind": "force-dropout", "leg": "RM", "start": 0.7, "end": 0.8}]})
    assert not build(late).compiled_loop
    a, b = run_scenario(sc), run_scenario(late)
    before = a.result.time < 0.7 - 1e-9
    assert before.sum() > 500
    for name, values in a.result.signals.items():
        np.testing.assert_array_equal(values[before], b.result.signals[name][before], err_msg=name)
    np.testing.assert_array_equal(a.result.diagnostics["shift"][before], b.result.diagnostics["shift"][before])
    assert not np.array_equal(a.result.signals["F_sensor"], b.result.signals["F_sensor"])  # the fault did act


def test_uncompiled_it_is_the_same_source_run_as_python():
    sc = with_controller("leg", NUMBA).replace({"run.x_end": 0.2})
    compiled, plain = run_scenario(sc), run_scenario(sc, backend="numpy")
    for name, values in compiled.result.signals.items():
        np.testing.assert_allclose(plain.result.signals[name], values, rtol=1e-9, atol=1e-9, err_msg=name)


def test_its_parameters_are_packed_in_their_declared_order_and_named_by_their_slots():
    ForcePDNumba = api.find(NUMBA).cls
    P = api.param_slots(ForcePDNumba.Params)
    p = api.packed_params(ForcePDNumba.Params(k_roll=7.0))
    assert p[P.k_roll] == 7.0 and p[P.k_pitch] == 2000.0 and len(p) == len(P) == 4


def test_a_step_numba_cannot_compile_is_refused_in_one_line():
    def step(p, state, force, height, velocity, body, info, modes, out, diag):
        out[0] = {"a": 1}["a"] + "text"

    with pytest.raises(ConfigError) as err:
        api.compiled_step(step)
    assert "compiled_step" in str(err.value) and "numba cannot compile it" in str(err.value)
    assert "\n" not in str(err.value)


def test_a_parameter_that_is_not_a_number_is_refused():
    class Named(Params):
        name: str = field("x", doc="not a number")

    with pytest.raises(ConfigError, match=r"Named.name = 'x': a compiled step's parameters must be numbers"):
        api.packed_params(Named())


@pytest.mark.mujoco
def test_on_mujoco_the_compiled_step_runs_from_the_python_loop():
    pytest.importorskip("mujoco")
    sc = with_controller("hexapod", NUMBA).replace({"plant.kind": "mujoco", "run.x_end": 0.3})
    run = run_scenario(sc)
    assert run.result.failure is None and np.all(np.isfinite(run.result.signals["cmd_velocity"]))
    assert np.max(np.abs(run.result.diagnostics["shift"])) > 0.0


@pytest.mark.parametrize("name", ["CompiledRaisesAt", "RaisesAt"])
def test_a_raising_step_fails_its_own_run_of_a_batch_at_its_period(capfd, name):
    raising = CASES["hexapod"].replace({"control.preset": f"{FAULTY}:{name}"})
    fine = with_controller("hexapod", NUMBA)
    failed, ok = run_batch([raising, fine], workers=2)
    assert failed.result.failure["period"] == 50 and len(failed.result.time) == 50
    assert "step raised" in failed.result.failure["message"] and "boom" in failed.result.failure["message"]
    assert failed.metrics.controller_failure["period"] == 50
    assert ok.result.failure is None
    assert_same_run(ok, run_scenario(fine))
    assert "Traceback" not in capfd.readouterr().err  # numba's report of the exception is taken over


def test_ctrl_c_in_a_called_back_step_interrupts_the_run_instead_of_failing_it():
    sc = CASES["hexapod"].replace({"control.preset": f"{FAULTY}:InterruptedAt"})
    assert build(sc).compiled_loop
    with pytest.raises(KeyboardInterrupt):
        run_scenario(sc)
