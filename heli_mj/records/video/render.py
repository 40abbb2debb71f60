"""Render a recorded run into an mp4: :func:`render_video` (see :mod:`heli_mj.records.video`)."""

from __future__ import annotations

import contextlib
import copy
import functools
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import av
import mujoco
import numpy as np

from heli_mj.records.fault_state import faulty_at
from heli_mj.records.files import temporary_name
from heli_mj.records.trajectory import Trajectory
from heli_mj_controllers.params import NOMINAL

from .encoder import Encoder, FrameCallback
from .frames import FrameJob
from .overlay import Overlay
from .scene import cheap_floor, frame_qpos, frame_rows, qpos_addresses
from .workers import LocalFrames, WorkerFrames, auto_workers

if TYPE_CHECKING:
    from heli_mj_controllers.faults import Scenario

__all__ = ["StopRequested", "VideoInfo", "render_video"]

StopRequested = Callable[[], bool]


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`render_video` wrote.

    Attributes:
        frames: Number of video frames (those rendered before the stop, if interrupted).
        seconds: Video duration, ``frames / fps``.
        path: The mp4 file (absent if ``interrupted``).
        wall_s: Wall-clock time spent rendering and encoding.
        interrupted: ``stop_requested`` returned True before the last frame; no file
            was written (a previous file at ``path`` is left as it was).
        workers: Number of rendering processes (1: rendered in this process).
    """

    frames: int
    seconds: float
    path: Path
    wall_s: float = float("nan")
    interrupted: bool = False
    workers: int = 1


def render_video(
    model: mujoco.MjModel,
    traj: Trajectory,
    path: str | Path,
    *,
    fps: int = 30,
    width: int = 640,
    height: int = 480,
    camera: str | int = "track",
    overlay: bool = True,
    on_frame: FrameCallback | None = None,
    frame_format: str = "h264",
    crf: int = 23,
    preset: str = "veryfast",
    u_max: float = NOMINAL.u_max,
    jpeg_quality: int = 75,
    floor_half_size: float | None = 1.5,
    sky: bool = True,
    workers: int | None = None,
    stop_requested: StopRequested | None = None,
    worker_init: Callable[[], None] | None = None,
    scenario: Scenario | None = None,
) -> VideoInfo:
    """Replay ``traj`` on ``model`` and write an H.264 mp4.

    Args:
        model: The rig (joints ``travel`` (optional), ``elevation``, ``pitch``), best
            in its scene: :func:`scene_model` of the run's spec, or
            ``rig.build_model(params, mismatch, scene=True)``. It is copied, not changed.
        traj: The recorded run (travel from ``traj.x[:, 4]``).
        path: Output ``.mp4``; parent folders are created. Written under a temporary
            name and renamed when complete.
        fps: Frames per second; the video has ``round(fps * n * dt)`` frames, frame
            ``k`` showing the row nearest to ``t[0] + k / fps``.
        width: Frame width in pixels (even).
        height: Frame height in pixels (even).
        camera: Camera name or id of the model; ``-1`` for MuJoCo's free camera.
        overlay: Draw time, fault state and per motor the controller's command
            ``u_ctrl`` and the applied input ``u`` (``SAT`` when clipped).
        on_frame: Called as ``on_frame(t, data)`` for each frame, in time order, with
            ``t`` the frame's simulation time: with ``frame_format="h264"`` ``data`` is
            the frame's H.264 access unit in Annex B (SPS, PPS and the IDR slice on
            keyframes, no SEI, no B-frames), ready for
            ``RunLogger.write_camera(t, data, "h264")``; with ``"jpeg"`` a JPEG of the
            frame (overlay included). Called from the encoder's thread while the
            calling thread waits in this function.
        frame_format: ``"h264"`` or ``"jpeg"``, what ``on_frame`` receives.
        crf: x264 constant rate factor (lower is better and bigger).
        preset: x264 preset.
        u_max: Input limit, V, for the saturation marker.
        scenario: The run's fault scenario: the overlay's "fault active" follows its
            components (:mod:`heli_mj.records.fault_state`); None: the recorded fault.
        jpeg_quality: JPEG quality for ``frame_format="jpeg"``.
        floor_half_size: Infinite floor planes of the world are drawn as squares of
            this half size, m (a software renderer spends most of its time filling the
            floor out to the horizon); ``None`` leaves them infinite.
        sky: Paint a sky gradient behind the rig (the model's skybox is not drawn:
            it would cost a full-screen textured pass per frame).
        workers: Rendering processes (each its own OpenGL context; this process
            encodes). ``1`` renders here (and encodes in a thread); ``None``: 1 on up
            to two cores, else one per core but one, at most 4, and 1 for short
            videos (under 90 frames per worker a process costs more than it saves).
            The video is the same for any number.
        stop_requested: Polled before each frame; when it returns True the render
            stops, nothing is written (a previous file at ``path`` stays) and the
            result has ``interrupted=True``.
        worker_init: Called first in each rendering process (picklable; the CLI passes
            one that leaves SIGINT and SIGTERM to the parent, which stops cleanly).

    Returns:
        Frames written, video duration, path, wall time, whether it was interrupted.

    Raises:
        RenderError: No OpenGL context (one line naming the fix).
        ValueError: Bad sizes, frame format, workers, or a model without the rig's joints.
    """
    if width <= 0 or height <= 0 or width % 2 or height % 2:
        raise ValueError(f"width and height must be positive and even, got {width}x{height}")
    if frame_format not in ("h264", "jpeg"):
        raise ValueError(f"frame_format must be 'h264' or 'jpeg', got {frame_format!r}")
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps must be positive, got {fps!r}")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer or None, got {workers!r}")
    if traj.n == 0:
        raise ValueError("the trajectory is empty")
    wall0 = time.perf_counter()
    path = Path(path)

    model = copy.copy(model)  # rendering settings only; the caller's model stays as it is
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.quality.offsamples = 0
    model.vis.quality.shadowsize = 0
    cheap_floor(model, floor_half_size)
    qpos_addresses(model)  # the rig's joints, before the camera
    if isinstance(camera, str) and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        raise ValueError(f"model has no camera named {camera!r}")
    times, rows = frame_rows(traj, fps)
    lines = None
    if overlay:
        text = Overlay(width, height, u_max)
        u, v, fa = traj.u[rows], traj.v[rows], traj.fa[rows]
        u_ctrl = np.where(np.isfinite(traj.u_ctrl[rows]), traj.u_ctrl[rows], traj.u0[rows])
        tracking = bool(np.any(traj.r != 0.0))  # the reference, only where there is one
        x, r = traj.x[rows], traj.r[rows]
        lines = [
            text.lines(
                float(times[k]),
                u_ctrl[k],
                u[k],
                v[k],
                fa[k],
                *((x[k], r[k]) if tracking else ()),
                faulty=None if scenario is None else faulty_at(scenario, float(times[k])),
            )
            for k in range(len(rows))
        ]
    job = FrameJob(
        model=model,
        width=width,
        height=height,
        camera=camera,
        qpos=frame_qpos(model, traj, rows),
        lines=lines,
        u_max=u_max,
        sky=sky,
    )
    count = workers if workers is not None else auto_workers(job.frames)
    count = min(count, job.frames)

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    frames: LocalFrames | WorkerFrames | None = None
    encoder = None
    done = 0
    try:
        frames = LocalFrames(job) if count == 1 else WorkerFrames(job, count, worker_init)
        encoder = Encoder(
            tmp,
            fps,
            width,
            height,
            crf=crf,
            preset=preset,
            t0=float(traj.t[0]),
            on_frame=on_frame,
            frame_format=frame_format,
            jpeg_quality=jpeg_quality,
        )
        for k in range(job.frames):
            if stop_requested is not None and stop_requested():
                break
            try:
                rgb = frames.get(k)
            except RuntimeError:
                if stop_requested is not None and stop_requested():
                    break  # a signal to the process group ended a worker as well
                raise
            if isinstance(frames, LocalFrames):
                encoder.put(
                    k,
                    float(times[k]),
                    rgb,
                    functools.partial(frames.finish, k),
                    functools.partial(frames.release, rgb),
                )
            else:
                frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")  # a copy: slot freed
                frames.release(k)
                encoder.put(k, float(times[k]), frame)
            done += 1
        if done == job.frames:
            encoder.finish()
            encoder = None
            os.replace(tmp, path)
    finally:
        if encoder is not None:
            encoder.abort()
        if frames is not None:
            frames.close()
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return VideoInfo(
        frames=done,
        seconds=done / fps,
        path=path,
        wall_s=time.perf_counter() - wall0,
        interrupted=done < job.frames,
        workers=count,
    )
