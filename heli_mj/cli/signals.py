"""Ctrl-C and SIGTERM for the whole command: a flag the jobs poll, then exit 128 + signal.

The CLI installs :class:`Interrupt` first thing in ``main`` (before the heavy imports),
so a signal at any phase, start-up included, becomes a request to stop that the job
honours at its next safe point; a second signal gives up at once
(``KeyboardInterrupt``, exit 130, still no traceback). Handlers exist only here: jobs
take the flag as their ``stop_requested`` callback.

User code (a Python controller) is no safe point and may never reach one (a hung
``step()``): a signal that arrives while it runs
(:data:`heli_mj.loop.usercode.USER_CODE`) raises
:class:`~heli_mj.loop.usercode.SignalInterrupt` at once, which the loop turns into a
stop at that period. A third signal ends the process at once (``os._exit``), whatever
swallows the first two: what finished is on disk, a log being written is left as
``run.mcap.partial`` (what ``kill -9`` leaves), and helper processes die with it.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from types import FrameType
from typing import Any

from heli_mj.loop.usercode import USER_CODE, SignalInterrupt

SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: What ``signal.signal`` returns and takes: a handler, ``SIG_DFL``/``SIG_IGN``, or None
#: (a handler not installed from Python)
SignalHandler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None


class Interrupt:
    """Turns SIGINT/SIGTERM into a flag (callable: True once a signal arrived)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """No signal yet (``main`` starts each call with a fresh flag: tests call it
        repeatedly)."""
        self.requested = False
        self.signal_name = ""
        self.signal_number = 0
        self.count = 0
        self._old: dict[int, SignalHandler] = {}

    def install(self) -> Interrupt:
        # Signals reach only the main thread; elsewhere the flag simply never goes up.
        # (No threading import: this module is on the path of every start-up.)
        for sig in SIGNALS:
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread
                break
        return self

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if self.count >= 3:  # a third: nothing the two before did ended it
            os.write(
                2,
                f"heli-mj: {signal.Signals(signum).name} a third time: stopped at once\n".encode(),
            )
            os._exit(self.exit_code)
        if self.requested:  # a second signal: give up at once
            raise SignalInterrupt(signum, first=False)
        self.requested = True
        self.signal_name = signal.Signals(signum).name
        self.signal_number = int(signum)
        if USER_CODE:  # user code is no safe point and may never reach one
            raise SignalInterrupt(signum, first=True)

    def __call__(self) -> bool:
        return self.requested

    @property
    def exit_code(self) -> int:
        return 128 + (self.signal_number or int(signal.SIGINT))


def ignore_signals_in_worker() -> None:
    """A helper process leaves SIGINT/SIGTERM to the parent: Ctrl-C reaches the whole
    process group, and a worker killed mid-batch would break the pool instead of letting
    the parent store what finished. (For the video's render workers; a study's workers
    take :func:`study_worker_signals`.)"""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def study_worker_signals() -> None:
    """A study's pool worker leaves SIGINT to the parent (Ctrl-C reaches the whole
    process group; the parent stores what finished) but obeys SIGTERM: it is how the
    pool stops its workers (``terminate()``), and a pool whose workers ignore it waits
    for them forever once one of them died."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
