"""Headless videos of a recorded run: MuJoCo offscreen rendering (EGL) into H.264 mp4.

:func:`render_video` *replays* a :class:`~heli_mj.records.trajectory.Trajectory`: for each
video frame it puts the recorded travel, elevation and pitch angles of the row
nearest to the frame time into a private ``MjData``, runs ``mj_forward`` and renders.
Nothing of the simulation that produced the trajectory is touched, so rendering can
never change the physics, and a video can be made again later from a saved run.
:func:`scene_model` puts the rig of a run on the floor and under the light of
``assets/scene.xml``.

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

import contextlib
import copy
import ctypes
import functools
import importlib.util
import io
import math
import multiprocessing
import os
import queue
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

# Headless rendering unless the user chose (heli_mj/__init__ does the same).
os.environ.setdefault("MUJOCO_GL", "egl")

import av  # noqa: E402
import av.bitstream  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, ImageDraw, ImageFont  # noqa: E402

from heli_mj.errors import WorkFailure  # noqa: E402
from heli_mj.processes import die_with_parent  # noqa: E402
from heli_mj_controllers.params import NOMINAL  # noqa: E402

from .fault_state import faulty_at  # noqa: E402
from .files import temporary_name  # noqa: E402
from .trajectory import Trajectory  # noqa: E402

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

__all__ = ["RenderError", "VideoInfo", "ensure_gl", "render_video", "scene_model"]

FrameCallback = Callable[[float, bytes], None]
StopRequested = Callable[[], bool]

_FIXES = {
    "egl": "install libegl1 and libgl1-mesa-dri, or set MUJOCO_GL=osmesa",
    "osmesa": "install libosmesa6, or set MUJOCO_GL=egl",
    "glfw": "glfw needs a display; set MUJOCO_GL=egl for headless rendering",
    "glx": "glx needs an X display; set MUJOCO_GL=egl for headless rendering",
}
_WHAT = {"egl": "no EGL display available", "osmesa": "OSMesa could not create a context"}

# Below this many frames per worker, starting a process (about 0.5 s) costs more than
# the worker saves.
_MIN_FRAMES_PER_WORKER = 90
_MAX_WORKERS = 4
_SLOTS = 3  # frames in flight per worker


class RenderError(RuntimeError, WorkFailure):
    """No OpenGL context could be created for offscreen rendering (message: one line)."""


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


def _loaded_backend() -> str | None:
    """The back end MuJoCo chose when it was imported (``MUJOCO_GL`` then), if known."""
    for name in ("mujoco.rendering.classic.gl_context", "mujoco.gl_context"):
        module = sys.modules.get(name)
        if module is not None and isinstance(getattr(module, "_MUJOCO_GL", None), str):
            return module._MUJOCO_GL.strip().lower() or "glfw"
    return None


def _gl_error(exc: BaseException) -> RenderError:
    backend = os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"
    loaded = _loaded_backend()
    if loaded is not None and loaded != backend:
        return RenderError(
            f"MuJoCo was imported with MUJOCO_GL={loaded}, now {backend}: set MUJOCO_GL "
            "before the first 'import mujoco' (importing heli_mj first does it)"
        )
    what = _WHAT.get(backend, "cannot create an OpenGL context")
    fix = _FIXES.get(backend, "set MUJOCO_GL=egl (or osmesa) for headless rendering")
    return RenderError(f"{what} (MUJOCO_GL={backend}): {fix}")


def _renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except ValueError:
        raise  # a bad size: not a GL problem
    except Exception as exc:  # noqa: BLE001 - GL back ends raise all sorts
        raise _gl_error(exc) from exc


def ensure_gl() -> None:
    """Check that MuJoCo can render offscreen with the current ``MUJOCO_GL``.

    Raises:
        RenderError: One line naming the fix, e.g. ``no EGL display available
            (MUJOCO_GL=egl): install libegl1 and libgl1-mesa-dri, or set
            MUJOCO_GL=osmesa``.
    """
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>"
    )
    renderer = _renderer(model, 8, 8)
    try:
        renderer.update_scene(mujoco.MjData(model))
        renderer.render()
    except Exception as exc:  # noqa: BLE001
        raise _gl_error(exc) from exc
    finally:
        renderer.close()


# --------------------------------------------------------------------------- scene


def scene_model(rig: mujoco.MjSpec | str) -> mujoco.MjModel:
    """The rig of a run inside ``assets/scene.xml``: floor, light and visual settings.

    A run's model is the bare rig (``build_spec(params, mismatch)``, no floor or light);
    its video should show it in the scene. The scene's ``<include>`` of the rig is
    resolved to *this* rig, so a mismatch that moves visible parts (the counterweight)
    shows in the video.

    Args:
        rig: The run's ``MjSpec`` or its MJCF text (``spec.to_xml()``, which the run
            job also attaches to its MCAP log).

    Returns:
        The compiled scene, for :func:`render_video`. Simulate with the spec's own
        model: the MJCF round trip rounds the solved numbers (to about 1e-7).
    """
    from heli_mj.plants.rig import MODEL_XML, SCENE_XML

    xml = rig.to_xml() if isinstance(rig, mujoco.MjSpec) else str(rig)
    scene = SCENE_XML.read_text()
    if f'file="{MODEL_XML.name}"' not in scene:
        raise ValueError(f"{SCENE_XML.name} does not include {MODEL_XML.name}")
    return mujoco.MjSpec.from_string(scene, include={MODEL_XML.name: xml.encode()}).compile()


# --------------------------------------------------------------------------- replay


def _frame_rows(traj: Trajectory, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times (from ``t[0]``, step ``1/fps``) and the nearest trajectory rows.

    The trajectory covers ``n * dt`` seconds (row ``k`` holds over
    ``[t[k], t[k+1])``), so it gets ``round(fps * n * dt)`` frames.
    """
    n = traj.n
    if n == 0:
        return np.zeros(0), np.zeros(0, dtype=int)
    dt = traj.dt if n > 1 else 1.0 / fps
    frames = max(1, int(round(fps * n * dt)))
    times = traj.t[0] + np.arange(frames) / fps
    idx = np.clip(np.searchsorted(traj.t, times), 1, n - 1) if n > 1 else np.zeros(frames, int)
    if n > 1:
        left = idx - 1
        idx = np.where(np.abs(traj.t[left] - times) <= np.abs(traj.t[idx] - times), left, idx)
    return times, idx.astype(int)


