"""vtfic.mujoco — the 3D robot on MuJoCo (extra ``vtfic[mujoco]``); see README.md here and docs/mujoco.md.

Importing this package does not import MuJoCo (scenarios validate ``plant.mujoco``
without the extra).  It sets ``MUJOCO_GL=egl`` unless already set, because the
OpenGL backend must be chosen before MuJoCo is first imported (offscreen video).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
