"""Where user code runs, and the interrupt that a real signal raises inside it.

A Python controller's ``step()`` (or its factory, ``reset()``, ``signals()``) may hang:
a ``time.sleep``, a busy loop. The loop then never reaches its next safe point, where
it would poll ``stop_requested``. So the loop marks every call into user code
(:data:`USER_CODE`), and the CLI's signal handler, finding the mark set, raises
:class:`SignalInterrupt` at once instead of only raising its flag: Python runs a
handler between two bytecodes of a busy loop and when a ``sleep`` is interrupted, so
the raise ends either. The loop turns that raise into a stop at the period it hit
(the periods before it are whole), as if the flag had been polled there.

:class:`SignalInterrupt` is the only ``KeyboardInterrupt`` that means a signal: a
``KeyboardInterrupt`` or ``SystemExit`` that user code raises itself is that code's
failure, never the command's (:func:`is_signal`). No imports: this module is on the
path of every start-up (the CLI's handler uses it).
"""

from __future__ import annotations


class SignalInterrupt(KeyboardInterrupt):
    """Raised by the CLI's signal handler. ``first``: the first signal of the command
    (a request to stop, raised because user code was running), else a later one (give
    up at once)."""

    #: The time (s) of the control period it interrupted, set by the loop (None: before it).
    t: float | None = None

    def __init__(self, signum: int, first: bool) -> None:
        super().__init__(f"signal {signum}")
        self.signum = signum
        self.first = first


class _Marker:
    """How many calls into user code are under way in this thread of control."""

    __slots__ = ("depth",)

    def __init__(self) -> None:
        self.depth = 0

    def __enter__(self) -> None:
        self.depth += 1

    def __exit__(self, *exc: object) -> None:
        self.depth -= 1

    def __bool__(self) -> bool:
        return self.depth > 0


#: ``with USER_CODE: controller.step(...)``; true while user code runs.
USER_CODE = _Marker()
_no_terminal = False  # a supervised child (a process group of its own): no Ctrl-C comes


def no_terminal() -> None:
    """Say that no terminal's Ctrl-C reaches this process (a study's supervised child,
    a process group of its own): any ``KeyboardInterrupt`` is then user code's."""
    global _no_terminal
    _no_terminal = True


def is_signal(exc: BaseException) -> bool:
    """True if ``exc`` stands for a real signal, not for user code's own raise: a
    :class:`SignalInterrupt`, or a ``KeyboardInterrupt`` raised by Python's own SIGINT
    handler (no CLI handler installed: a library caller's Ctrl-C)."""
    if isinstance(exc, SignalInterrupt):
        return True
    if isinstance(exc, KeyboardInterrupt) and not _no_terminal:
        import signal

        return signal.getsignal(signal.SIGINT) is signal.default_int_handler
    return False
