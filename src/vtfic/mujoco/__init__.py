"""vtfic.mujoco — the 3D robot on MuJoCo (extra ``vtfic[mujoco]``); see README.md here and docs/mujoco.md.

Importing this package imports neither MuJoCo nor anything else, and changes nothing in the
process: scenarios validate ``plant.mujoco`` (`.params`) without the extra.  MuJoCo is
loaded through `.engine` when a MuJoCo plant is first built.
"""
