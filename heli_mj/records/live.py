"""The live view: a run served to the Foxglove app as it happens (``--live``).

:class:`LiveView` starts `foxglove-sdk <https://docs.foxglove.dev/docs/sdk>`_'s
WebSocket server on localhost (``ws://127.0.0.1:8765`` by default; the ``live`` extra)
and hands out, per run, a :class:`~heli_mj.records.mcap.RunLogger` whose writer is
that server instead of a file (:class:`LiveSink`). So the live view has exactly the
topics, schemas, channel metadata and message bytes of the run's MCAP (one code path
writes both), and the run's Foxglove layout applies to it unchanged: open the app,
"Open connection", Foxglove WebSocket, ``ws://localhost:8765``.

Messages carry the simulation time as their log time, as in the MCAP. A live run is
streamed at the rate of its blocks (one simulated second at a time without pacing; with
``--realtime`` every 10 ms of simulated time, which is what a person watching wants).
A study (:meth:`LiveView.study_status`) publishes its progress on ``/study/progress``.
With its runs logged (``--log-runs``), it also shows its latest finished run
(:meth:`LiveView.show_run`): a thread forwards that run's MCAP, schemas, channels and
message bytes as they are, on the same channels as a live run, with its times shifted so
that the session's time never runs backwards (each run starts one second after the last
one shown ended; ``/study/progress`` says which run and the shift). A run that finishes
while another is being forwarded replaces any waiting one: the view keeps up with the
study, not with every run.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from heli_mj.records.mcap import RunLogger

from heli_mj.errors import InputError

DEFAULT_PORT = 8765
TOPIC_STUDY = "/study/progress"


class LiveViewError(RuntimeError, InputError):
    """The live view cannot start (one line: no foxglove-sdk, the port is taken)."""


def _foxglove() -> Any:
    try:
        import foxglove
    except ImportError:
        raise LiveViewError("--live needs foxglove-sdk: pip install 'heli-mj[live]'") from None
    return foxglove


class LiveSink:
    """The methods of ``mcap.writer.Writer`` that a run uses, publishing to a server.

    Schemas and channels are registered as the MCAP writer would; every message goes to
    the WebSocket clients that subscribed to its channel. Metadata and attachments (the
    MJCF, the config) are the MCAP's only.
    """

    def __init__(self, context: Any) -> None:
        self._fox = _foxglove()
        self._context = context
        self._schemas: dict[int, Any] = {}
        self._channels: dict[int, Any] = {}
        self._by_topic: dict[str, Any] = {}

    def start(self, profile: str = "", library: str = "") -> None:
        pass

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        self._schemas[sid] = self._fox.Schema(name=name, encoding=encoding, data=bytes(data))
        return sid

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        channel = self._by_topic.get(topic)
        if channel is None:  # one channel per topic for the whole session (runs reuse it)
            channel = self._fox.Channel(
                topic,
                schema=self._schemas[schema_id],
                message_encoding=message_encoding,
                context=self._context,
                metadata=dict(metadata or {}),
            )
            self._by_topic[topic] = channel
        cid = len(self._channels) + 1
        self._channels[cid] = channel
        return cid

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int = 0, sequence: int = 0
    ) -> None:
        self._channels[channel_id].log(bytes(data), log_time=int(log_time))

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        pass

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        pass

    def flush(self) -> None:
        pass

    def finish(self) -> None:
        pass


def newest_run_log(runs: Path, after_ns: int = 0) -> tuple[Path, str, int] | None:
    """The newest finished run log of a study's ``runs/`` folder (``runs/<id>/run.mcap``,
    ``--log-runs``) written after ``after_ns`` (its mtime, ns): ``(path, run id, mtime)``,
    or ``None``."""
    best: tuple[Path, str, int] | None = None
    try:
        entries = list(os.scandir(runs))
    except OSError:
        return None
    for entry in entries:
        path = Path(entry.path) / "run.mcap"
        try:
            mtime = path.stat().st_mtime_ns
        except OSError:
            continue
        if mtime > after_ns and (best is None or mtime > best[2]):
            best = (path, entry.name, mtime)
    return best


class LiveView:
    """A Foxglove WebSocket server on ``host:port`` for the runs of one command.

    Args:
        host: where to listen (localhost by default: the view is for this machine).
        port: the port (0: any free one; :attr:`port` says which).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT) -> None:
        fox = _foxglove()
        self._context = fox.Context()
        try:
            self._server = fox.start_server(
                name="heli-mj", host=host, port=port, context=self._context
            )
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own errors
            raise LiveViewError(
                f"--live: cannot serve on {host}:{port}: {' '.join(str(exc).split())[:200]}"
            ) from None
        self.host = host
        self.port = int(self._server.port)
        self._sink = LiveSink(self._context)
        self._study: Any = None
        self._lock = threading.Lock()
        self._waiting: tuple[Path, str] | None = None
        self._forwarder: threading.Thread | None = None
        self._next_start_ns = 0
        self._last_status: tuple[int, int] = (0, 0)
        self._last_extra: dict[str, Any] = {}
        self.shown: tuple[str, str, float] | None = None
        """The last run forwarded: its file, its id and its time shift (s)."""

    @property
    def url(self) -> str:
        """What to give the Foxglove app ("Open connection", Foxglove WebSocket)."""
        return f"ws://{self.host}:{self.port}"

    def logger(self, **kwargs: Any) -> RunLogger:
        """A :class:`~heli_mj.records.mcap.RunLogger` that writes to this server
        (``kwargs`` as for a file: metadata, model, signal_shapes, ...)."""
        from heli_mj.records.mcap import RunLogger

        kwargs.pop("write_path", None)
        return RunLogger("live.mcap", writer=self._sink, **kwargs)

    def study_status(self, done: int, total: int, **extra: Any) -> None:
        """Publish a study's progress (JSON on :data:`TOPIC_STUDY`)."""
        fox = _foxglove()
        self._last_status = (int(done), int(total))
        self._last_extra = {
            k: v for k, v in extra.items() if k not in ("latest_run", "time_offset_s")
        }
        if self._study is None:
            self._study = fox.Channel(TOPIC_STUDY, context=self._context)
        self._study.log(json.dumps({"done": int(done), "total": int(total), **extra}))

    def show_run(self, path: str | Path, run_id: str = "") -> None:
        """Forward the finished run ``path`` (an MCAP) to the clients, in a thread, latest
        wins (module docstring); returns at once."""
        with self._lock:
            self._waiting = (Path(path), run_id)
            if self._forwarder is None or not self._forwarder.is_alive():
                self._forwarder = threading.Thread(
                    target=self._forward_waiting, name="heli-mj-live-runs", daemon=True
                )
                self._forwarder.start()

    def _forward_waiting(self) -> None:
        while True:
            with self._lock:
                item, self._waiting = self._waiting, None
                if item is None or self._server is None:
                    self._forwarder = None
                    return
            self._forward(*item)

    def _forward(self, path: Path, run_id: str) -> None:
        from mcap.reader import make_reader

        offset = self._next_start_ns
        last = offset
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        try:
            with open(path, "rb") as f:
                for schema, channel, message in make_reader(f).iter_messages():
                    if self._server is None:
                        return
                    if channel.id not in channels:
                        if schema is not None and schema.id not in schemas:
                            schemas[schema.id] = self._sink.register_schema(
                                schema.name, schema.encoding, schema.data
                            )
                        channels[channel.id] = self._sink.register_channel(
                            channel.topic,
                            channel.message_encoding,
                            schemas.get(schema.id if schema is not None else 0, 0),
                            channel.metadata,
                        )
                    t = offset + int(message.log_time)
                    last = max(last, t)
                    self._sink.add_message(channels[channel.id], t, message.data)
        except Exception:  # noqa: BLE001 - a run file cut or removed: the view skips it
            return
        self._next_start_ns = last + 1_000_000_000
        self.shown = (str(path), run_id, offset / 1e9)
        self.study_status(
            *self._last_status, **self._last_extra, latest_run=run_id, time_offset_s=offset / 1e9
        )

    def close(self) -> None:
        """Stop the server (idempotent)."""
        with self._lock:
            server, self._server = self._server, None
            forwarder = self._forwarder
        if forwarder is not None:
            forwarder.join(timeout=5.0)
        if server is not None:
            server.stop()
