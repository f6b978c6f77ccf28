"""The compiled kernels equal the same source run uncompiled (the numpy backend: NUMBA_DISABLE_JIT=1 in a
child process, with the reduced plants' numpy code): every preset × both reduced plants × every built-in
scenario, and every fault kind, compared metric by metric; the mode-change logs must be identical.  This
checks the compilation and the plants' two codes, not the controller's arithmetic, whose oracles are
elsewhere (tests/test_control.py, test_reference.py, test_oracles.py, test_lqr_preview.py).

Tolerance: relative 1e-9.  Quantities that are zero by symmetry (the pitch of a robot whose only
disturbance is under RM, at x = 0) are pure round-off, about 1e-16 of their unit, in both backends; the
two roundings differ, so an absolute floor of 1e-9 in the metric's own unit (N, deg, m, s) is allowed.
"""

import json
import math

import numpy as np
import pytest

from vtfic.control import PRESET_OPTIONS
from vtfic.sim.api import run_many, run_scenario
from vtfic.sim.faults import FAULT_KINDS
from vtfic.sim.scenario import builtin_names, scenario

RTOL, ATOL = 1e-9, 1e-9
SHORT = 1.0   # [s] of simulated time passes every feature that matters for equality (the slope up to its apex)


def _flat(d, prefix=""):
    if isinstance(d, dict):
        out = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    return {prefix: d}


def assert_metrics_equal(a: dict, b: dict) -> None:
    fa, fb = _flat(a), _flat(b)
    assert fa.keys() == fb.keys()
    for key in fa:
        x, y = fa[key], fb[key]
        if isinstance(x, float) and isinstance(y, float):
            assert math.isclose(x, y, rel_tol=RTOL, abs_tol=ATOL), f"{key}: numpy {x!r} vs numba {y!r}"
        else:   # counts, logs (mode changes with times, legs and reasons) and nulls: identical
            assert x == y, f"{key}: numpy {json.dumps(x)[:300]} vs numba {json.dumps(y)[:300]}"


def _short(sc):
    if sc.duration() <= SHORT:
        return sc
    if sc.run.x_end is not None:
        return sc.replace({"run.x_end": sc.run.x_start + SHORT * sc.speed})
    return sc.replace({"run.duration": SHORT})


def _both(scs):
    """Each scenario on the numpy backend (one uncompiled child for all: run_many) and on numba."""
    uncompiled = run_many([sc.replace({"run.backend": "numpy"}) for sc in scs], workers=1)
    return [(a, run_scenario(sc, backend="numba")) for a, sc in zip(uncompiled, scs)]


@pytest.mark.parametrize("plant", ["hexapod", pytest.param("leg", marks=pytest.mark.slow)])
@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n == "single-slope" else pytest.mark.slow)
                                  for n in builtin_names()])   # the quick suite: the single slope, six legs
def test_every_preset_and_scenario_equal_on_both_backends(name, plant):
    scs = [_short(scenario(name).replace({"plant.kind": plant, "control.preset": preset}))
           for preset in PRESET_OPTIONS]
    for a, b in _both(scs):
        assert_metrics_equal(a.metrics.to_json(), b.metrics.to_json())
        np.testing.assert_allclose(b.result.signals["F_e"], a.result.signals["F_e"], rtol=1e-7, atol=1e-6)
        assert b.result.counters["mode_changes"] == a.result.counters["mode_changes"]


def test_every_fault_kind_equal_on_both_backends():
    from vtfic.experiments.faults import fault_case
    scs = [scenario("single-slope").replace({"run.x_end": 1.4, "control.preset": "vtfic",
                                             "faults": [fault_case(kind, 0.6)]}) for kind in FAULT_KINDS]
    for kind, (a, b) in zip(FAULT_KINDS, _both(scs)):
        assert a.metrics.faults_injected > 0, kind
        assert_metrics_equal(a.metrics.to_json(), b.metrics.to_json())
        assert b.result.counters["mode_changes"] == a.result.counters["mode_changes"], kind


def test_a_fault_free_run_is_one_compiled_loop_and_equals_the_stepwise_compiled_run():
    """The compiled loop (run_compiled) and the runner's Python loop over the same compiled parts agree."""
    from vtfic.sim.compiled import run_compiled
    from vtfic.sim.runner import simulate
    from vtfic.sim.scenario import build
    sc = scenario("multi-slope").replace({"run.x_end": 2.0})
    b1, b2 = build(sc, backend="numba"), build(sc, backend="numba")
    assert b1.compiled_loop
    r = b1.resolved
    loop = run_compiled(b1.plant, b1.controller, r)
    stepwise = simulate(b2.plant, b2.controller, r.duration, r.target)
    for key in loop.signals:
        np.testing.assert_array_equal(loop.signals[key], stepwise.signals[key], err_msg=key)
    np.testing.assert_array_equal(loop.time, stepwise.time)


def test_the_numpy_backend_is_the_same_kernels_uncompiled():
    """--backend numpy sets NUMBA_DISABLE_JIT=1 before numba is imported (the whole command uncompiled); an
    uncompiled child's kernels are plain Python functions; build() of a numpy scenario in a compiling process
    is refused in one line, since its controller would be compiled."""
    import subprocess
    import sys

    from vtfic import kernels
    from vtfic.control import compiled as core
    from vtfic.sim.scenario import build
    from vtfic.validation import ConfigError
    code = ("import sys, tempfile\nfrom vtfic.cli import main\n"
            "main(['run', 'single-slope', '--plant', 'leg', '--backend', 'numpy', '--set', 'run.x_end=0.1', '--quiet',"
            " '--out', tempfile.mkdtemp()], standalone_mode=False)\n"
            "from vtfic import kernels; print(kernels.compiled())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "False"   # the command itself ran uncompiled, in its own process
    assert kernels.compiled() and not kernels.uncompiled(kernels.compiled)
    assert kernels.uncompiled(_is_plain_function, "step_with") and not _is_plain_function("step_with")
    assert hasattr(core.step_with, "py_func")
    with pytest.raises(ConfigError, match="run.backend = numpy.*NUMBA_DISABLE_JIT=1"):
        build(scenario("flat").replace({"run.backend": "numpy"}))


def _is_plain_function(name: str) -> bool:
    import types

    from vtfic.control import compiled as core
    return isinstance(getattr(core, name), types.FunctionType)
