"""MuJoCo, imported once, with the offscreen OpenGL backend chosen first.

MuJoCo reads ``MUJOCO_GL`` when it is first imported, so the choice is made here, the
only module that imports it: ``egl`` (Mesa's EGL) unless the user set another.  This
happens when a MuJoCo plant is first built, never when scenarios are loaded.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
from mujoco import rollout  # noqa: E402  # the bound's rollouts on every core (vtfic.mujoco.bound)

__all__ = ["mujoco", "rollout"]
