"""Protobuf messages for the rows of a run, and a vectorised encoder with the same bytes.

The MCAP log (:mod:`heli_mj.records.mcap`) writes one protobuf message per topic
and control period. This module defines those messages and encodes them.

* :class:`FlatMessage` is a message of named scalar fields (``double`` or ``bool``).
  Its schema is a ``FileDescriptorProto`` built in code, and its message class comes
  from the protobuf library (``descriptor_pool`` + ``message_factory``), so
  :meth:`FlatMessage.reference` gives the library's own ``SerializeToString``.
* :meth:`FlatMessage.encode_into` writes the same bytes for a whole block of rows at
  once with numpy. The schema is ``proto2`` with optional fields. Every field is set in
  every message, so every field is on the wire (zeros and NaN included) in field-number
  order. So all messages of a topic have the same size. A message is then a constant
  template with the values dropped into fixed byte positions.
* :func:`frame_transforms_rows` does the same for ``foxglove.FrameTransforms`` (the
  ``/tf`` topic). That is a proto3 message whose zero scalars are left off the wire, so
  its rows differ in length. Each row is written into a padded byte array with a mask of
  the bytes that are present, and the mask drops the rest.

The vectorised bytes are the contract: ``tests/test_mcap_log.py`` compares them with
``SerializeToString`` on rows that contain zeros, ``-0.0``, NaN, infinities and large
times, so a change in either encoding fails that test.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message

__all__ = ["Field", "FlatMessage", "frame_transforms_message", "frame_transforms_rows", "varint"]

_DOUBLE, _BOOL = "double", "bool"
_WIRE_I64, _WIRE_VARINT, _WIRE_LEN = 1, 0, 2
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def varint(value: int) -> bytes:
    """Protobuf base-128 varint of a non-negative integer."""
    if value < 0:
        raise ValueError(f"varint of a negative number {value}")
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


@dataclass(frozen=True)
class Field:
    """One scalar field of a :class:`FlatMessage`.

    Attributes:
        name: Field name, a protobuf identifier (what Foxglove's Plot panel shows).
        kind: ``"double"`` or ``"bool"``.
        unit: Unit of the value (``"rad"``, ``"V"``, ``"s"``; ``""`` if none or unknown).
    """

    name: str
    kind: str = _DOUBLE
    unit: str = ""

    def __post_init__(self) -> None:
        if not _IDENT.fullmatch(self.name):
            raise ValueError(f"field name {self.name!r} is not a protobuf identifier")
        if self.kind not in (_DOUBLE, _BOOL):
            raise ValueError(
                f"field {self.name}: kind must be 'double' or 'bool', got {self.kind!r}"
            )


@dataclass(frozen=True)
class _Run:
    """Consecutive fields of one kind and tag length: one numpy assignment each for tags
    and values, through a packed ``(tag, value)`` structured view of their bytes."""

    start: int  # byte offset of the first field's tag in the message
    count: int
    stride: int  # tag + value bytes per field
    tag_len: int
    kind: str
    first: int  # index of the first field among the fields of its kind
    tags: tuple[int, ...] = ()  # the fields' tags, as little-endian integers

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(
            [
                ("tag", "u1" if self.tag_len == 1 else f"<u{self.tag_len}"),
                ("value", "u1" if self.kind == _BOOL else "<f8"),
            ]
        )


@dataclass(frozen=True)
class FlatMessage:
    """A protobuf message of named scalars: ``double`` fields first, then ``bool`` ones.

    Fields are numbered from 1 in the order given. :meth:`encode_into` takes the values
    as two arrays: ``doubles (n, number of double fields)`` and ``bools (n, number of
    bool fields)``, each in field order.

    Attributes:
        full_name: ``package.Message``, e.g. ``"heli_mj.State"`` (the MCAP schema name).
        fields: The fields, all doubles before all bools.
    """

    full_name: str
    fields: tuple[Field, ...]

    def __post_init__(self) -> None:
        if "." not in self.full_name:
            raise ValueError(f"message name {self.full_name!r} needs a package (pkg.Name)")
        names = [f.name for f in self.fields]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"{self.full_name}: duplicate field names {dup}")
        kinds = [f.kind for f in self.fields]
        if _BOOL in kinds and _DOUBLE in kinds[kinds.index(_BOOL) :]:
            raise ValueError(f"{self.full_name}: double fields must come before bool fields")

    # -- schema

    @property
    def names(self) -> tuple[str, ...]:
        """Field names in field-number order."""
        return tuple(f.name for f in self.fields)

    @property
    def double_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields if f.kind == _DOUBLE)

    @property
    def bool_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields if f.kind == _BOOL)

    @property
    def units(self) -> dict[str, str]:
        """Field name -> unit, for the fields that have one."""
        return {f.name: f.unit for f in self.fields if f.unit}

    def file_descriptor(self) -> descriptor_pb2.FileDescriptorProto:
        """The ``.proto`` file that defines this message, as a descriptor."""
        package, name = self.full_name.rsplit(".", 1)
        fdp = descriptor_pb2.FileDescriptorProto(
            name=f"{package.replace('.', '/')}/{name}.proto", package=package, syntax="proto2"
        )
        msg = fdp.message_type.add(name=name)
        for number, f in enumerate(self.fields, start=1):
            msg.field.add(
                name=f.name,
                number=number,
                type=(
                    descriptor_pb2.FieldDescriptorProto.TYPE_BOOL
                    if f.kind == _BOOL
                    else descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE
                ),
                label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
            )
        return fdp

    def descriptor_set(self) -> bytes:
        """Serialized ``FileDescriptorSet`` of the message (the MCAP schema data)."""
        return descriptor_pb2.FileDescriptorSet(file=[self.file_descriptor()]).SerializeToString()

    @functools.cached_property
    def message_class(self) -> type[Message]:
        """The protobuf library's class for this message (from a private descriptor pool)."""
        pool = descriptor_pool.DescriptorPool()
        pool.Add(self.file_descriptor())
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(self.full_name))

    # -- the protobuf library's encoding

    def reference(self, doubles: np.ndarray, bools: np.ndarray | None = None) -> list[bytes]:
        """``SerializeToString`` of one message per row, built field by field."""
        cls = self.message_class
        dnames, bnames = self.double_names, self.bool_names
        doubles = np.asarray(doubles, dtype=float).reshape(-1, len(dnames))
        brows = (
            np.asarray(bools, dtype=bool).reshape(len(doubles), len(bnames)).tolist()
            if bnames
            else [[]] * len(doubles)
        )
        out = []
        for drow, brow in zip(doubles.tolist(), brows, strict=True):
            msg = cls(
                **dict(zip(dnames, drow, strict=True)),
                **dict(zip(bnames, map(bool, brow), strict=True)),
            )
            out.append(msg.SerializeToString())
        return out

    # -- the vectorised encoding

    @functools.cached_property
    def _plan(self) -> tuple[np.ndarray, tuple[_Run, ...]]:
        template = bytearray()
        runs: list[_Run] = []
        seen = {_DOUBLE: 0, _BOOL: 0}
        for number, f in enumerate(self.fields, start=1):
            tag = varint((number << 3) | (_WIRE_VARINT if f.kind == _BOOL else _WIRE_I64))
            if len(tag) > 2:
                raise ValueError(f"{self.full_name}: more than 2047 fields")
            width = 1 if f.kind == _BOOL else 8
            tag_int = int.from_bytes(tag, "little")
            last = runs[-1] if runs else None
            if (
                last is not None
                and last.kind == f.kind
                and last.tag_len == len(tag)
                and last.start + last.count * last.stride == len(template)
            ):
                runs[-1] = _Run(
                    last.start,
                    last.count + 1,
                    last.stride,
                    last.tag_len,
                    last.kind,
                    last.first,
                    (*last.tags, tag_int),
                )
            else:
                runs.append(
                    _Run(
                        len(template),
                        1,
                        len(tag) + width,
                        len(tag),
                        f.kind,
                        seen[f.kind],
                        (tag_int,),
                    )
                )
            seen[f.kind] += 1
            template += tag + bytes(width)
        return np.frombuffer(bytes(template), dtype=np.uint8), tuple(runs)

    @property
    def size(self) -> int:
        """Bytes of every encoded message."""
        return len(self._plan[0])

    def encode_into(
        self, out: np.ndarray, doubles: np.ndarray, bools: np.ndarray | None = None
    ) -> None:
        """Write the encoded messages of ``n`` rows into ``out`` (``(n, size)`` uint8).

        ``out`` may be a column slice of a wider array (the MCAP record around each
        message). The bytes equal :meth:`reference` row by row.
        """
        template, runs = self._plan
        n = out.shape[0]
        if out.shape != (n, len(template)) or out.dtype != np.uint8 or out.strides[1] != 1:
            raise ValueError(
                f"{self.full_name}: out must be (n, {len(template)}) uint8 "
                f"with contiguous rows, got {out.shape} {out.dtype}"
            )
        dvals = np.asarray(doubles, dtype="<f8").reshape(n, -1)
        if dvals.shape[1] != len(self.double_names):
            raise ValueError(
                f"{self.full_name}: expected {len(self.double_names)} double "
                f"columns, found {dvals.shape[1]}"
            )
        if self.bool_names:
            if bools is None:
                raise ValueError(f"{self.full_name}: bool columns missing")
            bvals = np.asarray(bools, dtype=bool).reshape(n, -1).view(np.uint8)
            if bvals.shape[1] != len(self.bool_names):
                raise ValueError(
                    f"{self.full_name}: expected {len(self.bool_names)} bool "
                    f"columns, found {bvals.shape[1]}"
                )
        for run in runs:
            # the run's bytes as (n, count) packed (tag, value) pairs: typed copies
            pairs = out[:, run.start : run.start + run.count * run.stride].view(run.dtype)
            pairs["tag"] = np.asarray(run.tags, dtype=pairs.dtype["tag"])
            cols = slice(run.first, run.first + run.count)
            pairs["value"] = dvals[:, cols] if run.kind == _DOUBLE else bvals[:, cols]

    def encode_block(
        self, doubles: np.ndarray, bools: np.ndarray | None = None
    ) -> tuple[bytes, int]:
        """The encoded messages of all rows back to back, and their common size."""
        n = np.asarray(doubles).shape[0]
        out = np.empty((n, self.size), dtype=np.uint8)
        self.encode_into(out, doubles, bools)
        return out.tobytes(), self.size


