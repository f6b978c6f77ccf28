"""Every preset's behaviour against stored figures (tests/golden/controllers/runs.json, made by its
make_golden.py at the commit it records): a refactor of the controllers' one source must leave them equal.

Tolerance: relative 1e-9, absolute 1e-9 in each figure's unit (N, deg, m, m/s), for the round-off of
another numpy or numba than the file records; counts are exact."""

import importlib.util
import json
import math
from pathlib import Path

import pytest

from vtfic.sim.api import run_batch

GOLDEN = Path(__file__).parent / "golden" / "controllers"


def _maker():
    spec = importlib.util.spec_from_file_location("make_golden", GOLDEN / "make_golden.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _compare(key, got, want):
    if isinstance(want, dict):
        assert set(got) == set(want), key
        for k in want:
            _compare(f"{key}.{k}", got[k], want[k])
    elif isinstance(want, list):
        assert len(got) == len(want), key
        for k, (a, b) in enumerate(zip(got, want)):
            _compare(f"{key}[{k}]", a, b)
    elif isinstance(want, float):
        assert math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-9), f"{key}: {got!r}, stored {want!r}"
    else:
        assert got == want, f"{key}: {got!r}, stored {want!r}"


def test_every_preset_runs_as_the_stored_figures_say():
    maker = _maker()
    stored = json.loads((GOLDEN / "runs.json").read_text())["runs"]
    cases = maker.scenarios()
    assert {key for key, _ in cases} == set(stored)
    for (key, _), run in zip(cases, run_batch([sc for _, sc in cases])):
        _compare(key, maker.figures(run), stored[key])