def _qpos_addresses(model: mujoco.MjModel) -> dict[str, int]:
    out = {}
    for name in ("travel", "elevation", "pitch"):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0 and name != "travel":
            raise ValueError(f"model has no joint named {name!r}")
        out[name] = int(model.jnt_qposadr[jid]) if jid >= 0 else -1
    return out


def _frame_qpos(model: mujoco.MjModel, traj: Trajectory, rows: np.ndarray) -> np.ndarray:
    """``qpos`` of every frame (``qpos0`` with the recorded travel, elevation and pitch)."""
    qadr = _qpos_addresses(model)
    qpos = np.repeat(model.qpos0[None, :], len(rows), axis=0)
    x = traj.x[rows]
    if qadr["travel"] >= 0:
        travel = x[:, 4]
        qpos[:, qadr["travel"]] = np.where(np.isfinite(travel), travel, model.qpos0[qadr["travel"]])
    qpos[:, qadr["elevation"]] = np.nan_to_num(x[:, 0])
    qpos[:, qadr["pitch"]] = np.nan_to_num(x[:, 1])
    return qpos


def _fast_scene(renderer: mujoco.Renderer) -> None:
    """Turn off what a software renderer pays most for and a rig video does not need."""
    flags = renderer.scene.flags
    for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG", "mjRND_HAZE"):
        if hasattr(mujoco.mjtRndFlag, flag):
            flags[getattr(mujoco.mjtRndFlag, flag)] = 0


