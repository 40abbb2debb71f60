"""What is needed to draw any frame of one video, and the painter that draws it."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .gl import renderer
from .overlay import Line, Overlay
from .scene import Backdrop, fast_scene

__all__ = ["FrameJob", "Painter"]


@dataclass
class FrameJob:
    """Everything needed to draw any frame of one video; sent to each worker process.

    ``model`` is the prepared copy (offscreen size, cheap floor); ``qpos[k]`` and
    ``lines[k]`` are frame ``k``'s pose and overlay text.
    """

    model: mujoco.MjModel
    width: int
    height: int
    camera: str | int
    qpos: np.ndarray
    lines: list[list[Line]] | None
    u_max: float
    sky: bool

    @property
    def frames(self) -> int:
        return int(self.qpos.shape[0])


class Painter:
    """Draws frames of a :class:`FrameJob`: replay, render, sky, overlay.

    Frame ``k`` depends on ``k`` alone (no state carried between frames), so any
    process can draw any frame and get the same pixels.
    """

    def __init__(self, job: FrameJob) -> None:
        self.job = job
        self.data = mujoco.MjData(job.model)
        self.renderer = renderer(job.model, job.height, job.width)
        fast_scene(self.renderer)
        self.option = mujoco.MjvOption()
        self.backdrop = Backdrop(job.width, job.height) if job.sky else None
        self.overlay = Overlay(job.width, job.height, job.u_max) if job.lines else None

    def paint(self, k: int, out: np.ndarray) -> None:
        """Draw frame ``k`` into ``out`` (H, W, 3) uint8."""
        self.render(k, out)
        self.finish(k, out)

    def render(self, k: int, out: np.ndarray) -> None:
        """The OpenGL part of frame ``k`` (MuJoCo holds the GIL throughout)."""
        job = self.job
        self.data.qpos[:] = job.qpos[k]
        mujoco.mj_forward(job.model, self.data)
        self.renderer.update_scene(self.data, camera=job.camera, scene_option=self.option)
        self.renderer.render(out=out)

    def finish(self, k: int, out: np.ndarray) -> None:
        """Sky and overlay of frame ``k`` (numpy and PIL: any thread, GIL mostly free)."""
        if self.backdrop is not None:
            self.backdrop.paint(out)
        if self.overlay is not None and self.job.lines is not None:
            self.overlay.draw(out, self.job.lines[k])

    def close(self) -> None:
        self.renderer.close()
