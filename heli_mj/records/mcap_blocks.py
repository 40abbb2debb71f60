"""Append blocks of messages to an ``mcap`` Writer: the public way, or a tested fast way.

``mcap.writer.Writer`` takes one message per ``add_message`` call. Each call builds a
``Message`` record, adds it to the chunk's message index and updates the statistics,
all in Python: about 5 us per message (``heli-mj`` measured 4-6 us). A 20 s run at
1 kHz has more than 120,000 messages, which is about 0.6 s of logging against a
simulation of about 0.1 s.

:class:`BlockAppender` writes a block of encoded messages of one channel in one of two
ways:

* ``"public"``: ``Writer.add_message`` once per message. It works with any ``mcap``.
* ``"chunk"``: the whole block is appended with numpy to the open chunk, with the same
  bookkeeping that ``add_message`` does: the Message records back to back, the chunk's
  message index, the chunk's start/end times, and the statistics. It then calls the
  writer's own "finish the chunk if it is full" step. This goes through private members
  of ``Writer``, listed in :data:`PRIVATE_MEMBERS`, so it is used only where both of
  these hold:

  1. the installed ``mcap`` is in :data:`TESTED_MCAP` (the range that ``pyproject.toml``
     pins and that the tests ran against);
  2. the members exist with the expected shape (:func:`chunk_path_available`).

  Otherwise ``"auto"`` falls back to ``"public"``, with a one-time ``RuntimeWarning``.

Both ways write the same file, byte for byte. ``tests/test_mcap_log.py`` checks that,
and it checks that the private members exist, so a release of ``mcap`` that changes
them fails the tests before it can write a different file.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from importlib.metadata import PackageNotFoundError, version
from typing import cast

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

__all__ = [
    "HEADER",
    "PATHS",
    "PRIVATE_MEMBERS",
    "TESTED_MCAP",
    "BlockAppender",
    "chunk_path_available",
    "mcap_version",
]

PATHS = ("auto", "chunk", "public")

TESTED_MCAP = ((1, 5), (1, 7))
"""``[lowest, highest)`` ``mcap`` versions (major, minor) that the chunk path was tested with.