def _cheap_floor(model: mujoco.MjModel, half_size: float | None) -> None:
    """Draw infinite world planes as finite squares (most of the fill-rate cost).

    A plane's third size is the grid it is drawn with (its texture is separate): the
    scene's 5 cm grid is 3600 quads over a 3 m square, a quarter of the frame's render
    time, for a lighting that directional lights (the scene's) make uniform anyway.
    The square is drawn as 2 x 2 quads (the same pixels to within one or two a frame).
    """
    if half_size is None:
        return
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_bodyid[g] == 0:
            size = model.geom_size[g]
            if size[0] <= 0 or size[0] > half_size:
                size[0] = half_size
            if size[1] <= 0 or size[1] > half_size:
                size[1] = half_size
            size[2] = max(size[0], size[1])


class _Backdrop:
    """A sky gradient painted where nothing was drawn (exact black).

    A skybox costs a software renderer a full-screen textured pass; the rig's lit
    materials never come out as pure black (ambient light), so the empty background
    can be found and filled afterwards for a fraction of that cost.
    """

    def __init__(
        self,
        width: int,
        height: int,
        top: tuple[int, int, int] = (78, 118, 158),
        bottom: tuple[int, int, int] = (18, 28, 40),
    ) -> None:
        ramp = np.linspace(0.0, 1.0, height)[:, None]
        column = (1.0 - ramp) * np.array(top) + ramp * np.array(bottom)
        image = np.repeat(column[:, None, :], width, axis=1).astype(np.uint8)
        self.rows = image.reshape(height, width * 3)
        self.scratch = np.empty_like(self.rows)

    def paint(self, rgb: np.ndarray) -> None:
        """Fill the pure-black pixels of ``rgb`` (H, W, 3) in place."""
        empty = (rgb[..., 0] | rgb[..., 1] | rgb[..., 2]) == 0
        # Byte mask 0xFF at empty pixels; rgb |= sky & mask (empty pixels are 0). Three
        # times faster than np.copyto(..., where=) or boolean indexing.
        mask = np.repeat(empty, 3, axis=1).view(np.uint8)
        np.negative(mask, out=mask)
        np.bitwise_and(self.rows, mask, out=self.scratch)
        flat = rgb.reshape(self.rows.shape)
        np.bitwise_or(flat, self.scratch, out=flat)


# --------------------------------------------------------------------------- overlay

_WHITE, _DIM, _ALERT = (235, 235, 235), (170, 178, 190), (255, 110, 80)
MOTOR_COLOURS = {"front": (120, 200, 255), "back": (255, 205, 90)}
"""Overlay colours of the two motors, those of the propeller discs in ``heli3dof.xml``."""

Line = list[tuple[str, tuple[int, int, int]]]


def _mono_font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """A monospaced font (digits that do not jitter): matplotlib's DejaVu Sans Mono.

    Located without importing matplotlib; Pillow's default font if it is missing.
    """
    spec = importlib.util.find_spec("matplotlib")
    for root in (spec.submodule_search_locations or []) if spec else []:
        path = Path(root) / "mpl-data" / "fonts" / "ttf" / "DejaVuSansMono.ttf"
        if path.exists():
            return ImageFont.truetype(str(path), size)
    try:
        return ImageFont.load_default(size)
    except TypeError:  # Pillow < 10.1: fixed-size bitmap font
        return ImageFont.load_default()


def _degrees(rad: float) -> str:
    """An angle in degrees in a fixed width (7 characters)."""
    return f"{math.degrees(rad):+7.1f}" if math.isfinite(rad) else "    n/a"


def _volts(value: float) -> str:
    """``+7.2f`` without ``-0.00`` (a tiny negative value reads as a sign change)."""
    return f"{round(float(value), 2) + 0.0:+7.2f}"