# --------------------------------------------------------------------------- /tf


def frame_transforms_message(
    stamp_ns: int,
    frames: Sequence[tuple[str, str]],
    translation: np.ndarray,
    rotation_wxyz: np.ndarray,
) -> FrameTransforms:
    """One ``foxglove.FrameTransforms`` built with the protobuf library.

    Args:
        stamp_ns: Timestamp of every transform, ns.
        frames: ``(child, parent)`` per transform.
        translation: ``(F, 3)`` child origin in the parent frame, m.
        rotation_wxyz: ``(F, 4)`` child orientation in the parent, ``(w, x, y, z)``.
    """
    msg = FrameTransforms()
    seconds, nanos = divmod(int(stamp_ns), 1_000_000_000)
    for (child, parent), tr, q in zip(
        frames, np.asarray(translation).tolist(), np.asarray(rotation_wxyz).tolist(), strict=True
    ):
        tf = FrameTransform(parent_frame_id=parent, child_frame_id=child)
        tf.timestamp.seconds, tf.timestamp.nanos = seconds, nanos
        tf.translation.x, tf.translation.y, tf.translation.z = tr
        tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z = q
        msg.transforms.append(tf)
    return msg


def _tag(number: int, wire: int) -> int:
    tag = (number << 3) | wire
    assert tag < 128  # every tag of these messages is one byte
    return tag


