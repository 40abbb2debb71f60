"""The writer of the MCAP log: :class:`RunLogger` and its write paths.

One :class:`RunLogger` per run registers the topics of :mod:`heli_mj.records.mcap.topics`,
writes the metadata record (:mod:`heli_mj.records.mcap.metadata`) and attachments when it
opens, then blocks of trajectory rows (the scalar topics, ``/tf`` and ``/scene`` from
:mod:`heli_mj.records.mcap.kinematics`), log messages and camera frames. How the messages
are encoded and written (``write_path``) is described in :mod:`heli_mj.records.mcap`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, Protocol

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.message import Message
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from heli_mj_controllers.params import NOMINAL

from ..foxglove_layout import LAYOUT_FILE
from ..mcap_blocks import BlockAppender
from ..protobuf_rows import FlatMessage, frame_transforms_message, frame_transforms_rows
from ..trajectory import Trajectory
from .foxglove_messages import (
    LOG_LEVELS,
    camera_format,
    file_descriptor_set,
    scene_entities,
    set_timestamp,
)
from .kinematics import CAMERA_FRAME, DEFAULT_GEOMETRY, FRAMES, ModelKinematics, RigGeometry
from .metadata import METADATA_NAME, package_version
from .topics import (
    SCALAR_SPECS,
    TOPIC_CAMERA,
    TOPIC_CONTROLLER,
    TOPIC_LOG,
    TOPIC_SCENE,
    TOPIC_TF,
    channel_metadata,
    controller_message,
    scalar_columns,
)

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "CHUNK_SIZE",
    "COMPRESSIONS",
    "LAYOUT_ATTACHMENT",
    "WRITE_PATHS",
    "MessageSink",
    "RunLogger",
]

CHUNK_SIZE = 1024 * 1024
LAYOUT_ATTACHMENT = LAYOUT_FILE
WRITE_PATHS = ("auto", "chunk", "public", "protobuf")
COMPRESSIONS = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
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


def _ns(t: float) -> int:
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"timestamps must be finite and >= 0 s, got {t!r}")
    return int(round(t * 1e9))


class MessageSink(Protocol):
    """What :class:`RunLogger` writes to: the methods of ``mcap.writer.Writer`` that a
    run uses. A file's ``Writer`` is one; the live view's
    :class:`~heli_mj.records.live.LiveSink` is another."""

    def start(self, profile: str = ..., library: str = ...) -> object: ...

    def register_schema(self, name: str, encoding: str, data: bytes) -> int: ...

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str] = ...
    ) -> int: ...

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = ...
    ) -> object: ...

    def add_metadata(self, name: str, data: dict[str, str]) -> object: ...

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> object: ...

    def flush(self) -> object: ...

    def finish(self) -> object: ...


class RunLogger:
    """Writes one run to an MCAP file that Foxglove can open (see :mod:`heli_mj.records.mcap`).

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
        write_path: How messages are encoded and written (:mod:`heli_mj.records.mcap`):
            ``"auto"``, ``"chunk"``, ``"public"`` or ``"protobuf"``. All write the same
            bytes.
        writer: Instead of a file at ``path``, a :class:`MessageSink`: any object with
            the methods of ``mcap.writer.Writer`` that a run uses (``start``, ``register_schema``,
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
        writer: MessageSink | None = None,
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
        self._kin: RigGeometry | ModelKinematics = (
            ModelKinematics(model) if model is not None else DEFAULT_GEOMETRY
        )
        self._scene = (
            SceneUpdate(entities=scene_entities(self._kin.primitives(), FRAMES)) if scene else None
        )
        self._rows_written = 0
        self._closed = False
        self._camera_kind: str | None = None
        self._seq: dict[str, int] = {}

        self._file: IO[bytes] | None = None
        self._writer: MessageSink
        # the block writer of the fast paths; None on the protobuf path (a given writer too)
        self._blocks: BlockAppender | None = None
        if writer is not None:
            self._writer = writer
            write_path = "protobuf"
            self._writer.start(profile="", library=f"heli-mj/{package_version()}")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
            try:
                file_writer = Writer(
                    self._file, chunk_size=chunk_size, compression=COMPRESSIONS[compression]
                )
                self._writer = file_writer
                self._writer.start(profile="", library=f"heli-mj/{package_version()}")
                if write_path != "protobuf":
                    self._blocks = BlockAppender(file_writer, write_path)
            except BaseException:
                self._file.close()
                raise
        self.write_path = "protobuf" if self._blocks is None else self._blocks.path
        self._channels: dict[str, int] = {}
        self._scalar: list[tuple[str, FlatMessage]] = []
        for topic, spec in SCALAR_SPECS.items():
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
            topic, MessageEncoding.Protobuf, sid, metadata=channel_metadata(spec.units)
        )
        self._scalar.append((topic, spec))

    def _set_signals(self, shapes: Mapping[str, tuple[int, ...]]) -> None:
        self._signals = {str(k): tuple(int(s) for s in v) for k, v in shapes.items()}
        spec = controller_message(self._signals)
        if spec is not None:
            self._register_flat(TOPIC_CONTROLLER, spec)

    def _register_proto(
        self, topic: str, cls: type[Message], units: Mapping[str, str] | None = None
    ) -> None:
        sid = self._writer.register_schema(
            cls.DESCRIPTOR.full_name, SchemaEncoding.Protobuf, file_descriptor_set(cls)
        )
        self._channels[topic] = self._writer.register_channel(
            topic, MessageEncoding.Protobuf, sid, metadata=channel_metadata(units or {})
        )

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

    def attach_layout(self, layout: Mapping[str, object]) -> None:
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
        (:func:`~heli_mj.records.mcap.reader.read_summary` recovers them).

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
        columns = scalar_columns(traj, sl, t, self.k_f, self._signals)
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
        if self._blocks is None:  # the protobuf path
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
        if self._blocks is None:  # the protobuf path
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
                    set_timestamp(ent, stamp)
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
        if key not in LOG_LEVELS:
            raise ValueError(f"unknown log level {level!r}; use one of {sorted(set(LOG_LEVELS))}")
        ns = _ns(t)
        msg = Log(level=LOG_LEVELS[key], message=message, name=name)
        set_timestamp(msg, ns)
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
        fmt, kind, cls = camera_format(format, data)
        if self._camera_kind is None:
            self._camera_kind = kind
            self._register_proto(TOPIC_CAMERA, cls)
        elif self._camera_kind != kind:
            raise ValueError(f"/camera already carries {self._camera_kind} frames, not {fmt}")
        ns = _ns(t)
        msg = cls(frame_id=frame_id, data=bytes(data), format=fmt)
        set_timestamp(msg, ns)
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