class _Overlay:
    """Time, fault state, and per motor the controller's command and the applied input.

    The text of every frame is made where the trajectory is (:meth:`lines`); drawing
    (:meth:`draw`) happens where the frame is rendered. Each line is a list of
    ``(text, colour)`` pieces.
    """

    def __init__(self, width: int, height: int, u_max: float) -> None:
        self.u_max = u_max
        self.size = max(10, round(height / 30))
        self.width = width
        self.font: ImageFont.ImageFont | ImageFont.FreeTypeFont | None = None

    def lines(
        self,
        t: float,
        u_ctrl: np.ndarray,
        u: np.ndarray,
        v: np.ndarray,
        fa: np.ndarray,
        x: np.ndarray | None = None,
        r: np.ndarray | None = None,
        *,
        faulty: tuple[bool, ...] | None = None,
    ) -> list[Line]:
        """A small table: time and fault state, then per motor ``u_ctrl``, ``fa``, ``u``.

        ``command`` is the controller's output, ``fault`` the actuator fault
        ``fa = v - u0`` and ``applied`` the input the motor gets, ``sat(u0 + fa)``;
        ``SAT`` marks a clipped input. With the fault compensated the command moves
        against the fault and the applied input stays where it was.
        """
        if faulty is None:  # no scenario: read the recorded fault
            active = bool(np.any(np.isfinite(fa) & (fa != 0.0)))
        else:  # the rule of heli_mj.records.fault_state: the scenario's components
            active = any(faulty)
        out: list[Line] = [
            [
                (f"t = {t:6.2f} s   ", _WHITE),
                ("fault active" if active else "no fault", _ALERT if active else _DIM),
            ],
            [("       command   fault  applied", _DIM)],
        ]
        for i, (name, colour) in enumerate(MOTOR_COLOURS.items()):
            clipped = bool(
                np.isfinite(u[i])
                and (
                    abs(u[i]) >= self.u_max - 1e-9
                    or (np.isfinite(v[i]) and abs(v[i] - u[i]) > 1e-9)
                )
            )
            fault = fa[i] if np.isfinite(fa[i]) else 0.0
            out.append(
                [
                    (f"{name:<5}", colour),
                    (f"  {_volts(u_ctrl[i])}", _WHITE),
                    (f" {_volts(fault)}", _ALERT if fault != 0.0 else _DIM),
                    (f"  {_volts(u[i])} V", _WHITE),
                    ("  SAT" if clipped else "     ", _ALERT),
                ]
            )  # same width: no jumping box
        if x is not None and r is not None:  # a tracking run: each axis against its reference
            out.append([("        elev   pitch  travel", _DIM)])
            out.append(
                [
                    ("ref  ", _DIM),
                    (f"{_degrees(r[0])} {_degrees(r[1])} {_degrees(r[4])} deg", _WHITE),
                ]
            )
            out.append(
                [
                    ("now  ", _DIM),
                    (f"{_degrees(x[0])} {_degrees(x[1])} {_degrees(x[4])} deg", _WHITE),
                ]
            )
        return out

    def draw(self, rgb: np.ndarray, lines: list[Line]) -> None:
        """Darken a box fitted to ``lines`` at the top left of ``rgb`` and write them."""
        if not lines:
            return
        if self.font is None:
            self.font = _Glyphs(_mono_font(self.size), self.size + 5)
        glyphs, pad = self.font, 8
        texts = ["".join(text for text, _ in line) for line in lines]
        w = min(rgb.shape[1], max(len(text) for text in texts) * glyphs.advance + 2 * pad)
        h = min(rgb.shape[0], len(lines) * glyphs.height + 10)
        alpha = np.zeros((h, w), np.uint16)
        colour = np.empty((h, w, 3), np.int16)
        colour[:] = _WHITE
        for i, (text, line) in enumerate(zip(texts, lines, strict=True)):
            y0 = 5 + i * glyphs.height
            y1 = min(h, y0 + glyphs.height)
            mask = glyphs.line(text)[: y1 - y0, : w - pad]
            alpha[y0:y1, pad : pad + mask.shape[1]] = mask
            x = pad
            for piece, piece_colour in line:
                colour[y0:y1, x : x + len(piece) * glyphs.advance] = piece_colour
                x += len(piece) * glyphs.advance
        box = rgb[:h, :w]
        dark = (box.astype(np.int16) * 102) >> 8  # 40 % of the picture behind the text
        box[:] = dark + (((colour - dark) * alpha[..., None]) >> 8)


