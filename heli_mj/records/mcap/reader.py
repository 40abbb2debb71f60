"""The reader of the MCAP log, and the recovery of a log whose writer was killed.

:func:`read_summary` says what a file holds (from its summary section, or recovered from
its whole chunks when it has none), :func:`read_messages` decodes the messages of some
topics from every whole chunk, and :func:`check_crcs` is ``heli-mj inspect``'s check of a
closed file's CRCs. A cut or damaged file is read up to its first damage: a chunk counts
only whole, decoded and CRC-checked.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any, TypedDict

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    McapRecord,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from heli_mj.errors import one_line

from .topics import channel_units

__all__ = ["McapSummary", "check_crcs", "read_messages", "read_summary"]

_MCAP_MAGIC = b"\x89MCAP0\r\n"


class McapSummary(TypedDict):
    """What :func:`read_summary` says an MCAP file holds.

    Attributes:
        topics: ``topic -> (schema name, message encoding, message count)``.
        units: ``topic -> {field: unit}`` (from the channel's metadata).
        attachments: The attachments' names.
        metadata: ``record name -> {key: value}``.
        message_count: Messages in the file (or recovered from it).
        start_ns: Log time of the first message, ns (0 without messages).
        end_ns: Log time of the last message, ns (0 without messages).
        recovered: Whether the file had no readable summary and was read chunk by chunk.
        note: How much was recovered (``""`` for a closed file).
    """

    topics: dict[str, tuple[str, str, int]]
    units: dict[str, dict[str, str]]
    attachments: list[str]
    metadata: dict[str, dict[str, str]]
    message_count: int
    start_ns: int
    end_ns: int
    recovered: bool
    note: str


# what a reader raises on a cut or damaged file
_READ_ERRORS = (McapError, EOFError, ValueError, KeyError, OSError, IndexError, struct.error)


def read_summary(path: str | Path) -> McapSummary:
    """What an MCAP file holds: from its summary section, or recovered from its chunks.

    A file whose writer was killed (no summary, no footer) is read record by record up
    to the last complete chunk. Then ``"recovered"`` is True and ``"note"`` says how
    much was read; the counts are those of the recovered messages.

    Args:
        path: An MCAP file.

    Returns:
        A :class:`McapSummary` (a dict).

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
        units[ch.topic] = channel_units(ch.metadata)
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
                    f"a record after chunk {chunks} cannot be read ({one_line(exc, limit=160)})"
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
                        f"({one_line(exc, limit=160)})"
                    )
    return problems


def _whole_records(f: IO[bytes]) -> Iterator[tuple[McapRecord, list[McapRecord]]]:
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


def _recover(path: Path) -> McapSummary:
    """:func:`read_summary` of a file without summary: its complete records, in order."""
    schemas: dict[int, str] = {}
    channels: dict[int, Channel] = {}
    counts: dict[int, int] = {}
    attachments: list[str] = []
    metadata: dict[str, dict[str, str]] = {}
    start: int | None = None
    end: int | None = None
    closed = False

    def take(rec: McapRecord) -> None:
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
    topics: dict[str, tuple[str, str, int]] = {}
    units: dict[str, dict[str, str]] = {}
    for cid, ch in sorted(channels.items()):
        topics[ch.topic] = (schemas.get(ch.schema_id, ""), ch.message_encoding, counts.get(cid, 0))
        units[ch.topic] = channel_units(ch.metadata)
    if total and end is not None:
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
    decoders: dict[int, tuple[str, Callable[[bytes], Any] | None]] = {}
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
