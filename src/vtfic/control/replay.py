"""``replay``: a velocity-level controller of the API that plays back a recorded sequence of foot velocity commands.

It is open loop: period k commands row k of the file, whatever the measurement says (the last row
stands after the file ends).  The safety layer still wraps it, so the guard keeps every command within
the limits and a failing leg still goes to IC.  It serves:

* the MuJoCo bound (`vtfic.mujoco.bound`), whose optimised commands it replays through the ordinary
  runner, so that the bound's figures come from the same metrics as every controller's;
* anyone who wants to rerun a recorded command sequence, e.g. a run's ``cmd_velocity`` columns saved
  as an array.

    vtfic run single-slope --plant mujoco --controller replay --set control.options.commands=plan.npy
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..validation import ConfigError, Params, field


def load_commands(path: str, n_legs: int) -> np.ndarray:
    """The commands [m/s] of a ``.npy`` file, ``(periods, n_legs)`` floats, all finite; a `ConfigError`
    naming ``control.options.commands`` otherwise."""
    where = f"control.options.commands = {path!r}"
    if not path:
        raise ConfigError(f"{where}: the replay controller needs a .npy file of (periods, {n_legs}) commands [m/s]")
    file = Path(path)
    if not file.is_file():
        raise ConfigError(f"{where}: no such file")
    try:
        u = np.load(file, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{where}: not a .npy array ({exc})") from None
    if u.ndim != 2 or u.shape[1] != n_legs or u.shape[0] == 0:
        raise ConfigError(f"{where}: shape {u.shape}, must be (periods ≥ 1, {n_legs}) [m/s]")
    if not np.all(np.isfinite(u)):
        raise ConfigError(f"{where}: holds non-finite values")
    return np.asarray(u, float)


class Replay:
    """Open-loop playback of ``commands``: Ẋ^c of period k is the file's row k [m/s] (module docstring)."""

    level = "velocity"

    class Params(Params):
        """The file to play back."""

        commands: str = field("", doc="a .npy file of (periods, legs) foot velocity commands [m/s], Z up")

    @staticmethod
    def init(params, plant, obs):
        """The commands loaded and checked against the plant's legs; playback starts at row 0."""
        return {"commands": load_commands(params.commands, plant.n_legs), "row": 0}

    @staticmethod
    def step(params, state, obs):
        """Row ``row`` of the commands (the last one after the end)."""
        u = state["commands"]
        row = min(state["row"], len(u) - 1)
        state["row"] += 1
        return state, u[row].copy(), {}
