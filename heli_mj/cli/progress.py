"""What a user watches while a command works: the bars, their plain lines for a stderr
that is not a terminal, the announced loading of the compiled loop, and the live view.

Jobs report through ``progress`` callbacks (``docs/architecture.md``); the classes here
are those callbacks.
"""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING, Any

from heli_mj.cli.errors import UsageError
from heli_mj.cli.signals import Interrupt

if TYPE_CHECKING:
    from heli_mj.records.live import LiveView


class LazyBar:
    """A tqdm bar as a ``progress(done, total)`` callback, shown from its first call.

    When stderr is not a terminal (a log, a pipe, CI) there is no bar, whose carriage
    returns would flood the log: a phase shorter than :attr:`LOG_INTERVAL_S` writes
    nothing; a longer one writes a line per :attr:`LOG_INTERVAL_S` seconds and one when
    it ends (or is left unfinished).
    """

    #: Seconds between the progress lines written to a stderr that is not a terminal.
    LOG_INTERVAL_S = 60.0

    def __init__(self, **kw: Any) -> None:
        self.kw = kw
        self.bar: Any = None
        self.plain: _PlainProgress | None = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None and self.plain is None:
            if not _stderr_is_terminal():
                self.plain = _PlainProgress(
                    self.kw.get("desc", "progress"), self.kw.get("unit", "it"), self.LOG_INTERVAL_S
                )
            else:
                from tqdm import tqdm

                self.bar = tqdm(
                    total=total, dynamic_ncols=True, smoothing=0.1, leave=False, **self.kw
                )
        if self.plain is not None:
            self.plain(done, total)
            return
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.plain is not None:
            self.plain.close()
            self.plain = None
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stream
        return False


class _PlainProgress:
    """Progress as whole lines, for a stderr that is not a terminal."""

    def __init__(self, desc: str, unit: str, interval_s: float) -> None:
        self.desc, self.unit, self.interval_s = desc, unit, interval_s
        self.t0 = self.last = time.monotonic()
        self.done = self.total = 0
        self.ended = False
        self.printed = False  # a phase that printed nothing ends silently too

    def __call__(self, done: int, total: int) -> None:
        self.done, self.total = done, total
        now = time.monotonic()
        if done >= total:
            if self.printed:
                self._line(f"done, {done} {self.unit} in {now - self.t0:.0f} s")
            self.ended = True
        elif now - self.last >= self.interval_s:
            self._line(f"{done}/{total} {self.unit}")
            self.last = now

    def close(self) -> None:
        if not self.ended and self.printed:
            self._line(f"left at {self.done}/{self.total} {self.unit}")
        self.ended = True

    def _line(self, text: str) -> None:
        if not self.ended:
            print(f"{self.desc}: {text}", file=sys.stderr, flush=True)
            self.printed = True


class PhaseBars:
    """``progress(phase, done, total)`` as one bar per phase."""

    def __init__(self, desc: str) -> None:
        self.desc = desc
        self.phase = ""
        self.bar: LazyBar | None = None

    def __call__(self, phase: str, done: int, total: int) -> None:
        if phase != self.phase:
            self.close()
            self.phase = phase
            unit = "step" if phase == "simulate" else "part"
            self.bar = LazyBar(unit=unit, desc=f"{self.desc}: {phase}")
        if self.bar is not None and (phase == "simulate" or total > 1):
            self.bar(done, total)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def prepare_loop(interrupt: Interrupt) -> None:
    """Compile (first use on this machine) or load the compiled loop, as its own step."""
    from heli_mj.loop import prepare as loop_prepare

    if loop_prepare.is_prepared():
        return
    cold = not loop_prepare.cache_is_warm()
    if cold:
        print(
            "heli-mj: compiling the closed loop for this machine (first run only, 30-60 s "
            "on 2 cores; later runs load it from the cache in about a second)",
            file=sys.stderr,
        )
    bar = LazyBar(unit="part", desc="compiling" if cold else "loading")
    try:
        loop_prepare.prepare(lambda what, done, total: bar(done, total))
    finally:
        bar.close()


def start_live_view(port: int, command: str) -> LiveView:
    """A started :class:`~heli_mj.records.live.LiveView` on ``port``, announced."""
    from heli_mj.records.live import LiveView, LiveViewError

    if not 0 <= port <= 65535:
        raise UsageError(f"heli-mj {command}: --live {port}: a port is 0-65535")
    try:
        live = LiveView(port=port)
    except LiveViewError as exc:
        raise UsageError(f"heli-mj {command}: {exc}") from None
    print(
        f"live view: open {live.url} in Foxglove (Open connection, Foxglove WebSocket)", flush=True
    )
    return live
