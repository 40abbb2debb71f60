"""The Foxglove messages of the MCAP log beside the flat scalar topics, and their schemas.

``/tf`` (``foxglove.FrameTransforms``, encoded in :mod:`heli_mj.records.protobuf_rows`),
``/scene`` (``foxglove.SceneUpdate`` of the rig's primitives, :func:`scene_entities`),
``/log`` (``foxglove.Log``, :data:`LOG_LEVELS`) and ``/camera``
(``foxglove.CompressedVideo`` or ``foxglove.CompressedImage``, :func:`camera_format`)
are messages of the ``foxglove_schemas_protobuf`` classes; a channel's schema is the
``FileDescriptorSet`` of its class (:func:`file_descriptor_set`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from google.protobuf import descriptor_pb2
from google.protobuf.message import Message

from .kinematics import Primitive

__all__ = [
    "LOG_LEVELS",
    "camera_format",
    "file_descriptor_set",
    "scene_entities",
    "set_timestamp",
]

LOG_LEVELS = {
    "debug": Log.DEBUG,
    "info": Log.INFO,
    "warn": Log.WARNING,
    "warning": Log.WARNING,
    "error": Log.ERROR,
    "fatal": Log.FATAL,
    "critical": Log.FATAL,
}
"""``foxglove.Log`` level of each name :meth:`~heli_mj.records.mcap.RunLogger.log` takes."""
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


def set_timestamp(msg: SceneEntity | Log | CompressedVideo | CompressedImage, ns: int) -> None:
    """Set the ``timestamp`` of a message to ``ns`` nanoseconds."""
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(ns, 1_000_000_000)


def file_descriptor_set(cls: type[Message]) -> bytes:
    """``FileDescriptorSet`` of a generated message class and every file it imports."""
    files: dict[str, descriptor_pb2.FileDescriptorProto] = {}

    def add(fd: Any) -> None:  # a FileDescriptor (protobuf ships no type information)
        if fd.name in files:
            return
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        files[fd.name] = proto

    add(cls.DESCRIPTOR.file)
    return descriptor_pb2.FileDescriptorSet(file=list(files.values())).SerializeToString()


def scene_entities(
    primitives: Iterable[Primitive], frames: Iterable[tuple[str, str]]
) -> list[SceneEntity]:
    """One frame-locked ``foxglove.SceneEntity`` per frame that carries primitives, in the
    order of ``frames`` (``(frame, parent)`` pairs)."""
    by_frame: dict[str, SceneEntity] = {}
    for p in primitives:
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
        # append copies a message into the entity: each is complete before
        if p.kind == "cube":
            cube = CubePrimitive(pose=pose, color=color)
            cube.size.x, cube.size.y, cube.size.z = p.size
            ent.cubes.append(cube)
        elif p.kind == "cylinder":
            cylinder = CylinderPrimitive(pose=pose, color=color)
            cylinder.size.x, cylinder.size.y, cylinder.size.z = p.size
            cylinder.bottom_scale = cylinder.top_scale = 1.0
            ent.cylinders.append(cylinder)
        elif p.kind == "sphere":
            sphere = SpherePrimitive(pose=pose, color=color)
            sphere.size.x, sphere.size.y, sphere.size.z = p.size
            ent.spheres.append(sphere)
        else:
            raise KeyError(p.kind)
    return [by_frame[f] for f, _ in frames if f in by_frame]


def camera_format(
    format: str, data: bytes
) -> tuple[str, str, type[CompressedVideo] | type[CompressedImage]]:
    """``(format, kind, message class)`` of a camera frame: ``h264``/``h265``/``vp9``/``av1``
    are ``"video"`` (``foxglove.CompressedVideo``), ``jpeg`` (also ``jpg``)/``png``/``webp``/
    ``avif`` are ``"image"`` (``foxglove.CompressedImage``).

    Raises:
        ValueError: For an unknown format, or data that is evidently not in that format
            (JPEG/PNG/WebP signatures, Annex B start codes).
    """
    fmt = format.lower()
    if fmt == "jpg":
        fmt = "jpeg"
    cls: type[CompressedVideo] | type[CompressedImage]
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
    return fmt, kind, cls
