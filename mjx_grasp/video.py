"""Offscreen video of a replayed episode (mujoco.Renderer; headless through EGL, MUJOCO_GL=egl)."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco  # MUJOCO_GL: egl unless set (mjx_grasp.runtime.configure)
import numpy as np

from mjx_grasp import scene


class VideoError(RuntimeError):
    """Rendering is not possible here; the message is one line for a user."""


class FrameRecorder:
    """Collects frames of a CPU twin's MjData every `every` policy steps, then writes a .gif or .mp4."""

    def __init__(self, config, width: int = 480, height: int = 360, every: int = 5):
        model = scene.load_model(config.object, config.object_xml, config.sim_dt, config.objects)
        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as err:
            raise VideoError(f"offscreen rendering unavailable (MUJOCO_GL="
                             f"{os.environ.get('MUJOCO_GL')}): {str(err).splitlines()[0]}") from None
        self.camera = mujoco.MjvCamera()
        self.camera.lookat[:] = (0.45, 0.0, 0.18)
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.5, 145.0, -22.0
        self.every = every
        self.fps = 1.0 / (config.ctrl_dt * every)
        self.frames: list[np.ndarray] = []
        self._count = 0

    def capture(self, data: mujoco.MjData) -> None:
        if self._count % self.every == 0:
            self.renderer.update_scene(data, self.camera)
            self.frames.append(self.renderer.render().copy())
        self._count += 1

    def save(self, path: str | Path) -> int:
        """Write the frames; returns how many."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix.lower() == ".gif":
            from PIL import Image

            images = [Image.fromarray(f) for f in self.frames]
            images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                           duration=int(round(1000 / self.fps)))
        else:
            import imageio.v3 as iio

            iio.imwrite(path, np.stack(self.frames), fps=self.fps, codec="libx264")
        return len(self.frames)
