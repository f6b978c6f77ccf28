"""Offscreen video of a MuJoCo run, with each leg's foot force shown.

Rendering needs an OpenGL context without a display: ``MUJOCO_GL=egl`` (Mesa's
EGL, Debian package ``libegl1`` with ``libgl1-mesa-dri``) or ``MUJOCO_GL=osmesa``
(``libosmesa6``); EGL is the default here.  Each frame shows MuJoCo's contact-force
arrows and, in the top-left corner, one bar per leg (LF … RF) whose height is F^e
(the full bar is 2·F^d ≈ 1200 N; the white tick marks 600 N).  Frames go to an
MP4 (or GIF, by the suffix) through imageio, written to a temporary file and
renamed, so a half-written video never appears.  ``MUJOCO_GL`` is set by
`vtfic.mujoco` before MuJoCo is imported.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .engine import mujoco

FULL_SCALE = 1200.0  # [N] bar height
COLOURS = np.array(
    [[230, 80, 60], [240, 160, 40], [220, 210, 60], [80, 190, 90], [60, 150, 230], [170, 90, 220]], np.uint8
)


class Recorder:
    """Frames of a MuJoCo plant's run at ``fps`` [frames/s], ``width`` × ``height`` [px], from a camera tracking the
    trunk from the right (RM's side), kept in memory until `finish` writes them to ``path``; the first frame is
    captured on construction."""

    def __init__(self, plant, path: Path, fps: float, width: int, height: int):
        self.path, self.fps = path, fps
        self.renderer = mujoco.Renderer(plant.model, height, width)
        self.option = mujoco.MjvOption()
        self.option.flags[mujoco.mjtVisFlag.mjVIS_CONTACTFORCE] = True
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = plant.layout.trunk
        # from the right: RM's slope in view
        self.camera.distance, self.camera.elevation, self.camera.azimuth = 3.8, -14.0, -55.0
        self.frames: list[np.ndarray] = []
        self.next_t = 0.0
        self.maybe_capture(plant)

    def maybe_capture(self, plant) -> None:
        """Capture a frame, with the force bars of the plant's last measurement, once the plant's time has reached
        the next frame's (every 1/``fps`` [s])."""
        if plant.t + 1e-9 < self.next_t:
            return
        self.next_t += 1.0 / self.fps
        self.renderer.update_scene(plant.data, self.camera, self.option)
        img = self.renderer.render().copy()
        self._bars(img, plant._meas.force)
        self.frames.append(img)

    @staticmethod
    def _bars(img: np.ndarray, force: np.ndarray) -> None:
        h, w, _ = img.shape
        bar_w, top, bottom = w // 24, 6, int(h * 0.24)  # top-left corner, over the sky
        span = bottom - top
        for i, f in enumerate(np.nan_to_num(force)):
            x0 = int(w * 0.03) + i * int(bar_w * 1.5)
            height = int(np.clip(f / FULL_SCALE, 0, 1) * span)
            img[top:bottom, x0 : x0 + bar_w] = (img[top:bottom, x0 : x0 + bar_w] * 0.4 + 30).astype(np.uint8)
            if height:
                img[bottom - height : bottom, x0 : x0 + bar_w] = COLOURS[i]
            tick = bottom - int(600.0 / FULL_SCALE * span)
            img[tick : tick + 2, x0 - 2 : x0 + bar_w + 2] = 255

    def finish(self) -> None:
        """Write the frames to ``path`` (a GIF by its suffix, else an MP4) through imageio, into a temporary file
        renamed into place, and close the renderer."""
        import imageio.v2 as imageio

        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".part" + self.path.suffix)
        # imageio's stub types the frames as list[ArrayLike], and a list is invariant: a list of arrays is refused
        if self.path.suffix.lower() == ".gif":
            imageio.mimsave(tmp, self.frames, duration=1.0 / self.fps, loop=0)  # type: ignore[arg-type]
        else:
            imageio.mimsave(tmp, self.frames, fps=self.fps, macro_block_size=8)  # type: ignore[arg-type]
        os.replace(tmp, self.path)
        self.renderer.close()
