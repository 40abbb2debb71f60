"""Headless videos of a recorded run: MuJoCo offscreen rendering (EGL) into H.264 mp4.

:func:`render_video` *replays* a :class:`~heli_mj.records.trajectory.Trajectory`: for each
video frame it puts the recorded travel, elevation and pitch angles of the row
nearest to the frame time into a private ``MjData``, runs ``mj_forward`` and renders.
Nothing of the simulation that produced the trajectory is touched, so rendering can
never change the physics, and a video can be made again later from a saved run.
:func:`scene_model` puts the rig of a run on the floor and under the light of
``assets/scene.xml``.

The package is cut along the seams of a render:

==============  ==================================================================
``gl``          the OpenGL context: :class:`RenderError`, :func:`ensure_gl`
``scene``       the scene, the cheap render settings, the sky, the replayed poses
``overlay``     the text table drawn over each frame (fault state, commands)
``frames``      everything needed to draw frame ``k``, and the painter that draws it
``workers``     who draws: this thread, or render processes in shared memory
``encoder``     H.264 into the mp4 and the ``on_frame`` units, in a thread
``render``      :func:`render_video`, which ties them together
==============  ==================================================================

Rendering is set up to be cheap on a CPU (Mesa's software EGL): no shadows,
reflections, haze, skybox (a sky gradient is painted into the empty background
instead) or multisampling, and the infinite floor drawn as a 3 m square (filling the
floor to the horizon is most of a software renderer's time).

MuJoCo's render holds the GIL, so threads cannot share the rendering. With one
worker (the default on up to two cores) this thread renders while the encoder's
thread paints the sky and the overlay and encodes: both cores are busy. With more,
``workers`` processes render, each with its own OpenGL context, while this process
encodes in frame order; that pays from three cores on (a process costs about 0.5 s
to start, and on two cores the encoder needs one). Frame ``k`` is always the same
picture whichever process drew it, so the video does not depend on the number of
workers. 600 frames (20 s) at 640x480 take about 4-5 s on 2 CPU cores.

The frames are encoded with libx264 (``yuv420p``, CRF 23, preset ``veryfast``, no
B-frames, a keyframe every second), so the same packets can also go on the MCAP
``/camera`` topic as ``foxglove.CompressedVideo`` through the ``on_frame`` callback;
FFmpeg's bitstream filters turn them into Annex B access units (``h264_mp4toannexb``,
SPS and PPS before each IDR slice; ``filter_units`` drops x264's SEI).

The mp4 is written under a temporary name in the same folder and renamed onto its
final name when complete: a render that fails or is stopped leaves no partial file.

``MUJOCO_GL`` is set to ``egl`` by :mod:`heli_mj` (and here, if that did not happen)
unless the user chose a backend; :func:`ensure_gl` checks that an OpenGL context can
be made and otherwise raises :class:`RenderError` with one line naming the fix.
"""

from __future__ import annotations

import os

# Headless rendering unless the user chose (heli_mj/__init__ does the same); before any
# module of this package imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")

from .gl import RenderError, ensure_gl  # noqa: E402
from .overlay import MOTOR_COLOURS  # noqa: E402
from .render import VideoInfo, render_video  # noqa: E402
from .scene import scene_model  # noqa: E402

__all__ = ["MOTOR_COLOURS", "RenderError", "VideoInfo", "ensure_gl", "render_video", "scene_model"]
