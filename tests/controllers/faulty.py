"""Controllers of the API that misbehave, for tests/test_controller_api.py."""

import numpy as np

from vtfic.control.api import compiled_step
from vtfic.validation import Params, field


class _NoParams(Params):
    pass


class _Stateless:
    """No parameters, no state: a subclass gives its level and its step."""

    Params = _NoParams

    @staticmethod
    def init(params, plant, obs):
        return None


class RaisesAt:
    """Raises at a given period."""

    level = "target"

    class Params(Params):
        at: int = field(50, ge=0, le=10**6, doc="the period at which step raises")

    @staticmethod
    def init(params, plant, obs):
        return 0

    @staticmethod
    def step(params, k, obs):
        if k == params.at:
            raise ZeroDivisionError("boom")
        return k + 1, np.full(plant_legs(obs), obs.target_force), {"k": float(k)}


def plant_legs(obs):
    return obs.force.shape[0]


class InitRaises:
    level = "target"
    Params = _NoParams

    @staticmethod
    def init(params, plant, obs):
        raise RuntimeError("no start")

    @staticmethod
    def step(params, state, obs):   # never reached
        return state, obs.force, {}


class WrongShape(_Stateless):
    level = "target"

    @staticmethod
    def step(params, state, obs):
        return state, np.zeros(3), {}


class NaNVelocity(_Stateless):
    """Emits NaN on legs 0 and 2, a sane command elsewhere."""

    level = "velocity"

    @staticmethod
    def step(params, state, obs):
        v = np.zeros(obs.force.shape[0])
        v[[0, 2]] = np.nan
        return state, v, {}


class HugeVelocity(_Stateless):
    level = "velocity"

    @staticmethod
    def step(params, state, obs):
        return state, np.full(obs.force.shape[0], 1e6), {}


class HugeTarget(_Stateless):
    level = "target"

    @staticmethod
    def step(params, state, obs):
        return state, np.full(obs.force.shape[0], 1e9), {}


class Recorder:
    """Keeps every observation it was given (class-level, for the test to read)."""

    level = "target"
    Params = _NoParams
    seen: list = []
    facts: list = []

    @staticmethod
    def init(params, plant, obs):
        Recorder.seen.clear()
        Recorder.facts[:] = [plant]
        return None

    @staticmethod
    def step(params, state, obs):
        Recorder.seen.append(obs)
        return state, np.full(obs.force.shape[0], obs.target_force), {}


class NotAController:
    level = "force"
    Params = _NoParams


class ZeroResidual:
    """A residual controller that offsets nothing (its base preset's run, exactly) or every leg by a constant."""

    level = "residual"

    class Params(Params):
        base: str = field("recommended", doc="the preset whose targets it offsets")
        offset: float = field(0.0, unit="N", ge=-1000, le=1000, doc="the offset on every leg")

    @staticmethod
    def init(params, plant, obs):
        return plant.n_legs

    @staticmethod
    def step(params, n, obs):
        return n, np.full(n, params.offset), {}


class ResidualWithoutBase(_Stateless):
    """Residual, but names no base preset."""

    level = "residual"

    @staticmethod
    def step(params, state, obs):
        return state, np.zeros(6), {}


class Scripted(_Stateless):
    """Velocity level: returns the rows of ``Scripted.outputs`` in turn (set by the test), then zeros."""

    level = "velocity"
    outputs: list = []

    @staticmethod
    def step(params, k, obs):
        k = 0 if k is None else k
        out = Scripted.outputs[k] if k < len(Scripted.outputs) else np.zeros(plant_legs(obs))
        return k + 1, np.asarray(out, float), {}


# -- compiled steps (vtfic.control.api.compiled_step): the same misbehaviour inside the compiled loop --------
class CompiledNaNVelocity(_Stateless):
    """Emits NaN on legs 0 and 2, zero elsewhere, from the compiled loop."""

    level = "velocity"
    diagnostics = ()

    @compiled_step
    def step(p, state, force, height, velocity, body, info, modes, out, diag):
        for j in range(out.shape[0]):
            out[j] = 0.0
        out[0] = np.nan
        out[2] = np.nan


class CompiledHugeTarget(_Stateless):
    level = "target"
    diagnostics = ()

    @compiled_step
    def step(p, state, force, height, velocity, body, info, modes, out, diag):
        for j in range(out.shape[0]):
            out[j] = 1e9


class CompiledHugeVelocity(_Stateless):
    level = "velocity"
    diagnostics = ()

    @compiled_step
    def step(p, state, force, height, velocity, body, info, modes, out, diag):
        for j in range(out.shape[0]):
            out[j] = 1e6


class CompiledBadState(CompiledHugeTarget):
    """Its init returns a 2-D state, which a compiled step cannot take."""

    @staticmethod
    def init(params, plant, obs):
        return np.zeros((2, 2))


class CompiledRaisesAt(CompiledHugeTarget):
    """Its compiled step raises from 50 ms on (period 50 at 1 ms), inside the compiled loop."""

    @compiled_step
    def step(p, state, force, height, velocity, body, info, modes, out, diag):
        if info[1] > 0.0495:
            raise ValueError("boom")
        for j in range(out.shape[0]):
            out[j] = info[2]


class InterruptedAt(RaisesAt):
    """Ctrl-C while its step runs, at a given period."""

    @staticmethod
    def step(params, k, obs):
        if k == params.at:
            raise KeyboardInterrupt
        return k + 1, np.full(plant_legs(obs), obs.target_force), {}