class _Glyphs:
    """A monospaced font as a cache of glyph cells: a line of text is a row of cells.

    FreeType renders each character once; a line then costs a numpy gather instead of
    a rasterisation (drawing three lines per frame with PIL was 1.4 ms of a 10 ms frame).
    """

    def __init__(self, font: ImageFont.ImageFont | ImageFont.FreeTypeFont, height: int) -> None:
        self.font, self.height = font, height
        self.advance = max(1, int(math.ceil(font.getlength("M"))))
        self.cells: dict[str, np.ndarray] = {}

    def cell(self, char: str) -> np.ndarray:
        cell = self.cells.get(char)
        if cell is None:
            image = Image.new("L", (self.advance, self.height))
            ImageDraw.Draw(image).text((0, 0), char, fill=255, font=self.font)
            # 0..256 so that ``x * alpha >> 8`` is exact at full coverage.
            cell = np.asarray(image, dtype=np.uint16) + (np.asarray(image) > 127)
            self.cells[char] = cell
        return cell

    def line(self, text: str) -> np.ndarray:
        """Coverage (0..256) of ``text``, ``(height, len(text) * advance)``."""
        if not text:
            return np.zeros((self.height, 0), np.uint16)
        return np.concatenate([self.cell(c) for c in text], axis=1)


# --------------------------------------------------------------------------- frames


@dataclass
class _Job:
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


class _Painter:
    """Draws frames of a :class:`_Job`: replay, render, sky, overlay.

    Frame ``k`` depends on ``k`` alone (no state carried between frames), so any
    process can draw any frame and get the same pixels.
    """

    def __init__(self, job: _Job) -> None:
        self.job = job
        self.data = mujoco.MjData(job.model)
        self.renderer = _renderer(job.model, job.height, job.width)
        _fast_scene(self.renderer)
        self.option = mujoco.MjvOption()
        self.backdrop = _Backdrop(job.width, job.height) if job.sky else None
        self.overlay = _Overlay(job.width, job.height, job.u_max) if job.lines else None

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


class _LocalFrames:
    """Frames rendered in this thread, finished (sky, overlay) in the encoder's thread.

    MuJoCo's render holds the GIL (a Python thread running beside it gets half its
    rate, as beside pure Python code), numpy and PIL mostly release it; so on two
    cores the calling thread renders and the encoder's thread does the rest. Frames
    go round a pool of buffers: :meth:`get` takes one, the encoder gives it back.
    """

    workers = 1

    def __init__(self, job: _Job, buffers: int = 6) -> None:
        self.painter = _Painter(job)
        self.free: queue.Queue[np.ndarray] = queue.Queue()
        for _ in range(buffers):
            self.free.put(np.empty((job.height, job.width, 3), np.uint8))

    def get(self, k: int) -> np.ndarray:
        out = self.free.get()
        self.painter.render(k, out)
        return out

    def finish(self, k: int, rgb: np.ndarray) -> None:
        self.painter.finish(k, rgb)

    def release(self, rgb: np.ndarray) -> None:
        self.free.put(rgb)

    def close(self) -> None:
        self.painter.close()


def _worker_main(
    job: _Job,
    index: int,
    count: int,
    shared: Any,
    conn: Connection,
    llvmpipe_threads: int,
    worker_init: Callable[[], None] | None = None,
) -> None:
    """A rendering process: draws frames ``index, index + count, ...`` into its slots.

    Flow control: it may fill ``_SLOTS`` slots before the parent has read any; each
    ``"free"`` from the parent returns one. ``"stop"``, a closed pipe or its last frame
    ends it (the slots are the parent's memory and stay readable).
    Ctrl-C goes to the whole process group; the parent decides (``stop_requested``):
    the CLI passes a ``worker_init`` that leaves SIGINT and SIGTERM to it.
    """
    die_with_parent()
    if worker_init is not None:
        worker_init()
    # Mesa's llvmpipe starts one raster thread per core in every context; with one
    # process per core that is oversubscription. Read when the first context is made.
    os.environ.setdefault("LP_NUM_THREADS", str(llvmpipe_threads))
    painter = None
    try:
        slots = np.frombuffer(shared, dtype=np.uint8).reshape(
            count, _SLOTS, job.height, job.width, 3
        )[index]
        painter = _Painter(job)
        credits = _SLOTS
        for j, k in enumerate(range(index, job.frames, count)):
            while credits == 0 or conn.poll():
                message = conn.recv()
                if message == "stop":
                    return
                credits += 1
            painter.paint(k, slots[j % _SLOTS])
            credits -= 1
            conn.send(("frame", k))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return
    except RenderError as exc:
        with contextlib.suppress(OSError):
            conn.send(("gl", str(exc)))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises
        with contextlib.suppress(OSError):
            conn.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
    finally:
        if painter is not None:
            painter.close()
        conn.close()


