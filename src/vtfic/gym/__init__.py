"""Gymnasium environments over vtfic's plants, scenarios, safety layer and compiled batches (extra
``vtfic[gym]``; ``docs/gym.md``).

Importing this package registers, in the ``vtfic/`` namespace:

* ``vtfic/Hexapod-v0``: the six-legged robot, ``plant="hexapod"`` (reduced, default) or ``"mujoco"``;
* ``vtfic/Leg-v0``: the single leg.

``gymnasium.make("vtfic/Hexapod-v0", action="target", base="recommended")`` gives one robot
(`VtficEnv`); ``gymnasium.make_vec("vtfic/Hexapod-v0", num_envs=1024,
vectorization_mode="vector_entry_point")`` the native vector environment (`VtficVectorEnv`).  The
options are `EnvConfig`'s.  Without the import, ``gymnasium.make("vtfic.gym:vtfic/Hexapod-v0")``
imports it first (Gymnasium's ``module:id`` form).
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # one line, not a traceback, for a user without the extra
    raise ImportError(f"vtfic.gym needs the gym extra: pip install 'vtfic[gym]' ({exc})") from None

from .config import EnvConfig, RewardWeights
from .env import VtficEnv, VtficVectorEnv

ENVIRONMENTS = {"vtfic/Hexapod-v0": {"plant": "hexapod"}, "vtfic/Leg-v0": {"plant": "leg"}}


def register_envs() -> None:
    """Register vtfic's environments with Gymnasium (idempotent)."""
    for env_id, kwargs in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="vtfic.gym.env:VtficEnv",
                vector_entry_point="vtfic.gym.env:VtficVectorEnv",
                kwargs=dict(kwargs),
            )


register_envs()

__all__ = ["ENVIRONMENTS", "EnvConfig", "RewardWeights", "VtficEnv", "VtficVectorEnv", "register_envs"]