Keep it equal to the ``mcap`` pin in ``pyproject.toml`` (a test checks). 1.5 is the first
release with a public ``Writer.flush()``, and 1.5.0 and 1.6.0 have the same writer.
"""

PRIVATE_MEMBERS = ("_Writer__chunk_builder", "_Writer__statistics", "_Writer__maybe_finalize_chunk")
"""The private members of ``mcap.writer.Writer`` that the chunk path uses."""

HEADER = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + log time 8 + publish time 8
_RECORD = np.dtype(
    [("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("seq", "<u4"), ("log", "<u8"), ("pub", "<u8")]
)
_warned = False


def mcap_version() -> tuple[int, int]:
    """(major, minor) of the installed ``mcap``; (0, 0) if unknown."""
    try:
        parts = version("mcap").split(".")
        return int(parts[0]), int(parts[1])
    except (PackageNotFoundError, ValueError, IndexError):
        return (0, 0)


def chunk_path_available(writer: Writer) -> bool:
    """Whether ``writer`` can take blocks the fast way (see the module docstring)."""
    low, high = TESTED_MCAP
    if not low <= mcap_version() < high:
        return False
    builder = getattr(writer, "_Writer__chunk_builder", None)
    stats = getattr(writer, "_Writer__statistics", None)
    finalize = getattr(writer, "_Writer__maybe_finalize_chunk", None)
    if builder is None or stats is None or not callable(finalize):
        return False
    record_writer = getattr(builder, "record_writer", None)
    return (
        all(
            hasattr(builder, a)
            for a in ("message_indices", "num_messages", "message_start_time", "message_end_time")
        )
        and callable(getattr(record_writer, "write", None))
        and hasattr(record_writer, "count")
        and isinstance(builder.message_indices, dict)
        and all(
            hasattr(stats, a)
            for a in (
                "message_count",
                "message_start_time",
                "message_end_time",
                "channel_message_counts",
            )
        )
    )


class _IndexRecords:
    """The ``(log time, offset)`` pairs of a message index, kept as numpy blocks.

    ``ChunkBuilder.add_message`` appends single pairs, a block appends many at once;
    the order of arrival is kept.
    """

    def __init__(self, pairs: list[tuple[int, int]] | None = None) -> None:
        self._blocks: list[np.ndarray] = []
        self._pending: list[tuple[int, int]] = list(pairs or [])

    def append(self, pair: tuple[int, int]) -> None:
        self._pending.append(pair)

    def extend_array(self, pairs: np.ndarray) -> None:
        self._settle()
        self._blocks.append(np.asarray(pairs, dtype="<u8").reshape(-1, 2))

    def _settle(self) -> None:
        if self._pending:
            self._blocks.append(np.asarray(self._pending, dtype="<u8").reshape(-1, 2))
            self._pending = []

    def array(self) -> np.ndarray:
        self._settle()
        if not self._blocks:
            return np.zeros((0, 2), dtype="<u8")
        if len(self._blocks) > 1:
            self._blocks = [np.concatenate(self._blocks)]
        return self._blocks[0]

    def __len__(self) -> int:
        return sum(len(b) for b in self._blocks) + len(self._pending)

    def __iter__(self) -> Iterator[tuple[int, ...]]:
        return iter(map(tuple, self.array().tolist()))


class _BlockIndex(MessageIndex):
    """A MessageIndex written from numpy: the same bytes as ``MessageIndex.write``."""

    def write(self, stream: RecordBuilder) -> None:
        packed = (
            self.records.array()
            if isinstance(self.records, _IndexRecords)
            else (np.asarray(self.records, dtype="<u8").reshape(-1, 2))
        )
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(packed.nbytes)
        stream.write(packed.tobytes())
        stream.finish_record()


def _headers(
    channel_id: int,
    seq0: int,
    log_ns: np.ndarray,
    sizes: np.ndarray | int,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """The 31-byte heads of MCAP Message records (opcode 0x05), ``(n, 31)`` uint8.

    Written into ``out`` (an ``(n, >= 31)`` uint8 array, columns ``:31``) if given.
    """
    n = len(log_ns)
    if out is None:
        out = np.empty((n, HEADER), dtype=np.uint8)
    head = out[:, :HEADER].view(_RECORD)[:, 0]
    head["op"] = int(Opcode.MESSAGE)
    head["len"] = 22 + sizes  # channel + sequence + two times + data
    head["chan"] = channel_id
    head["seq"] = np.arange(seq0, seq0 + n, dtype=np.uint64) & 0xFFFFFFFF
    head["log"] = log_ns
    head["pub"] = log_ns
    return out


class BlockAppender:
    """Writes blocks of messages of a channel to ``writer``, by the chosen path.

    A block of same-size messages is built in place: :meth:`new_block` gives an
    ``(n, HEADER + size)`` array whose columns ``HEADER:`` the caller fills with the
    encoded messages, and :meth:`add_fixed` writes the record heads and adds it.
    Messages of different sizes go through :meth:`add_masked`.

    Args:
        writer: A started ``mcap.writer.Writer`` (with chunking, the default).
        path: ``"auto"`` (``"chunk"`` where available, else ``"public"``), ``"chunk"``
            (``ValueError`` if not available) or ``"public"``.
    """

    header = HEADER

    def __init__(self, writer: Writer, path: str = "auto") -> None:
        global _warned
        if path not in PATHS:
            raise ValueError(f"path must be one of {', '.join(PATHS)}, got {path!r}")
        self.writer = writer
        available = chunk_path_available(writer)
        if path == "chunk" and not available:
            low, high = TESTED_MCAP
            raise ValueError(
                f"the chunk path needs mcap >= {low[0]}.{low[1]}, "
                f"< {high[0]}.{high[1]} with its private members "
                f"{', '.join(PRIVATE_MEMBERS)}; this is mcap "
                f"{'.'.join(map(str, mcap_version()))}"
            )
        if path == "auto" and not available and not _warned:
            _warned = True
            warnings.warn(
                f"mcap {'.'.join(map(str, mcap_version()))} is outside the range "
                "heli-mj's fast MCAP path was tested with (or lacks its private "
                "members); writing message by message, which is much slower",
                RuntimeWarning,
                stacklevel=3,
            )
        self.path = "chunk" if path != "public" and available else "public"

    @staticmethod
    def new_block(n: int, size: int) -> np.ndarray:
        """Room for ``n`` records of ``size``-byte messages (fill columns ``HEADER:``)."""
        return np.empty((n, HEADER + size), dtype=np.uint8)

    def add_fixed(self, channel_id: int, seq0: int, log_ns: np.ndarray, block: np.ndarray) -> None:
        """Add the ``n`` messages in ``block[:, HEADER:]`` (see :meth:`new_block`).

        Args:
            channel_id: Channel of every message.
            seq0: Sequence number of the first; the others count up.
            log_ns: ``(n,)`` log times, ns (also the publish times).
            block: ``(n, HEADER + size)`` uint8 from :meth:`new_block`.
        """
        log_ns = np.asarray(log_ns, dtype=np.int64)
        n, width = block.shape
        if n == 0:
            return
        size = width - HEADER
        if self.path == "public":
            flat = block[:, HEADER:].tobytes()
            self._add_public(
                channel_id, seq0, log_ns, [flat[i * size : (i + 1) * size] for i in range(n)]
            )
            return
        _headers(channel_id, seq0, log_ns, size, out=block)
        offsets = np.arange(n, dtype=np.int64) * width
        self._append(channel_id, log_ns, np.ascontiguousarray(block).data.cast("B"), offsets)

    def add_masked(
        self, channel_id: int, seq0: int, log_ns: np.ndarray, payload: np.ndarray, mask: np.ndarray
    ) -> None:
        """Add ``n`` messages of different sizes: message ``i`` is ``payload[i][mask[i]]``."""
        log_ns = np.asarray(log_ns, dtype=np.int64)
        n = len(log_ns)
        if n == 0:
            return
        sizes = mask.sum(axis=1).astype(np.int64)
        if self.path == "public":
            flat = payload[mask].tobytes()
            ends = np.cumsum(sizes).tolist()
            self._add_public(
                channel_id,
                seq0,
                log_ns,
                [flat[b:e] for b, e in zip([0, *ends[:-1]], ends, strict=True)],
            )
            return
        data = np.concatenate([_headers(channel_id, seq0, log_ns, sizes), payload], axis=1)
        keep = np.concatenate([np.ones((n, HEADER), dtype=bool), mask], axis=1)
        offsets = np.zeros(n, dtype=np.int64)
        np.cumsum(HEADER + sizes[:-1], out=offsets[1:])
        self._append(channel_id, log_ns, memoryview(data[keep]), offsets)

    def _append(
        self, channel_id: int, log_ns: np.ndarray, records: bytes | memoryview, offsets: np.ndarray
    ) -> None:
        """The chunk path: what ``add_message`` does for each message, for all at once."""
        w = self.writer
        builder = w._Writer__chunk_builder  # type: ignore[attr-defined]
        stats = w._Writer__statistics  # type: ignore[attr-defined]
        n = len(log_ns)
        first, last = int(log_ns.min()), int(log_ns.max())
        # ChunkBuilder.add_message: chunk times, message index, count, the record
        start = builder.record_writer.count
        builder.message_start_time = (
            first if builder.num_messages == 0 else min(builder.message_start_time, first)
        )
        builder.message_end_time = max(builder.message_end_time, last)
        index = builder.message_indices.get(channel_id)
        if not isinstance(index, _BlockIndex):
            old = list(index.records) if index is not None else []
            index = builder.message_indices[channel_id] = _BlockIndex(
                channel_id=channel_id,
                # mcap types ``records`` as a list, but ChunkBuilder needs only append,
                # len and iteration, which _IndexRecords has
                records=_IndexRecords(old),  # type: ignore[arg-type]
            )
        pairs = cast(_IndexRecords, index.records)  # every _BlockIndex is made above
        pairs.extend_array(np.column_stack([log_ns, start + offsets]))
        builder.num_messages += n
        builder.record_writer.write(records)
        # Writer.add_message: the statistics, then "finish the chunk if it is full"
        stats.message_start_time = (
            first if stats.message_count == 0 else min(stats.message_start_time, first)
        )
        stats.message_end_time = max(stats.message_end_time, last)
        stats.channel_message_counts[channel_id] += n
        stats.message_count += n
        w._Writer__maybe_finalize_chunk()  # type: ignore[attr-defined]

    def _add_public(
        self, channel_id: int, seq0: int, log_ns: np.ndarray, payloads: list[bytes]
    ) -> None:
        add = self.writer.add_message
        for i, (stamp, data) in enumerate(zip(log_ns.tolist(), payloads, strict=True)):
            add(
                channel_id,
                log_time=stamp,
                data=data,
                publish_time=stamp,
                sequence=(seq0 + i) & 0xFFFFFFFF,
            )