class _WorkerFrames:
    """Frames drawn by ``workers`` processes, handed out in frame order.

    Worker ``w`` draws frames ``w, w + workers, ...`` into its own ring of shared
    memory slots; :meth:`get` waits for frame ``k`` in its worker's slot, and
    :meth:`release` gives the slot back.
    """

    def __init__(
        self, job: _Job, workers: int, worker_init: Callable[[], None] | None = None
    ) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.workers = workers
        self.shared = ctx.RawArray(ctypes.c_uint8, workers * _SLOTS * job.height * job.width * 3)
        self.slots = np.frombuffer(self.shared, dtype=np.uint8).reshape(
            workers, _SLOTS, job.height, job.width, 3
        )
        cores = _cores()
        threads = cores // workers if cores // workers > 1 else 0
        self.conns: list[Connection] = []
        self.procs: list[multiprocessing.process.BaseProcess] = []
        try:
            with _main_not_rerun():
                for w in range(workers):
                    parent, child = ctx.Pipe()
                    proc = ctx.Process(
                        target=_worker_main,
                        name=f"heli-mj-render-{w}",
                        args=(job, w, workers, self.shared, child, threads, worker_init),
                        daemon=True,
                    )
                    proc.start()
                    child.close()
                    self.conns.append(parent)
                    self.procs.append(proc)
        except BaseException:
            self.close()
            raise

    def get(self, k: int) -> np.ndarray:
        w = k % self.workers
        conn, proc = self.conns[w], self.procs[w]
        while not conn.poll(0.2):
            if not proc.is_alive() and not conn.poll():
                raise RuntimeError(f"render worker {w} exited with code {proc.exitcode}")
        try:
            message = conn.recv()
        except EOFError:
            raise RuntimeError(f"render worker {w} exited with code {proc.exitcode}") from None
        if message[0] == "gl":
            raise RenderError(message[1])
        if message[0] == "error":
            raise RuntimeError(f"render worker {w}: {message[1]}\n{message[2]}")
        if message != ("frame", k):
            raise RuntimeError(f"render worker {w} sent {message!r}, expected frame {k}")
        return self.slots[w, (k // self.workers) % _SLOTS]

    def release(self, k: int) -> None:
        with contextlib.suppress(OSError):
            self.conns[k % self.workers].send("free")

    def close(self) -> None:
        for conn in self.conns:
            with contextlib.suppress(OSError):
                conn.send("stop")
        deadline = time.monotonic() + 5.0
        for proc in self.procs:
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join()
        for conn in self.conns:
            conn.close()
        self.conns, self.procs = [], []


@contextlib.contextmanager
def _main_not_rerun() -> Iterator[None]:
    """Start spawned workers without running the ``__main__`` module again in each.

    ``spawn`` re-imports the parent's main script (or ``-m`` module) in every child so
    that objects defined there can be unpickled. A render worker needs nothing of it
    (its target and job live in this module), and for the ``heli-mj`` script it would
    import the whole CLI, numba included: 0.7 s of CPU per worker. Hiding the main
    module's file and spec while the processes start leaves the child's
    ``__mp_main__`` empty.
    """
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    saved = {
        name: main.__dict__[name] for name in ("__file__", "__spec__") if name in main.__dict__
    }
    try:
        main.__dict__.pop("__file__", None)
        if "__spec__" in saved:
            main.__spec__ = None
        yield
    finally:
        main.__dict__.update(saved)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _auto_workers(frames: int) -> int:
    """Rendering processes for ``frames`` frames: one per core but the encoder's, up to 4,
    each with at least 90 frames; 1 (render in this process) on up to two cores.

    On two cores, rendering here and encoding in a thread keeps both busy; two render
    processes add their start-up and, on a shared machine, stall each other (20 s of
    video, measured: best 3.6 s with one, 4.4 s with two; medians alike at 5 s; on a
    machine loaded by other work 13 s and 22 s).
    """
    if multiprocessing.current_process().daemon:
        return 1  # a daemonic process may not start children
    cores = _cores()
    if cores <= 2:
        return 1
    return max(1, min(cores - 1, _MAX_WORKERS, frames // _MIN_FRAMES_PER_WORKER))


# --------------------------------------------------------------------------- H.264

# AVCC packets (4-byte lengths) -> Annex B with SPS/PPS before every IDR, then no SEI
# (x264 writes its version string as an SEI in front of the first frame).
_ANNEXB = "h264_mp4toannexb,filter_units=remove_types=6"


class _Encoder:
    """H.264 encoding and muxing into an mp4, and the ``on_frame`` calls, in a thread.

    The calling thread renders (or collects frames from the workers) and hands over
    ``av.VideoFrame`` copies; this thread converts them to ``yuv420p``, encodes
    (x264 runs its own threads as well), muxes and calls ``on_frame`` in frame order.

    libx264 runs with ``annexb=0``: its packets are AVCC (what the mp4 muxer stores),
    and the mp4's ``avcC`` holds SPS/PPS once. For ``on_frame`` a copy of each packet
    goes through FFmpeg's bitstream filters (:data:`_ANNEXB`), made after the first
    ``mux`` because ``h264_mp4toannexb`` reads SPS/PPS from the stream's ``avcC``,
    which exists once the mp4 header is written.
    """

    def __init__(
        self,
        path: Path,
        fps: float,
        width: int,
        height: int,
        *,
        crf: int,
        preset: str,
        t0: float,
        on_frame: FrameCallback | None,
        frame_format: str,
        jpeg_quality: int,
    ) -> None:
        self.rate = Fraction(fps).limit_denominator(1001)
        self.container = av.open(str(path), mode="w", format="mp4")
        self.stream = self.container.add_stream("libx264", rate=self.rate)
        self.stream.width, self.stream.height, self.stream.pix_fmt = width, height, "yuv420p"
        self.stream.options = {
            "crf": str(crf),
            "preset": preset,
            "x264-params": f"bframes=0:keyint={max(1, round(fps))}:annexb=0",
        }
        # Frame threads: encode() hands a frame over and returns, where slice threads
        # (PyAV's default) would encode it before returning. A fixed number of them,
        # not one per core: x264's output depends on it, and so the same run gives the
        # same bytes on any machine (two keep up with four render workers).
        self.stream.codec_context.thread_type = "FRAME"
        self.stream.codec_context.thread_count = 2
        self.t0, self.on_frame, self.frame_format = t0, on_frame, frame_format
        self.jpeg_quality = jpeg_quality
        self.h264 = on_frame is not None and frame_format == "h264"
        self.bsf: av.bitstream.BitStreamFilterContext | None = None
        self.queue: queue.Queue[tuple[float, av.VideoFrame] | None] = queue.Queue(maxsize=3)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="heli-mj-video", daemon=True)
        self.thread.start()

    def put(
        self,
        k: int,
        t: float,
        frame: av.VideoFrame | np.ndarray,
        finish: Callable[[np.ndarray], None] | None = None,
        done: Callable[[], None] | None = None,
    ) -> None:
        """Queue frame ``k`` (simulation time ``t``); re-raises an error of the thread.

        ``frame`` is an ``av.VideoFrame``, or an RGB array that this thread completes
        with ``finish(rgb)`` and copies; ``done()`` is called once it is no longer
        needed (also if the frame is dropped).
        """
        if self.error is not None:
            if done is not None:
                done()
            raise self.error
        self.queue.put((k, t, frame, finish, done))

    def finish(self) -> None:
        """Flush the encoder and the filters, close the file, re-raise a thread error."""
        self.queue.put(None)
        self.thread.join()
        if self.error is not None:
            raise self.error

    def abort(self) -> None:
        """Stop the thread without flushing and close the file (removed by the caller)."""
        if self.thread.is_alive():
            self.error = self.error or _Aborted()
            with contextlib.suppress(queue.Empty):
                while True:  # make room, then wake the thread up
                    item = self.queue.get_nowait()
                    if item is not None and item[4] is not None:
                        item[4]()
            self.queue.put(None)
            self.thread.join()
        with contextlib.suppress(Exception):
            self.container.close()

    def _run(self) -> None:
        ended = False  # the end marker was taken off the queue: drain no further
        try:
            while True:
                item = self.queue.get()
                if item is None:
                    ended = True
                    break
                k, t, frame, finish, done = item
                try:
                    if self.error is not None:
                        continue
                    if isinstance(frame, np.ndarray):
                        if finish is not None:
                            finish(frame)
                        frame = av.VideoFrame.from_ndarray(frame, format="rgb24")  # a copy
                finally:
                    if done is not None:
                        done()
                frame.pts = k
                frame.time_base = 1 / self.rate
                if self.on_frame is not None and self.frame_format == "jpeg":
                    buf = io.BytesIO()
                    frame.to_image().save(buf, format="JPEG", quality=self.jpeg_quality)
                    self.on_frame(t, buf.getvalue())
                self._mux(self.stream.encode(frame))
            if self.error is None:
                self._mux(self.stream.encode(None))
                if self.bsf is not None:
                    self._emit(self.bsf.filter(None))
                self.container.close()
        except BaseException as exc:  # noqa: BLE001 - handed to the calling thread
            self.error = exc
            # drain up to the end marker so the producer never blocks; a failure after it
            # (flushing the encoder, closing the file on a full disk) waits for no other
            while not ended and (item := self.queue.get()) is not None:
                if item[4] is not None:
                    item[4]()

    def _mux(self, packets: list[av.Packet]) -> None:
        for packet in packets:
            copy_ = None
            if self.h264:
                copy_ = av.Packet(bytes(packet))  # mux() takes the packet's data
                copy_.pts, copy_.dts = packet.pts, packet.dts
                copy_.time_base, copy_.is_keyframe = packet.time_base, packet.is_keyframe
            self.container.mux(packet)
            if copy_ is not None:
                if self.bsf is None:
                    self.bsf = av.bitstream.BitStreamFilterContext(_ANNEXB, self.stream)
                self._emit(self.bsf.filter(copy_))

    def _emit(self, units: list[av.Packet]) -> None:
        assert self.on_frame is not None
        for unit in units:
            self.on_frame(self.t0 + float(unit.pts * unit.time_base), bytes(unit))


class _Aborted(Exception):
    """The render stopped before the last frame; the encoder thread drops the rest."""


# --------------------------------------------------------------------------- render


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
    scenario: Any | None = None,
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
    _cheap_floor(model, floor_half_size)
    _qpos_addresses(model)  # the rig's joints, before the camera
    if isinstance(camera, str) and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        raise ValueError(f"model has no camera named {camera!r}")
    times, rows = _frame_rows(traj, fps)
    lines = None
    if overlay:
        text = _Overlay(width, height, u_max)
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
    job = _Job(
        model=model,
        width=width,
        height=height,
        camera=camera,
        qpos=_frame_qpos(model, traj, rows),
        lines=lines,
        u_max=u_max,
        sky=sky,
    )
    count = workers if workers is not None else _auto_workers(job.frames)
    count = min(count, job.frames)

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    frames: _LocalFrames | _WorkerFrames | None = None
    encoder = None
    done = 0
    try:
        frames = _LocalFrames(job) if count == 1 else _WorkerFrames(job, count, worker_init)
        encoder = _Encoder(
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
            if isinstance(frames, _LocalFrames):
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
