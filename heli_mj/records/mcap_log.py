"""MCAP run records that open in Foxglove.

One :class:`RunLogger` per run writes an `MCAP <https://mcap.dev>`_ file (compressed
chunks of about 1 MB, full summary and indexes) with these topics, all stamped with the
*simulation* time ``t`` in ns (``round(t * 1e9)``) as log and publish time:

===================  ==============================  =========  =========================
topic                schema                          encoding   rate
===================  ==============================  =========  =========================
``/heli/state``      ``heli_mj.State``               protobuf   every control period
``/heli/reference``  ``heli_mj.Reference``           protobuf   every control period
``/heli/command``    ``heli_mj.Command``             protobuf   every control period
``/ftc/estimate``    ``heli_mj.Estimate``            protobuf   every control period
``/fault``           ``heli_mj.Fault``               protobuf   every control period
``/controller``      ``heli_mj.Controller``          protobuf   every control period
``/tf``              ``foxglove.FrameTransforms``    protobuf   ``tf_rate_hz`` (100 Hz)
``/scene``           ``foxglove.SceneUpdate``        protobuf   1 Hz (the same entities)
``/camera``          ``foxglove.CompressedVideo``    protobuf   per video frame
                     or ``foxglove.CompressedImage``
``/log``             ``foxglove.Log``                protobuf   on :meth:`RunLogger.log`
===================  ==============================  =========  =========================

The scalar topics are flat protobuf messages of named ``double`` (and ``bool``) fields.
The first field is ``t`` (simulation time, s), so every field can be dragged into
Foxglove's Plot panel, e.g. ``/heli/state.elevation_deg``. Units are in the names
(``_rad``, ``_deg``, ``_rad_s``, ``_deg_s``). Inputs and faults are in V, forces in N.
Each channel's metadata also has the units, as ``{"units": "<JSON field -> unit>"}``
(Foxglove does not show channel metadata; ``read_summary`` and ``mcap info`` do). NaN,
e.g. an estimate not yet available, is kept and plots as a gap.

* ``/heli/state``: ``{elevation,pitch,travel}_{rad,deg}``,
  ``{elevation,pitch,travel}_rate_{rad,deg}_s`` (travel is 0 on plants without it) and
  the booleans ``stop_elevation``, ``stop_pitch`` (at a mechanical stop).
* ``/heli/reference``: the reference ``r``, with the same angle and rate fields as
  ``/heli/state``, so ``/heli/state.elevation_deg`` and ``/heli/reference.elevation_deg``
  plot together.
* ``/heli/command``: ``u_ctrl_*`` (the controller's output), ``u0_*`` (after the command
  path: DAC limit, slew, delay; equal to ``u_ctrl_*`` without one), ``ctrl_*`` (sent to
  the actuator, ``v = u0 + fa``), ``applied_*`` (``u = sat(v)``), ``force_*`` (rotor
  thrust: the MuJoCo actuator force, else ``K_f u``) and the booleans ``saturated_*``
  (``u != v``). ``*`` is ``front`` or ``back``.
* ``/ftc/estimate``: ``xhat_*`` and ``y_*`` (estimate and measurement, named like the
  state, rad and deg), ``fhat_front``, ``fhat_back``, ``s_1``, ``s_2``, ``eta_hat``.
* ``/fault``: ``fa_front``, ``fa_back`` (actuator fault), ``f0_front``, ``f0_back``
  (composite fault ``u - u0``).
* ``/controller``: the controller's declared signals (its ``signal_shapes``), one field
  per entry: ``name`` for a scalar, ``name_0``, ``name_1``, ... for a vector (and
  ``name_i_j`` for a matrix). The schema is built from the shapes when the logger opens
  (or at the first :meth:`RunLogger.write`, from the trajectory's ``signals``). A
  controller without signals has no ``/controller`` topic.

``/tf`` carries the chain ``world -> base -> travel -> arm -> heli`` (travel, elevation
and pitch joints) so the rig moves in the 3D panel (display frame ``world``). With a
MuJoCo model that has the video's camera ``track``, it also carries ``camera`` (parent
``travel``): the optical frame of the ``/camera`` images, whose ``frame_id`` is
``camera``. ``/tf`` is decimated to ``tf_rate_hz`` (default 100 Hz: every
``round(1 / (dt * tf_rate_hz))``-th control period, counted from row 0). ``/scene``
attaches box/cylinder/sphere primitives to those frames (``frame_locked``). It is sent
again once per simulated second so that seeking still shows them. The geometry comes
from the MuJoCo model when one is given (body poses and joint axes via
``mj_kinematics``, geoms of the visible groups 0-2). Otherwise it comes from
:data:`DEFAULT_GEOMETRY` with the arm length ``L_a`` of :mod:`heli_mj_controllers.params`.

A metadata record ``heli-mj`` (see :func:`default_metadata`) and attachments (model
XML, configuration, gains, scenario) are written when the logger opens, so even a file
whose run was interrupted carries them. :meth:`RunLogger.attach_layout` adds the
Foxglove layout of :mod:`heli_mj.records.foxglove_layout`. :meth:`RunLogger.log_events`
writes the run's events (:func:`heli_mj.records.events.run_events`) on ``/log``.

How messages are encoded and written (``write_path``)
------------------------------------------------------
The messages are real protobuf messages. Every schema is a ``FileDescriptorProto``
(:mod:`heli_mj.records.protobuf_rows`, or the ``foxglove_schemas_protobuf`` classes).
All four paths below write the same file, byte for byte (``tests/test_mcap_log.py``):

* ``"protobuf"``: each message is built with the protobuf library and written with
  ``mcap``'s public ``Writer.add_message``. This is the plain reference.
* ``"public"``: a whole block of rows is encoded at once with numpy (bytes proven equal
  to ``SerializeToString``), then ``Writer.add_message`` is called once per message.
* ``"chunk"``: the numpy-encoded block goes into the open chunk of the ``mcap`` writer
  in one step, through its private chunk builder (:mod:`heli_mj.records.mcap_blocks`).
* ``"auto"`` (the default): ``"chunk"`` where it is available, else ``"public"``.

``"chunk"`` is used only with the ``mcap`` versions it was tested with. Those are
pinned in ``pyproject.toml`` and listed in
:data:`heli_mj.records.mcap_blocks.TESTED_MCAP`; with any other version ``"auto"``
falls back to ``"public"``. It is the default because it is the only path cheap enough
for full-rate logging beside the compiled loop. A 20 s run at 1 kHz writes about
122,000 messages. Measured per message (CPU time, compression included, on a shared
2-core machine): 8-14 us for ``"protobuf"``, 6-9 us for ``"public"``, 0.6-1.3 us for
``"chunk"`` (0.6 without compression, about 0.8 with lz4, 0.9-1.3 with zstd). Alone it
gave 0.5-0.6 of bare ``mj_step`` in ``heli-mj bench``, short of the 0.70 target; with the
loop simulating the next block in a thread while a block is written
(:func:`heli_mj.loop.simulate.simulate`) the full-rate row reads 0.78 on a quiet 2-core
machine.
``python tools/mcap_speed.py`` measures all of it on the machine at hand.

Flushing: after each :meth:`RunLogger.write` the open chunk is finished and written
(``Writer.flush``). A process killed after that leaves every row written so far in
complete chunks, and :func:`read_summary` recovers them from a file that has no
summary. Chunks are compressed with ``compression``, ``"zstd"`` by default (the
smallest files: about 10 MB per 20 s run). Where logging time matters more than size,
``"lz4"`` takes about 40 % of zstd's compression time for files about 40 % larger, and
``"none"`` skips it (files about twice as large).
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import importlib.metadata
import json
import math
import platform
import re
import struct
import subprocess
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from google.protobuf import descriptor_pb2
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from heli_mj_controllers.params import NOMINAL

from .foxglove_layout import LAYOUT_FILE
from .mcap_blocks import BlockAppender
from .protobuf_rows import Field, FlatMessage, frame_transforms_message, frame_transforms_rows
from .trajectory import Trajectory

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "CAMERA",
    "CAMERA_FRAME",
    "DEFAULT_GEOMETRY",
    "FRAMES",
    "LAYOUT_ATTACHMENT",
    "SCALAR_FIELDS",
    "SCALAR_SPECS",
    "TOPICS",
    "WRITE_PATHS",
    "RigGeometry",
    "RunLogger",
    "controller_message",
    "default_metadata",
    "read_messages",
    "read_summary",
]

METADATA_NAME = "heli-mj"
CHUNK_SIZE = 1024 * 1024
LAYOUT_ATTACHMENT = LAYOUT_FILE
WRITE_PATHS = ("auto", "chunk", "public", "protobuf")
COMPRESSIONS = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}

TOPIC_STATE = "/heli/state"
TOPIC_REFERENCE = "/heli/reference"
TOPIC_COMMAND = "/heli/command"
TOPIC_ESTIMATE = "/ftc/estimate"
TOPIC_FAULT = "/fault"
TOPIC_CONTROLLER = "/controller"
TOPIC_TF = "/tf"
TOPIC_SCENE = "/scene"
TOPIC_CAMERA = "/camera"
TOPIC_LOG = "/log"
TOPICS = (
    TOPIC_STATE,
    TOPIC_REFERENCE,
    TOPIC_COMMAND,
    TOPIC_ESTIMATE,
    TOPIC_FAULT,
    TOPIC_CONTROLLER,
    TOPIC_TF,
    TOPIC_SCENE,
    TOPIC_CAMERA,
    TOPIC_LOG,
)

# (frame, parent frame) of the /tf chain; the joints that move them are travel,
# elevation and pitch.
FRAMES: tuple[tuple[str, str], ...] = (
    ("base", "world"),
    ("travel", "base"),
    ("arm", "travel"),
    ("heli", "arm"),
)
CAMERA = "track"
"""The MuJoCo camera the video is rendered from (it rides on the travel body)."""
CAMERA_FRAME = ("camera", "travel")
"""``(frame, parent)`` of the camera in ``/tf`` (only with a model that has :data:`CAMERA`)."""
# MuJoCo camera frame -> optical frame (x right, y down, z forward): half turn about x
_OPTICAL = np.array([0.0, 1.0, 0.0, 0.0])

_LOG_LEVELS = {
    "debug": Log.DEBUG,
    "info": Log.INFO,
    "warn": Log.WARNING,
    "warning": Log.WARNING,
    "error": Log.ERROR,
    "fatal": Log.FATAL,
    "critical": Log.FATAL,
}
_VIDEO_FORMATS = {"h264", "h265", "vp9", "av1"}
_IMAGE_FORMATS = {"jpeg", "png", "webp", "avif"}
# leading bytes of formats that are cheap to recognise (H.264/H.265: Annex B start code)
_MAGIC: dict[str, tuple[bytes, ...]] = {
    "jpeg": (b"\xff\xd8",),
    "png": (b"\x89PNG",),
    "webp": (b"RIFF",),
    "h264": (b"\x00\x00\x01", b"\x00\x00\x00\x01"),
    "h265": (b"\x00\x00\x01", b"\x00\x00\x00\x01"),
}
_MEDIA_TYPES = {
    ".xml": "application/xml",
    ".json": "application/json",
    ".yaml": "application/yaml",
    ".yml": "application/yaml",
    ".toml": "application/toml",
    ".txt": "text/plain",
    ".csv": "text/csv",
    ".npz": "application/octet-stream",
}


# --------------------------------------------------------------------------- metadata


def _package_version() -> str:
    """``heli_mj.__version__``, else the installed distribution's version."""
    version = getattr(importlib.import_module("heli_mj"), "__version__", None)
    if version:
        return str(version)
    try:
        return importlib.metadata.version("heli-mj")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _git_revision() -> str:
    """``git rev-parse HEAD`` of the checkout holding this package, else ``"unknown"``."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    rev = out.stdout.strip()
    if not re.fullmatch(r"[0-9a-f]{40}", rev):
        return "unknown"
    try:  # a run from a modified checkout says so
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        dirty = ""
    return rev + ("-dirty" if dirty else "")


def default_metadata(**extra: Any) -> dict[str, str]:
    """The ``heli-mj`` metadata record: versions, git revision and the run's own keys.

    Args:
        **extra: Run-specific entries such as ``seed``, ``plant``, ``case``, ``design``;
            values are converted with ``str`` (they override the defaults).

    Returns:
        String-to-string mapping with ``heli_mj_version``, ``mujoco_version``,
        ``numpy_version``, ``python_version``, ``git_revision`` (``"unknown"`` outside a
        git checkout), ``seed``, ``plant``, ``case``, ``design`` (``"unknown"`` unless
        given) and every key of ``extra``.
    """
    try:
        import mujoco

        mujoco_version = mujoco.__version__
    except ImportError:  # pragma: no cover - mujoco is a dependency
        mujoco_version = "unavailable"
    meta = {
        "heli_mj_version": _package_version(),
        "mujoco_version": mujoco_version,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "git_revision": _git_revision(),
        "seed": "unknown",
        "plant": "unknown",
        "case": "unknown",
        "design": "unknown",
    }
    meta.update({str(k): str(v) for k, v in extra.items()})
    return meta


# --------------------------------------------------------------------------- geometry


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions ``(..., 4)`` in ``(w, x, y, z)`` order."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(a.shape)
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def _left_matrix(q: np.ndarray) -> np.ndarray:
    """``L`` with ``q * p == L @ p`` for quaternions (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _right_matrix(q: np.ndarray) -> np.ndarray:
    """``R`` with ``p * q == R @ p`` for quaternions (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def _rot_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``(..., 3)`` by unit quaternions ``(..., 4)`` (w, x, y, z)."""
    vq = np.concatenate([np.zeros((*v.shape[:-1], 1)), v], axis=-1)
    return _quat_mul(_quat_mul(q, vq), _quat_conj(q))[..., 1:]


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions ``(n, 4)`` (w, x, y, z) rotating by ``angle`` (n,) about unit ``axis``."""
    half = 0.5 * np.asarray(angle, dtype=float)
    return np.column_stack([np.cos(half), np.outer(np.sin(half), axis)])


@dataclass(frozen=True)
class Primitive:
    """A shape fixed to one of the :data:`FRAMES` (for ``/scene``).

    Attributes:
        frame: Frame the shape is attached to.
        kind: ``"cube"``, ``"cylinder"`` (axis along local z) or ``"sphere"``.
        position: Centre in the frame, m.
        quat: Orientation in the frame, ``(w, x, y, z)``.
        size: Full extents along local x, y, z, m.
        rgba: Colour, components in [0, 1].
    """

    frame: str
    kind: str
    position: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class RigGeometry:
    """Default kinematics of the rig when no MuJoCo model is given.

    The travel axis is vertical through the top of a post of height ``post_height``;
    ``travel`` turns the ``travel`` frame about +z, ``elevation`` turns the ``arm``
    frame about -y (positive elevation raises the helicopter end, which lies along +x),
    and the ``heli`` frame sits at ``(arm_length, 0, 0)`` in ``arm`` and turns about +x
    by ``pitch`` (positive pitch raises the front motor, at +y, at ``motor_offset``).

    Attributes:
        post_height: Height of the travel/elevation pivot above the base, m.
        arm_length: Pivot to pitch axis, m (``L_a`` of Table 2).
        motor_offset: Pitch axis to each motor, m (``L_h`` of Table 2).
        counterweight_length: Pivot to the counterweight, m.
    """

    post_height: float = 0.45
    arm_length: float = NOMINAL.L_a
    motor_offset: float = NOMINAL.L_h
    counterweight_length: float = 0.45

    @property
    def frames(self) -> tuple[tuple[str, str], ...]:
        """``(frame, parent)`` of each transform (no camera: there is no model)."""
        return FRAMES

    def transforms(
        self, travel: np.ndarray, elevation: np.ndarray, pitch: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per-row ``(translation (n, 3), quaternion (n, 4) w-x-y-z)`` for each of :data:`FRAMES`."""
        n = len(travel)
        zero = np.zeros((n, 3))
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        post = np.tile([0.0, 0.0, self.post_height], (n, 1))
        arm = np.tile([self.arm_length, 0.0, 0.0], (n, 1))
        return [
            (zero, ident),
            (post, _axis_angle(np.array([0.0, 0.0, 1.0]), travel)),
            (zero.copy(), _axis_angle(np.array([0.0, -1.0, 0.0]), elevation)),
            (arm, _axis_angle(np.array([1.0, 0.0, 0.0]), pitch)),
        ]

    def primitives(self) -> list[Primitive]:
        """Post, arm, counterweight, helicopter body and the two rotors."""
        ident = (1.0, 0.0, 0.0, 0.0)
        grey, dark, blue = (0.6, 0.6, 0.6, 1.0), (0.25, 0.25, 0.25, 1.0), (0.2, 0.4, 0.8, 1.0)
        length = self.arm_length + self.counterweight_length
        centre = 0.5 * (self.arm_length - self.counterweight_length)
        rotor = (0.2, 0.2, 0.01)
        return [
            Primitive("base", "cube", (0.0, 0.0, 0.01), ident, (0.3, 0.3, 0.02), dark),
            Primitive(
                "base",
                "cylinder",
                (0.0, 0.0, 0.5 * self.post_height),
                ident,
                (0.04, 0.04, self.post_height),
                grey,
            ),
            Primitive("arm", "cube", (centre, 0.0, 0.0), ident, (length, 0.025, 0.025), grey),
            Primitive(
                "arm",
                "sphere",
                (-self.counterweight_length, 0.0, 0.0),
                ident,
                (0.1, 0.1, 0.1),
                dark,
            ),
            Primitive(
                "heli", "cube", (0.0, 0.0, 0.0), ident, (0.06, 2.0 * self.motor_offset, 0.04), blue
            ),
            Primitive(
                "heli",
                "cylinder",
                (0.0, self.motor_offset, 0.04),
                ident,
                rotor,
                (0.9, 0.3, 0.2, 0.8),
            ),
            Primitive(
                "heli",
                "cylinder",
                (0.0, -self.motor_offset, 0.04),
                ident,
                rotor,
                (0.3, 0.8, 0.3, 0.8),
            ),
        ]


DEFAULT_GEOMETRY = RigGeometry()


@dataclass(frozen=True)
class _Chain:
    """The pose of a frame body in its parent frame's body: ``pre * hinge(q) * post``.

    ``pre`` and ``post`` are constant ``(position, quaternion w-x-y-z)`` poses and
    ``hinge`` is ``(joint name, anchor in its body, axis, qpos0)`` or ``None``. A hinge
    turns its body by ``q - qpos0`` about the axis through the anchor, as MuJoCo's
    ``mj_kinematics`` does.
    """

    pre: tuple[np.ndarray, np.ndarray]
    hinge: tuple[str, np.ndarray, np.ndarray, float] | None
    post: tuple[np.ndarray, np.ndarray]

    @functools.cached_property
    def _constants(self) -> tuple[np.ndarray, ...]:
        (p0, q0), (p1, q1) = self.pre, self.post
        if self.hinge is None:
            return (p0 + _quat_rotate(q0, p1), _quat_mul(q0, q1))
        _, anchor, axis, _ = self.hinge
        return (
            np.cross(axis, anchor),
            np.cross(axis, np.cross(axis, anchor)),
            _rot_matrix(q0).T,
            _left_matrix(q0).T,
            _right_matrix(q1).T,
        )

    def evaluate(self, q: Mapping[str, np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(translation (n, 3), quaternion (n, 4))`` for the joint angles ``q``."""
        if self.hinge is None:
            p, r = self._constants
            return np.tile(p, (n, 1)), np.tile(r, (n, 1))
        name, _, axis, zero = self.hinge
        (p0, _), (p1, q1) = self.pre, self.post
        a1, a2, rot0, left0, right1 = self._constants
        half = 0.5 * (np.asarray(q[name], dtype=float) - zero)
        c, s = np.cos(half), np.sin(half)
        # hinge pose: rotation qh about the axis through the anchor
        qh = np.empty((n, 4))
        qh[:, 0] = c
        qh[:, 1:] = np.outer(s, axis)
        ph = np.outer(-2.0 * c * s, a1) - np.outer(2.0 * s * s, a2)  # anchor - R anchor
        pos = p0 + ph @ rot0
        quat = qh @ left0
        if np.any(p1 != 0.0):
            pos = pos + _quat_rotate(quat, np.broadcast_to(p1, (n, 3)))
        if np.any(q1 != np.array([1.0, 0.0, 0.0, 0.0])):
            quat = quat @ right1
        return pos, quat


class _ModelKinematics:
    """Frame transforms and primitives read from a MuJoCo model of the rig.

    The ``travel``, ``arm`` and ``heli`` frames are the bodies of the hinge joints
    named ``travel``, ``elevation`` and ``pitch``; ``base`` is the body named ``base``
    if there is one, else the parent of the outermost of those bodies. A missing
    ``travel`` joint makes ``travel`` coincide with ``base``. Poses are computed with
    ``mj_kinematics`` on a private ``MjData``, so nothing about a running simulation
    is touched.

    If the model has the video's camera (:data:`CAMERA`, ``"track"``), a frame
    ``camera`` with parent ``travel`` is added: the camera's pose as MuJoCo computes it
    for rendering (``mj_camlight``, which also applies a ``targetbody`` mode), turned
    into the optical frame that ``foxglove.CompressedVideo`` expects (+x right, +y down,
    +z along the view; MuJoCo's camera looks along -z with +y up, so a half turn about x).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        import mujoco

        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)

        def joint(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

        j_travel, j_elev, j_pitch = joint("travel"), joint("elevation"), joint("pitch")
        if j_elev < 0 or j_pitch < 0:
            raise ValueError("model has no 'elevation' and 'pitch' joints; cannot build /tf")
        self.qadr = {
            name: (int(model.jnt_qposadr[j]) if j >= 0 else -1)
            for name, j in (("travel", j_travel), ("elevation", j_elev), ("pitch", j_pitch))
        }
        arm = int(model.jnt_bodyid[j_elev])
        heli = int(model.jnt_bodyid[j_pitch])
        travel = int(model.jnt_bodyid[j_travel]) if j_travel >= 0 else -1
        base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
        if base < 0:
            base = int(model.body_parentid[travel if travel >= 0 else arm])
        if travel < 0:
            travel = base
        self.bodies = {"world": 0, "base": base, "travel": travel, "arm": arm, "heli": heli}
        self.camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)
        self.frames: tuple[tuple[str, str], ...] = (
            FRAMES + (CAMERA_FRAME,) if self.camera >= 0 else FRAMES
        )
        # Vectorised kinematics where the model allows it (see _chain); None: per row.
        chains = [self._chain(self.bodies[parent], self.bodies[child]) for child, parent in FRAMES]
        self._chains: list[_Chain] | None = None if any(c is None for c in chains) else chains  # type: ignore[assignment]
        self._camera_pose = self._constant_camera() if self.camera >= 0 else None

    def _chain(self, top: int, bottom: int) -> _Chain | None:
        """The pose of body ``bottom`` in body ``top`` as fixed part, hinge, fixed part.

        ``None`` where that form does not fit: ``top`` is not an ancestor, a body on the
        way has a joint other than one hinge, or more than one of the named joints lies
        on the way. A hinge that is not one of the named joints stays at ``qpos0`` (as
        in :meth:`_poses`), so it does not move.
        """
        mj, m = self._mj, self.model
        named = {adr: name for name, adr in self.qadr.items() if adr >= 0}
        steps: list[
            tuple[np.ndarray, np.ndarray, tuple[str, np.ndarray, np.ndarray, float] | None]
        ] = []
        b = bottom
        while b != top:
            if b == 0:
                return None
            hinge = None
            count = int(m.body_jntnum[b])
            if count > 1:
                return None
            if count == 1:
                j = int(m.body_jntadr[b])
                if int(m.jnt_type[j]) != int(mj.mjtJoint.mjJNT_HINGE):
                    return None
                adr = int(m.jnt_qposadr[j])
                if adr in named:
                    hinge = (
                        named[adr],
                        np.array(m.jnt_pos[j]),
                        np.array(m.jnt_axis[j]),
                        float(m.qpos0[adr]),
                    )
            steps.append((np.array(m.body_pos[b]), np.array(m.body_quat[b]), hinge))
            b = int(m.body_parentid[b])
        steps.reverse()
        if sum(h is not None for _, _, h in steps) > 1:
            return None
        # fold the fixed steps around the hinge into two constant poses
        pre = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        post = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        hinge = None
        for pos, quat, h in steps:
            target = pre if hinge is None else post
            p, q = target
            p = p + _quat_rotate(q, pos)
            q = _quat_mul(q, quat)
            if hinge is None:
                pre = (p, q)
            else:
                post = (p, q)
            if h is not None:
                hinge = h
        return _Chain(pre, hinge, post)

    def _constant_camera(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The camera's pose in the travel frame if it does not depend on the joints.

        A fixed camera on the travel body is constant, and so is the rig's ``track``
        camera, which targets a point fixed on the travel body. Checked numerically at a
        few joint angles against MuJoCo's own camera pose (``mj_camlight``).
        """
        rng = np.random.default_rng(0)
        samples = rng.uniform(-1.0, 1.0, size=(6, 3))
        samples[0] = 0.0
        pos, quat = self._camera_per_row(*samples.T)
        quat = quat * np.sign(quat[:, :1] + (quat[:, :1] == 0))  # q and -q are one rotation
        if np.ptp(pos, axis=0).max() > 1e-9 or np.ptp(quat, axis=0).max() > 1e-9:
            return None
        return pos[0], quat[0]

    def _poses(self, qpos_rows: list[dict[str, float]]) -> np.ndarray:
        """World poses ``(rows, 6, 7)`` (pos, quat w-x-y-z) of the frame bodies and the
        camera (NaN without one)."""
        mj, m, d = self._mj, self.model, self.data
        ids = [self.bodies[name] for name in ("world", "base", "travel", "arm", "heli")]
        out = np.full((len(qpos_rows), len(ids) + 1, 7), np.nan)
        quat = np.empty(4)
        for i, q in enumerate(qpos_rows):
            d.qpos[:] = m.qpos0
            for name, value in q.items():
                if self.qadr[name] >= 0:
                    d.qpos[self.qadr[name]] = value
            mj.mj_kinematics(m, d)
            out[i, :-1, :3] = d.xpos[ids]
            out[i, :-1, 3:] = d.xquat[ids]
            if self.camera >= 0:
                mj.mj_comPos(m, d)  # subtree centres, for the tracking camera modes
                mj.mj_camlight(m, d)
                mj.mju_mat2Quat(quat, d.cam_xmat[self.camera])
                out[i, -1, :3] = d.cam_xpos[self.camera]
                out[i, -1, 3:] = quat
        return out

    def _camera_per_row(
        self, travel: np.ndarray, elevation: np.ndarray, pitch: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The camera's optical-frame pose in ``travel`` per row, from MuJoCo itself."""
        poses = self.transforms_per_row(travel, elevation, pitch)
        return poses[self.frames.index(CAMERA_FRAME)]

    def transforms(
        self, travel: np.ndarray, elevation: np.ndarray, pitch: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per-row ``(translation, quaternion)`` of each of :attr:`frames` in its parent.

        Vectorised over the rows where the model allows it, else with
        :meth:`transforms_per_row`; the two agree to rounding (tests/test_mcap_log.py).
        """
        if self._chains is None:
            return self.transforms_per_row(travel, elevation, pitch)
        n = len(travel)
        q = {"travel": travel, "elevation": elevation, "pitch": pitch}
        out = [chain.evaluate(q, n) for chain in self._chains]
        if self.camera >= 0:
            if self._camera_pose is not None:
                pos, quat = self._camera_pose
                out.append((np.tile(pos, (n, 1)), np.tile(quat, (n, 1))))
            else:
                out.append(self._camera_per_row(travel, elevation, pitch))
        return out

    def transforms_per_row(
        self, travel: np.ndarray, elevation: np.ndarray, pitch: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """:meth:`transforms` with ``mj_kinematics`` for every row (any model)."""
        rows = [
            {"travel": a, "elevation": b, "pitch": c}
            for a, b, c in zip(
                np.asarray(travel).tolist(),
                np.asarray(elevation).tolist(),
                np.asarray(pitch).tolist(),
                strict=True,
            )
        ]
        poses = self._poses(rows)
        index = {"world": 0, "base": 1, "travel": 2, "arm": 3, "heli": 4, "camera": 5}
        out = []
        for child, parent in self.frames:
            pp, pq = poses[:, index[parent], :3], poses[:, index[parent], 3:]
            cp, cq = poses[:, index[child], :3], poses[:, index[child], 3:]
            if child == "camera":
                cq = _quat_mul(cq, _OPTICAL)
            inv = _quat_conj(pq)
            out.append((_quat_rotate(inv, cp - pp), _quat_mul(inv, cq)))
        return out

    def primitives(self) -> list[Primitive]:
        """Visible geoms (groups 0-2, not planes/heightfields) as primitives of the frames."""
        mj, m, d = self._mj, self.model, self.data
        d.qpos[:] = m.qpos0
        mj.mj_kinematics(m, d)
        frame_of_body = {b: f for f, b in self.bodies.items() if f != "world"}
        out: list[Primitive] = []
        for g in range(m.ngeom):
            if int(m.geom_group[g]) > 2:
                continue
            body = int(m.geom_bodyid[g])
            while body not in frame_of_body and body != 0:
                body = int(m.body_parentid[body])
            if body == 0:
                continue  # world geoms (floor, lights' targets) are not part of the rig
            gtype = int(m.geom_type[g])
            size = np.asarray(m.geom_size[g], dtype=float)
            gpos, gquat = np.asarray(d.geom_xpos[g]), np.empty(4)
            mj.mju_mat2Quat(gquat, d.geom_xmat[g])
            if gtype == mj.mjtGeom.mjGEOM_BOX:
                kind, extent = "cube", 2.0 * size
            elif gtype == mj.mjtGeom.mjGEOM_SPHERE:
                kind, extent = "sphere", np.full(3, 2.0 * size[0])
            elif gtype == mj.mjtGeom.mjGEOM_ELLIPSOID:
                kind, extent = "sphere", 2.0 * size
            elif gtype in (mj.mjtGeom.mjGEOM_CYLINDER, mj.mjtGeom.mjGEOM_CAPSULE):
                length = 2.0 * size[1] + (
                    2.0 * size[0] if gtype == mj.mjtGeom.mjGEOM_CAPSULE else 0.0
                )
                kind, extent = "cylinder", np.array([2.0 * size[0], 2.0 * size[0], length])
            elif gtype == mj.mjtGeom.mjGEOM_MESH:
                aabb = np.asarray(m.geom_aabb[g], dtype=float)  # centre (3), half sizes (3)
                gpos = gpos + d.geom_xmat[g].reshape(3, 3) @ aabb[:3]
                kind, extent = "cube", 2.0 * aabb[3:]
            else:
                continue
            rgba = m.geom_rgba[g]
            mat = int(m.geom_matid[g])
            if mat >= 0:
                rgba = m.mat_rgba[mat]
            if rgba[3] <= 0.0:
                continue
            frame = frame_of_body[body]
            fpos, fquat = d.xpos[self.bodies[frame]], d.xquat[self.bodies[frame]]
            inv = _quat_conj(np.asarray(fquat))
            pos = _quat_rotate(inv, gpos - fpos)
            quat = _quat_mul(inv, gquat)
            out.append(
                Primitive(
                    frame,
                    kind,
                    tuple(map(float, pos)),
                    tuple(map(float, quat)),
                    tuple(map(float, extent)),
                    tuple(map(float, rgba)),
                )
            )
        return out


# --------------------------------------------------------------------------- scalar topics

_UNIT_SUFFIX = (
    ("_rate_rad_s", "rad/s"),
    ("_rate_deg_s", "deg/s"),
    ("_rad", "rad"),
    ("_deg", "deg"),
)


def _angle_field(name: str) -> Field:
    unit = next((u for suffix, u in _UNIT_SUFFIX if name.endswith(suffix)), "")
    return Field(name, unit=unit)


def _joint_fields(prefix: str) -> tuple[str, ...]:
    """Field names matching :func:`_joint_columns`."""
    out = []
    for unit in ("rad", "deg"):
        out += [f"{prefix}elevation_{unit}", f"{prefix}pitch_{unit}"]
        out += [f"{prefix}elevation_rate_{unit}_s", f"{prefix}pitch_rate_{unit}_s"]
    return tuple(out)


_T = Field("t", unit="s")
_STATE_ANGLES = (
    "elevation_rad",
    "pitch_rad",
    "travel_rad",
    "elevation_rate_rad_s",
    "pitch_rate_rad_s",
    "travel_rate_rad_s",
    "elevation_deg",
    "pitch_deg",
    "travel_deg",
    "elevation_rate_deg_s",
    "pitch_rate_deg_s",
    "travel_rate_deg_s",
)
_SIDES = ("front", "back")

_STATE = FlatMessage(
    "heli_mj.State",
    (
        _T,
        *map(_angle_field, _STATE_ANGLES),
        Field("stop_elevation", "bool"),
        Field("stop_pitch", "bool"),
    ),
)
_REFERENCE = FlatMessage("heli_mj.Reference", (_T, *map(_angle_field, _STATE_ANGLES)))
_COMMAND = FlatMessage(
    "heli_mj.Command",
    (
        _T,
        *(
            Field(f"{kind}_{side}", unit="V")
            for kind in ("u_ctrl", "u0", "ctrl", "applied")
            for side in _SIDES
        ),
        *(Field(f"force_{side}", unit="N") for side in _SIDES),
        *(Field(f"saturated_{side}", "bool") for side in _SIDES),
    ),
)
_ESTIMATE = FlatMessage(
    "heli_mj.Estimate",
    (
        _T,
        *map(_angle_field, _joint_fields("xhat_") + _joint_fields("y_")),
        Field("fhat_front", unit="V"),
        Field("fhat_back", unit="V"),
        Field("s_1"),
        Field("s_2"),
        Field("eta_hat"),
    ),
)
_FAULT = FlatMessage(
    "heli_mj.Fault",
    (_T, *(Field(f"{kind}_{side}", unit="V") for kind in ("fa", "f0") for side in _SIDES)),
)

_FIXED_TOPICS: tuple[tuple[str, FlatMessage], ...] = (
    (TOPIC_STATE, _STATE),
    (TOPIC_REFERENCE, _REFERENCE),
    (TOPIC_COMMAND, _COMMAND),
    (TOPIC_ESTIMATE, _ESTIMATE),
    (TOPIC_FAULT, _FAULT),
)

# topic -> its message (and field names, in field-number order; ``t`` is field 1);
# /controller depends on the controller (:func:`controller_message`)
SCALAR_SPECS: dict[str, FlatMessage] = dict(_FIXED_TOPICS)
SCALAR_FIELDS: dict[str, tuple[str, ...]] = {topic: spec.names for topic, spec in _FIXED_TOPICS}

# units of the built-in designs' signals (heli_mj_controllers.designs.SIGNAL_SHAPES), used
# only where a controller declares a signal of that name and shape
_SIGNAL_UNITS: dict[str, tuple[tuple[int, ...], tuple[str, ...]]] = {
    "xhat": ((4,), ("rad", "rad", "rad/s", "rad/s")),
    "fhat": ((2,), ("V", "V")),
}


def controller_message(signal_shapes: Mapping[str, tuple[int, ...]]) -> FlatMessage | None:
    """The ``/controller`` message for a controller's declared signals (``None`` if none).

    A scalar signal ``name`` gives the field ``name``, a vector ``name_0, name_1, ...``,
    a matrix ``name_i_j`` (row-major), in declaration order after ``t``.

    Raises:
        ValueError: For a name that is not an identifier or two signals that flatten
            to the same field name (or to ``t``).
    """
    fields = [_T]
    for name, shape in signal_shapes.items():
        shape = tuple(int(s) for s in shape)
        known = _SIGNAL_UNITS.get(name)
        units = known[1] if known is not None and known[0] == shape else None
        if not shape:
            fields.append(Field(name, unit=""))
            continue
        for k, index in enumerate(np.ndindex(*shape)):
            fields.append(
                Field(name + "".join(f"_{i}" for i in index), unit=units[k] if units else "")
            )
    if len(fields) == 1:
        return None
    return FlatMessage("heli_mj.Controller", tuple(fields))


def _joint_columns(x: np.ndarray) -> np.ndarray:
    """[angles rad, rates rad/s, angles deg, rates deg/s] from rows of [e, p, e', p']."""
    x = np.asarray(x, dtype=float)[:, :4]
    return np.column_stack([x, np.rad2deg(x)])


def _angle_columns(x: np.ndarray) -> np.ndarray:
    """The :data:`_STATE_ANGLES` columns from rows of ``[e, p, e', p', lambda, lambda']``."""
    x = np.asarray(x, dtype=float)
    angles = x[:, [0, 1, 4, 2, 3, 5]]
    return np.column_stack([angles, np.rad2deg(angles)])


def _channel_metadata(units: Mapping[str, str]) -> dict[str, str]:
    return {"units": json.dumps(dict(units))} if units else {}


# --------------------------------------------------------------------------- logger


def _ns(t: float) -> int:
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"timestamps must be finite and >= 0 s, got {t!r}")
    return int(round(t * 1e9))


def _stamp(msg: Any, ns: int) -> None:
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(ns, 1_000_000_000)


def _file_descriptor_set(cls: Any) -> bytes:
    """``FileDescriptorSet`` of a generated message class and every file it imports."""
    files: dict[str, descriptor_pb2.FileDescriptorProto] = {}

    def add(fd: Any) -> None:
        if fd.name in files:
            return
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        files[fd.name] = proto

    add(cls.DESCRIPTOR.file)
    return descriptor_pb2.FileDescriptorSet(file=list(files.values())).SerializeToString()


class RunLogger:
    """Writes one run to an MCAP file that Foxglove can open (see the module docstring).

    Use it as a context manager, or call :meth:`close`; both leave a valid, indexed file
    also when the run raised. Typical sequence::

        with RunLogger(path, metadata=default_metadata(seed=1, plant="mujoco", case="c1",
                                                        design="paper"),
                       attachments={"heli3dof.xml": xml, "config.json": cfg},
                       model=model, signal_shapes=controller.signal_shapes) as log:
            log.log(0.0, "info", "run started")
            ...                                   # during the run, every ~1000 rows:
            log.write(traj, written, k)           # rows [written, k)
            ...
            log.write(traj, written, traj.n)      # the rest, once at the end
            log.log_events(run_events(traj, scenario, u_max))
            log.attach_layout(run_layout(signals=controller.signal_shapes))
            render_video(model, traj, mp4, on_frame=log.write_camera_h264)  # optional

    Args:
        path: Output file (``.mcap``); parent folders are created.
        metadata: The ``heli-mj`` metadata record (see :func:`default_metadata`).
        attachments: Name -> content (``str`` is UTF-8 encoded); the media type follows
            the name's suffix (``.xml``, ``.json``, ``.toml``, ...).
        model: MuJoCo model of the rig for ``/tf`` and ``/scene`` geometry (and the
            ``camera`` frame); ``None`` uses :data:`DEFAULT_GEOMETRY`.
        k_f: Thrust constant (N/V) for ``force_*`` when the trajectory has no
            ``actuator_force``; default ``metadata["K_f"]`` if present, else
            :data:`heli_mj_controllers.params.NOMINAL` ``.K_f``.
        tf_rate_hz: Rate of ``/tf`` messages; ``None`` or ``0`` sends every row.
        scene: Whether to send ``/scene`` primitives.
        chunk_size: MCAP chunk size in bytes.
        signal_shapes: The controller's declared signals (``name -> shape``) for
            ``/controller``; ``None`` takes them from the first written trajectory's
            ``signals``.
        compression: Chunk compression, ``"zstd"``, ``"lz4"`` or ``"none"``.
        write_path: How messages are encoded and written (module docstring):
            ``"auto"``, ``"chunk"``, ``"public"`` or ``"protobuf"``. All write the same
            bytes.
        writer: Instead of a file at ``path``, any object with the methods of
            ``mcap.writer.Writer`` that a run uses (``start``, ``register_schema``,
            ``register_channel``, ``add_message``, ``add_metadata``, ``add_attachment``,
            ``flush``, ``finish``): the live view (:mod:`heli_mj.records.live`) serves the
            same topics and schemas this way. Messages go one by one (``"protobuf"``).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        metadata: Mapping[str, str] | None = None,
        attachments: Mapping[str, bytes | str] | None = None,
        model: mujoco.MjModel | None = None,
        k_f: float | None = None,
        tf_rate_hz: float | None = 100.0,
        scene: bool = True,
        chunk_size: int = CHUNK_SIZE,
        signal_shapes: Mapping[str, tuple[int, ...]] | None = None,
        compression: str = "zstd",
        write_path: str = "auto",
        writer: Any = None,
    ) -> None:
        if write_path not in WRITE_PATHS:
            raise ValueError(
                f"write_path must be one of {', '.join(WRITE_PATHS)}, got {write_path!r}"
            )
        if compression not in COMPRESSIONS:
            raise ValueError(
                f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}"
            )
        self.path = Path(path)
        metadata = {str(k): str(v) for k, v in (metadata or {}).items()}
        if k_f is None:
            k_f = float(metadata.get("K_f", NOMINAL.K_f))
        self.k_f = float(k_f)
        self.tf_rate_hz = tf_rate_hz
        self._kin: RigGeometry | _ModelKinematics = (
            _ModelKinematics(model) if model is not None else DEFAULT_GEOMETRY
        )
        self._scene = SceneUpdate(entities=self._entities()) if scene else None
        self._rows_written = 0
        self._closed = False
        self._camera_kind: str | None = None
        self._seq: dict[str, int] = {}

        self._file: IO[bytes] | None = None
        if writer is not None:
            self._writer = writer
            write_path = "protobuf"
            self._writer.start(profile="", library=f"heli-mj/{_package_version()}")
            self._blocks = None
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
            try:
                self._writer = Writer(
                    self._file, chunk_size=chunk_size, compression=COMPRESSIONS[compression]
                )
                self._writer.start(profile="", library=f"heli-mj/{_package_version()}")
                self._blocks = BlockAppender(
                    self._writer, "public" if write_path == "protobuf" else write_path
                )
            except BaseException:
                self._file.close()
                raise
        self.write_path = (
            "protobuf" if write_path == "protobuf" or self._blocks is None else self._blocks.path
        )
        self._channels: dict[str, int] = {}
        self._scalar: list[tuple[str, FlatMessage]] = []
        for topic, spec in _FIXED_TOPICS:
            self._register_flat(topic, spec)
        self._signals: dict[str, tuple[int, ...]] | None = None
        if signal_shapes is not None:
            self._set_signals(signal_shapes)
        self._register_proto(TOPIC_TF, FrameTransforms, {"translation": "m"})
        if self._scene is not None:
            self._register_proto(TOPIC_SCENE, SceneUpdate, {"pose.position": "m", "size": "m"})
        self._register_proto(TOPIC_LOG, Log)
        self._writer.add_metadata(METADATA_NAME, metadata)
        for name, content in (attachments or {}).items():
            self.attach(name, content)

    # -- setup helpers

    def _register_flat(self, topic: str, spec: FlatMessage) -> None:
        sid = self._writer.register_schema(
            spec.full_name, SchemaEncoding.Protobuf, spec.descriptor_set()
        )
        self._channels[topic] = self._writer.register_channel(
            topic, MessageEncoding.Protobuf, sid, metadata=_channel_metadata(spec.units)
        )
        self._scalar.append((topic, spec))

    def _set_signals(self, shapes: Mapping[str, tuple[int, ...]]) -> None:
        self._signals = {str(k): tuple(int(s) for s in v) for k, v in shapes.items()}
        spec = controller_message(self._signals)
        if spec is not None:
            self._register_flat(TOPIC_CONTROLLER, spec)

    def _register_proto(self, topic: str, cls: Any, units: Mapping[str, str] | None = None) -> None:
        sid = self._writer.register_schema(
            cls.DESCRIPTOR.full_name, SchemaEncoding.Protobuf, _file_descriptor_set(cls)
        )
        self._channels[topic] = self._writer.register_channel(
            topic, MessageEncoding.Protobuf, sid, metadata=_channel_metadata(units or {})
        )

    def _entities(self) -> list[SceneEntity]:
        by_frame: dict[str, SceneEntity] = {}
        for p in self._kin.primitives():
            ent = by_frame.get(p.frame)
            if ent is None:
                ent = by_frame[p.frame] = SceneEntity(
                    frame_id=p.frame, id=f"rig/{p.frame}", frame_locked=True
                )
            w, x, y, z = p.quat
            pose = Pose()
            pose.position.x, pose.position.y, pose.position.z = p.position
            pose.orientation.x, pose.orientation.y, pose.orientation.z = x, y, z
            pose.orientation.w = w
            color = Color(r=p.rgba[0], g=p.rgba[1], b=p.rgba[2], a=p.rgba[3])
            cls = {"cube": CubePrimitive, "cylinder": CylinderPrimitive, "sphere": SpherePrimitive}[
                p.kind
            ]
            prim = cls(pose=pose, color=color)
            prim.size.x, prim.size.y, prim.size.z = p.size
            if p.kind == "cylinder":
                prim.bottom_scale = prim.top_scale = 1.0
            getattr(
                ent, {"cube": "cubes", "cylinder": "cylinders", "sphere": "spheres"}[p.kind]
            ).append(prim)
        return [by_frame[f] for f, _ in FRAMES if f in by_frame]

    def _next_seq(self, topic: str, n: int) -> int:
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + n
        return seq

    def _add(self, topic: str, ns: int, data: bytes) -> None:
        seq = self._next_seq(topic, 1)
        self._writer.add_message(
            self._channels[topic],
            log_time=ns,
            data=data,
            publish_time=ns,
            sequence=seq & 0xFFFFFFFF,
        )

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"RunLogger for {self.path.name} is closed")

    # -- public API

    @property
    def rows_written(self) -> int:
        """Rows of the trajectory written so far (the next :meth:`write` starts here)."""
        return self._rows_written

    @property
    def frames(self) -> tuple[tuple[str, str], ...]:
        """``(frame, parent)`` of every transform on ``/tf``."""
        return self._kin.frames

    def attach(self, name: str, content: bytes | str, media_type: str | None = None) -> None:
        """Add an attachment (e.g. a summary written at the end of the run).

        Args:
            name: Attachment name, e.g. ``"heli3dof.xml"``.
            content: Bytes, or text encoded as UTF-8.
            media_type: MIME type; default from the name's suffix.
        """
        self._check_open()
        data = content.encode() if isinstance(content, str) else bytes(content)
        if media_type is None:
            media_type = _MEDIA_TYPES.get(
                Path(name).suffix.lower(),
                "text/plain" if isinstance(content, str) else "application/octet-stream",
            )
        # create/log time 0: attachments are not tied to the simulation clock, and a
        # fixed value keeps files reproducible.
        self._writer.add_attachment(
            create_time=0, log_time=0, name=name, media_type=media_type, data=data
        )

    def attach_layout(self, layout: Mapping[str, Any]) -> None:
        """Attach a Foxglove layout as :data:`LAYOUT_ATTACHMENT` (``application/json``).

        Foxglove does not load a layout from an MCAP file by itself (nothing documented
        does). The attachment keeps the file self-describing: save it from the app's
        attachment list, or use the copy written beside the run, with "Import from
        file...".
        """
        self.attach(LAYOUT_ATTACHMENT, json.dumps(layout, indent=2) + "\n", "application/json")

    def write(self, traj: Trajectory, start: int, stop: int) -> int:
        """Write rows ``[start, stop)`` of ``traj`` on every per-row topic.

        Rows already written are skipped, so calling ``write(traj, 0, k)`` with a
        growing ``k`` is safe. Afterwards the open chunk is finished and flushed to the
        file, so a process that dies later leaves these rows readable
        (:func:`read_summary` recovers them).

        Args:
            traj: The run's trajectory (filled at least up to ``stop``).
            start: First row.
            stop: One past the last row.

        Returns:
            The number of rows written by this call.
        """
        self._check_open()
        if not 0 <= start <= stop <= traj.n:
            raise ValueError(f"rows [{start}, {stop}) are outside the trajectory (n={traj.n})")
        start = max(start, self._rows_written)
        if start >= stop:
            return 0
        sl = slice(start, stop)
        t = np.asarray(traj.t[sl], dtype=float)
        if not np.isfinite(t).all() or (t < 0).any():
            raise ValueError("trajectory times must be finite and >= 0")
        if self._signals is None:
            self._set_signals({k: np.shape(v)[1:] for k, v in traj.signals.items()})
        ns = np.rint(t * 1e9).astype(np.int64)
        columns = self._columns(traj, sl, t)
        for topic, spec in self._scalar:
            doubles, bools = columns[topic]
            self._write_flat(topic, spec, ns, doubles, bools)
        self._write_tf(traj, start, stop, ns)
        self._rows_written = stop
        self.flush()
        return stop - start

    def _write_flat(
        self,
        topic: str,
        spec: FlatMessage,
        ns: np.ndarray,
        doubles: np.ndarray,
        bools: np.ndarray | None,
    ) -> None:
        n = len(ns)
        seq0 = self._next_seq(topic, n)
        cid = self._channels[topic]
        if self.write_path == "protobuf":
            for i, (stamp, data) in enumerate(
                zip(ns.tolist(), spec.reference(doubles, bools), strict=True)
            ):
                self._writer.add_message(
                    cid,
                    log_time=stamp,
                    data=data,
                    publish_time=stamp,
                    sequence=(seq0 + i) & 0xFFFFFFFF,
                )
            return
        block = self._blocks.new_block(n, spec.size)
        spec.encode_into(block[:, self._blocks.header :], doubles, bools)
        self._blocks.add_fixed(cid, seq0, ns, block)

    def _columns(
        self, traj: Trajectory, sl: slice, t: np.ndarray
    ) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
        """Per topic the ``(doubles, bools)`` columns of rows ``sl``, in field order."""
        n = len(t)
        x = np.asarray(traj.x[sl], dtype=float)
        u_ctrl = np.asarray(traj.u_ctrl[sl], dtype=float)
        u0 = np.asarray(traj.u0[sl], dtype=float)
        v = np.asarray(traj.v[sl], dtype=float)
        u = np.asarray(traj.u[sl], dtype=float)
        force = traj.extra.get("actuator_force")
        force = (
            np.asarray(force[sl], dtype=float).reshape(n, 2) if force is not None else self.k_f * u
        )
        with np.errstate(invalid="ignore"):
            saturated = np.abs(v - u) > 1e-12

        def signal(name: str, shape: tuple[int, ...]) -> np.ndarray:
            value = traj.signals.get(name)
            size = int(np.prod(shape)) if shape else 1
            if value is None:
                return np.full((n, size), np.nan)
            return np.asarray(value[sl], dtype=float).reshape(n, size)

        out: dict[str, tuple[np.ndarray, np.ndarray | None]] = {
            TOPIC_STATE: (
                np.column_stack([t, _angle_columns(x)]),
                np.asarray(traj.contact[sl], dtype=bool).reshape(n, 2),
            ),
            TOPIC_REFERENCE: (np.column_stack([t, _angle_columns(traj.r[sl])]), None),
            TOPIC_COMMAND: (np.column_stack([t, u_ctrl, u0, v, u, force]), saturated),
            TOPIC_ESTIMATE: (
                np.column_stack(
                    [
                        t,
                        _joint_columns(signal("xhat", (4,))),
                        _joint_columns(traj.y[sl]),
                        signal("fhat", (2,)),
                        signal("s", (2,)),
                        signal("eta_hat", ()),
                    ]
                ),
                None,
            ),
            TOPIC_FAULT: (np.column_stack([t, v - u0, u - u0]), None),
        }
        if self._signals:
            out[TOPIC_CONTROLLER] = (
                np.column_stack([t, *(signal(k, s) for k, s in self._signals.items())]),
                None,
            )
        return out

    def _write_tf(self, traj: Trajectory, start: int, stop: int, ns: np.ndarray) -> None:
        dt = traj.dt
        stride = 1
        if self.tf_rate_hz and math.isfinite(dt) and dt > 0:
            stride = max(1, int(round(1.0 / (dt * self.tf_rate_hz))))
        rows = np.arange(start, stop)
        pick = rows[rows % stride == 0]
        if pick.size == 0:
            return
        x = np.asarray(traj.x[pick], dtype=float)
        tfs = self._kin.transforms(
            np.nan_to_num(x[:, 4]), np.nan_to_num(x[:, 0]), np.nan_to_num(x[:, 1])
        )
        trans = np.stack([tr for tr, _ in tfs], axis=1)
        quats = np.stack([q for _, q in tfs], axis=1)
        stamps = ns[pick - start]
        frames = self._kin.frames
        if self.write_path == "protobuf":
            for i, stamp in enumerate(stamps.tolist()):
                self._add(
                    TOPIC_TF,
                    stamp,
                    frame_transforms_message(stamp, frames, trans[i], quats[i]).SerializeToString(),
                )
        else:
            data, mask = frame_transforms_rows(stamps, frames, trans, quats)
            self._blocks.add_masked(
                self._channels[TOPIC_TF], self._next_seq(TOPIC_TF, len(pick)), stamps, data, mask
            )
        if self._scene is None:
            return
        scene_stride = max(1, int(round(1.0 / dt))) if math.isfinite(dt) and dt > 0 else 0
        for k, stamp in zip(pick.tolist(), stamps.tolist(), strict=True):
            if k == 0 or (scene_stride and k % scene_stride == 0):
                for ent in self._scene.entities:
                    _stamp(ent, stamp)
                self._add(TOPIC_SCENE, stamp, self._scene.SerializeToString())

    def log(self, t: float, level: str, message: str, name: str = "heli-mj") -> None:
        """Write a ``foxglove.Log`` message on ``/log``.

        Args:
            t: Simulation time, s.
            level: ``debug``, ``info``, ``warning`` (``warn``), ``error`` or ``fatal``.
            message: Text.
            name: Source name shown by the Log panel.

        Raises:
            ValueError: For an unknown level or a negative time.
        """
        self._check_open()
        key = level.lower()
        if key not in _LOG_LEVELS:
            raise ValueError(f"unknown log level {level!r}; use one of {sorted(set(_LOG_LEVELS))}")
        ns = _ns(t)
        msg = Log(level=_LOG_LEVELS[key], message=message, name=name)
        _stamp(msg, ns)
        self._add(TOPIC_LOG, ns, msg.SerializeToString())

    def log_events(
        self, events: Iterable[tuple[float, str, str]], name: str = "heli-mj/events"
    ) -> int:
        """Write ``(t, level, text)`` events on ``/log`` at their times; returns how many.

        ``events`` is typically :func:`heli_mj.records.events.run_events`.
        """
        count = 0
        for t, level, text in events:
            self.log(t, level, text, name=name)
            count += 1
        return count

    def write_camera(
        self, t: float, data: bytes, format: str = "h264", frame_id: str = CAMERA_FRAME[0]
    ) -> None:
        """Write one camera frame on ``/camera``.

        ``h264``/``h265``/``vp9``/``av1`` go out as ``foxglove.CompressedVideo`` (H.264:
        Annex B, one access unit per message, SPS/PPS with every keyframe, no B-frames;
        :func:`heli_mj.records.video.render_video` produces exactly that); ``jpeg``/``png``/
        ``webp`` as ``foxglove.CompressedImage``. One run uses one kind.

        Args:
            t: Simulation time of the frame, s.
            data: Encoded frame.
            format: Codec / image format.
            frame_id: Frame of the camera (``camera``, the optical frame on ``/tf``).

        Raises:
            ValueError: For an unknown format, data that is evidently not in that format
                (JPEG/PNG/WebP signatures, Annex B start codes), or mixing video and images.
        """
        self._check_open()
        fmt = format.lower()
        if fmt == "jpg":
            fmt = "jpeg"
        if fmt in _VIDEO_FORMATS:
            kind, cls = "video", CompressedVideo
        elif fmt in _IMAGE_FORMATS:
            kind, cls = "image", CompressedImage
        else:
            raise ValueError(f"unknown camera format {format!r}")
        magic = _MAGIC.get(fmt)
        if magic is not None and not bytes(data[:8]).startswith(magic):
            raise ValueError(
                f"camera data does not look like {fmt} (starts {bytes(data[:4])!r})"
                "; pass the format the data is in (render_video gives h264 "
                "unless frame_format='jpeg')"
            )
        if self._camera_kind is None:
            self._camera_kind = kind
            self._register_proto(TOPIC_CAMERA, cls)
        elif self._camera_kind != kind:
            raise ValueError(f"/camera already carries {self._camera_kind} frames, not {fmt}")
        ns = _ns(t)
        msg = cls(frame_id=frame_id, data=bytes(data), format=fmt)
        _stamp(msg, ns)
        self._add(TOPIC_CAMERA, ns, msg.SerializeToString())

    def write_camera_h264(self, t: float, data: bytes) -> None:
        """``write_camera(t, data, "h264")``: an ``on_frame`` callback for ``render_video``."""
        self.write_camera(t, data, "h264")

    def flush(self) -> None:
        """Finish the open chunk and push everything to the file (``Writer.flush``)."""
        if self._closed:
            return
        self._writer.flush()

    def close(self) -> None:
        """Write the summary, indexes and footer and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            if self._file is not None:
                self._file.close()

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


# --------------------------------------------------------------------------- reading

_MCAP_MAGIC = b"\x89MCAP0\r\n"
# what a reader raises on a cut or damaged file
_READ_ERRORS = (McapError, EOFError, ValueError, KeyError, OSError, IndexError, struct.error)


def _units(metadata: Mapping[str, str]) -> dict[str, str]:
    with contextlib.suppress(ValueError, TypeError):
        units = json.loads(metadata.get("units", "{}"))
        if isinstance(units, dict):
            return {str(k): str(v) for k, v in units.items()}
    return {}


def read_summary(path: str | Path) -> dict[str, Any]:
    """What an MCAP file holds: from its summary section, or recovered from its chunks.

    A file whose writer was killed (no summary, no footer) is read record by record up
    to the last complete chunk. Then ``"recovered"`` is True and ``"note"`` says how
    much was read; the counts are those of the recovered messages.

    Args:
        path: An MCAP file.

    Returns:
        ``{"topics": {topic: (schema name, message encoding, message count)},
        "units": {topic: {field: unit}}, "attachments": [names],
        "metadata": {record name: {key: value}}, "message_count": int, "start_ns": int,
        "end_ns": int, "recovered": bool, "note": str}``.

    Raises:
        ValueError: If the file is not MCAP at all.
    """
    path = Path(path)
    summary = None
    with open(path, "rb") as f:
        head = f.read(len(_MCAP_MAGIC))
        if not _MCAP_MAGIC.startswith(head):
            raise ValueError(f"{path.name} is not an MCAP file (it starts {head!r})")
        f.seek(0)
        if head == _MCAP_MAGIC:
            try:
                reader = make_reader(f)
                summary = reader.get_summary()
                metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            except _READ_ERRORS:
                summary = None
    if summary is None or summary.statistics is None:
        return _recover(path)
    stats = summary.statistics
    counts = dict(stats.channel_message_counts)
    topics: dict[str, tuple[str, str, int]] = {}
    units: dict[str, dict[str, str]] = {}
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas.get(ch.schema_id)
        topics[ch.topic] = (
            schema.name if schema else "",
            ch.message_encoding,
            int(counts.get(cid, 0)),
        )
        units[ch.topic] = _units(ch.metadata)
    return {
        "topics": topics,
        "units": units,
        "attachments": [a.name for a in summary.attachment_indexes],
        "metadata": metadata,
        "message_count": int(stats.message_count),
        "start_ns": int(stats.message_start_time),
        "end_ns": int(stats.message_end_time),
        "recovered": False,
        "note": "",
    }


def check_crcs(path: str | Path) -> list[str]:
    """What the CRCs of a closed MCAP file say is damaged: one line per damaged chunk, or
    for the data section or a record that cannot be read; ``[]`` for a whole file.

    The summary of a file is read without decoding its chunks (:func:`read_summary`),
    so a flipped bit inside one goes unseen there; this decodes every chunk and checks
    its CRC, and the data section's CRC in ``DataEnd``.
    """
    problems: list[str] = []
    chunks = 0
    with open(path, "rb") as f:
        records = StreamReader(f, emit_chunks=True, validate_crcs=True).records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except CRCValidationError:
                if not problems:  # a damaged chunk spoils the section's CRC as well
                    problems.append("the data section fails its CRC (damage outside the chunks)")
                break
            except _READ_ERRORS as exc:
                problems.append(
                    f"a record after chunk {chunks} cannot be read ({_one_line_error(exc)})"
                )
                break
            if isinstance(rec, Chunk):
                chunks += 1
                try:
                    breakup_chunk(rec, validate_crc=True)
                except Exception as exc:  # noqa: BLE001 - any decoding failure is damage
                    problems.append(
                        f"chunk {chunks} (messages at t = "
                        f"{rec.message_start_time / 1e9:.3f} .. "
                        f"{rec.message_end_time / 1e9:.3f} s) is damaged "
                        f"({_one_line_error(exc)})"
                    )
    return problems


def _one_line_error(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:120]}" if text else type(exc).__name__


def _whole_records(f: IO[bytes]) -> Iterator[tuple[Any, list[Any]]]:
    """``(record, the records it holds)`` of an MCAP stream up to its first damage: a chunk
    counts only whole, decoded and CRC-checked before any of it is taken (a chunk's
    records; any other record stands for itself)."""
    records = StreamReader(f, emit_chunks=True).records
    while True:
        try:
            rec = next(records)
            inner = breakup_chunk(rec, validate_crc=True) if isinstance(rec, Chunk) else [rec]
        except StopIteration:
            return
        except _READ_ERRORS:
            return
        yield rec, inner


def _recover(path: Path) -> dict[str, Any]:
    """:func:`read_summary` of a file without summary: its complete records, in order."""
    schemas: dict[int, str] = {}
    channels: dict[int, Channel] = {}
    counts: dict[int, int] = {}
    attachments: list[str] = []
    metadata: dict[str, dict[str, str]] = {}
    start = end = None
    closed = False

    def take(rec: Any) -> None:
        nonlocal start, end
        if isinstance(rec, Schema):
            schemas[rec.id] = rec.name
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
            start = rec.log_time if start is None else min(start, rec.log_time)
            end = rec.log_time if end is None else max(end, rec.log_time)

    with open(path, "rb") as f:
        for rec, inner in _whole_records(f):
            for r in inner:
                take(r)
            if isinstance(rec, Attachment):
                attachments.append(rec.name)
            elif isinstance(rec, Metadata):
                metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Footer):
                closed = True
    total = sum(counts.values())
    topics = {}
    units = {}
    for cid, ch in sorted(channels.items()):
        topics[ch.topic] = (schemas.get(ch.schema_id, ""), ch.message_encoding, counts.get(cid, 0))
        units[ch.topic] = _units(ch.metadata)
    if total:
        note = (
            f"file was not closed; read {total} messages up to t = {end / 1e9:.3f} s "
            "(the last complete chunk)"
        )
    else:
        note = "file was not closed; it has no complete chunk (0 messages)"
    if closed:  # the footer is there, but the file's end is cut or damaged
        note = f"file's end is damaged; read {total} messages from its chunks"
    return {
        "topics": topics,
        "units": units,
        "attachments": attachments,
        "metadata": metadata,
        "message_count": total,
        "start_ns": int(start or 0),
        "end_ns": int(end or 0),
        "recovered": True,
        "note": note,
    }


def read_messages(
    path: str | Path, topics: Iterable[str]
) -> tuple[list[tuple[str, int, Any]], bool]:
    """The decoded messages of ``topics``, ``(topic, log_time ns, message)`` in file order,
    from every whole chunk: a file whose writer was killed is read up to its last complete
    chunk, as :func:`read_summary` recovers it. Returns the messages and whether the file
    was read to its footer. Raises ``ValueError`` if the file is not MCAP at all."""
    from mcap_protobuf.decoder import DecoderFactory

    path = Path(path)
    wanted = set(topics)
    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    decoders: dict[int, Any] = {}
    out: list[tuple[str, int, Any]] = []
    closed = False
    with open(path, "rb") as f:
        head = f.read(len(_MCAP_MAGIC))
        if not _MCAP_MAGIC.startswith(head) or not head:
            raise ValueError(f"{path.name} is not an MCAP file (it starts {head!r})")
        f.seek(0)
        for rec, inner in _whole_records(f):
            for r in inner:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel) and r.topic in wanted:
                    decoders[r.id] = (
                        r.topic,
                        factory.decoder_for(r.message_encoding, schemas.get(r.schema_id)),
                    )
                elif isinstance(r, Message) and r.channel_id in decoders:
                    topic, decode = decoders[r.channel_id]
                    if decode is not None:
                        out.append((topic, int(r.log_time), decode(r.data)))
            if isinstance(rec, Footer):
                closed = True
    return out, closed