def _field_number(desc: object, name: str) -> int:
    return int(desc.fields_by_name[name].number)  # type: ignore[attr-defined]


@functools.cache
def _tf_numbers() -> dict[str, int]:
    """Field numbers of FrameTransforms, read from the installed schema."""
    tf = FrameTransform.DESCRIPTOR
    out = {"transforms": _field_number(FrameTransforms.DESCRIPTOR, "transforms")}
    for name in ("timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"):
        out[name] = _field_number(tf, name)
    ts = tf.fields_by_name["timestamp"].message_type
    out["seconds"], out["nanos"] = _field_number(ts, "seconds"), _field_number(ts, "nanos")
    for name in "xyz":
        out[f"t{name}"] = _field_number(tf.fields_by_name["translation"].message_type, name)
    for name in "xyzw":
        out[f"q{name}"] = _field_number(tf.fields_by_name["rotation"].message_type, name)
    return out


def _varint_columns(values: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Varint bytes ``(n, width)`` and their mask; a zero value has no bytes (proto3)."""
    v = values.astype(np.uint64)
    shifts = (7 * np.arange(width)).astype(np.uint64)
    groups = (v[:, None] >> shifts[None, :]) & np.uint64(0x7F)
    # bytes needed: 1 + the number of higher 7-bit groups that are still non-zero
    length = 1 + np.count_nonzero((v[:, None] >> shifts[None, 1:]) != 0, axis=1)
    k = np.arange(width)[None, :]
    more = k < (length[:, None] - 1)
    out = (groups | (more.astype(np.uint64) << np.uint64(7))).astype(np.uint8)
    mask = (k < length[:, None]) & (v != 0)[:, None]
    return out, mask


def _doubles(values: np.ndarray, tags: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Proto3 doubles ``(..., k)`` as ``(..., 9 k)`` bytes (tag + 8 little-endian bytes each)
    and their mask: a value is on the wire iff its bits are non-zero (``-0.0`` and NaN
    are, ``+0.0`` is not)."""
    v = np.ascontiguousarray(values, dtype="<f8")
    shape = v.shape
    data = np.empty((*shape, 9), dtype=np.uint8)
    data[..., 0] = np.asarray(tags, dtype=np.uint8)
    data[..., 1:] = v.view(np.uint8).reshape(*shape, 8)
    present = v.view(np.uint64) != 0
    mask = np.broadcast_to(present[..., None], data.shape)
    return data.reshape(*shape[:-1], 9 * shape[-1]), mask.reshape(*shape[:-1], 9 * shape[-1])


def _string_field(number: int, text: str) -> bytes:
    raw = text.encode()
    return bytes([_tag(number, _WIRE_LEN)]) + varint(len(raw)) + raw if raw else b""


def frame_transforms_rows(
    stamps_ns: np.ndarray,
    frames: Sequence[tuple[str, str]],
    translation: np.ndarray,
    rotation_wxyz: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``foxglove.FrameTransforms`` for ``n`` rows as a padded byte array and its mask.

    Every transform of every row is laid out alike (``(n, F, W)``): tag and length of
    the ``FrameTransform``, the timestamp with room for the longest varints, the frame
    names (padded to the longest), translation and rotation. The mask says which of
    those bytes are on the wire, and lengths are computed from it.

    Args:
        stamps_ns: ``(n,)`` timestamps, ns (>= 0).
        frames: ``(child, parent)`` per transform (``F`` of them).
        translation: ``(n, F, 3)`` m.
        rotation_wxyz: ``(n, F, 4)`` quaternions ``(w, x, y, z)``.

    Returns:
        ``(data, mask)``, both ``(n, W')``: row ``i``'s message is ``data[i][mask[i]]``,
        the bytes of :func:`frame_transforms_message` for that row.
    """
    num = _tf_numbers()
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    n, nf = len(stamps), len(frames)
    if (stamps < 0).any():
        raise ValueError("timestamps must be >= 0")
    trans = np.asarray(translation, dtype=float).reshape(n, nf, 3)
    quat = np.asarray(rotation_wxyz, dtype=float).reshape(n, nf, 4)[:, :, [1, 2, 3, 0]]

    # names: constant per frame, padded to the longest
    names = [
        _string_field(num["parent_frame_id"], p) + _string_field(num["child_frame_id"], c)
        for c, p in frames
    ]
    wn = max(map(len, names), default=0)
    name_bytes = np.zeros((nf, wn), dtype=np.uint8)
    name_mask = np.zeros((nf, wn), dtype=bool)
    for j, raw in enumerate(names):
        name_bytes[j, : len(raw)] = np.frombuffer(raw, dtype=np.uint8)
        name_mask[j, : len(raw)] = True

    # timestamp: tag, length, then seconds and nanos varints (zero ones are left off)
    seconds, nanos = np.divmod(stamps, 1_000_000_000)
    sec, sec_m = _varint_columns(seconds, 10)
    nsec, nsec_m = _varint_columns(nanos, 5)
    ts = np.empty((n, 19), dtype=np.uint8)
    ts_m = np.ones((n, 19), dtype=bool)
    ts[:, 0] = _tag(num["timestamp"], _WIRE_LEN)
    ts[:, 2] = _tag(num["seconds"], _WIRE_VARINT)
    ts[:, 3:13], ts_m[:, 3:13] = sec, sec_m
    ts[:, 13] = _tag(num["nanos"], _WIRE_VARINT)
    ts[:, 14:19], ts_m[:, 14:19] = nsec, nsec_m
    ts_m[:, 2], ts_m[:, 13] = sec_m[:, 0], nsec_m[:, 0]
    ts[:, 1] = ts_m[:, 2:].sum(axis=1)  # at most 17 bytes: a one-byte length

    tr, tr_m = _doubles(trans, [_tag(num[f"t{c}"], _WIRE_I64) for c in "xyz"])
    rot, rot_m = _doubles(quat, [_tag(num[f"q{c}"], _WIRE_I64) for c in "xyzw"])
    head = np.empty((n, nf, 2), dtype=np.uint8)
    head[:, :, 0] = _tag(num["translation"], _WIRE_LEN)
    head[:, :, 1] = tr_m.sum(axis=2)
    rhead = np.empty((n, nf, 2), dtype=np.uint8)
    rhead[:, :, 0] = _tag(num["rotation"], _WIRE_LEN)
    rhead[:, :, 1] = rot_m.sum(axis=2)

    body = np.concatenate(
        [
            np.broadcast_to(ts[:, None, :], (n, nf, 19)),
            np.broadcast_to(name_bytes, (n, nf, wn)),
            head,
            tr,
            rhead,
            rot,
        ],
        axis=2,
    )
    body_m = np.concatenate(
        [
            np.broadcast_to(ts_m[:, None, :], (n, nf, 19)),
            np.broadcast_to(name_mask, (n, nf, wn)),
            np.ones((n, nf, 2), dtype=bool),
            tr_m,
            np.ones((n, nf, 2), dtype=bool),
            rot_m,
        ],
        axis=2,
    )
    length = body_m.sum(axis=2).reshape(-1)
    if (length >= 1 << 14).any():
        raise ValueError("a FrameTransform longer than 16 KiB (frame names too long)")
    lb, lm = _varint_columns(length, 2)
    lm[:, 0] = True  # never needed (the timestamp is always there), but 0 is one byte
    lead = np.empty((n, nf, 3), dtype=np.uint8)
    lead[:, :, 0] = _tag(num["transforms"], _WIRE_LEN)
    lead[:, :, 1:] = lb.reshape(n, nf, 2)
    lead_m = np.ones((n, nf, 3), dtype=bool)
    lead_m[:, :, 1:] = lm.reshape(n, nf, 2)
    data = np.concatenate([lead, body], axis=2).reshape(n, -1)
    mask = np.concatenate([lead_m, body_m], axis=2).reshape(n, -1)
    return data, mask
