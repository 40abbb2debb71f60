"""The exit code and the one line of an error, decided without importing anything heavy.

The error handler is the last code a failing command runs, often because the machine is
short of something (memory under ``ulimit -v``, a full disk): it must not import cvxpy,
scipy or MuJoCo to learn what an exception is. heli-mj's own errors are told by their
family (:mod:`heli_mj.errors`, which imports nothing); those of
``heli_mj_controllers``, which cannot derive from it, by the names of their classes
(``module.Class`` along the MRO, so subclasses are recognised through their bases).

====  ==========================================================================
exit  errors
====  ==========================================================================
1     the work or the machine failed (:class:`~heli_mj.errors.WorkFailure`): a
      synthesis, a render, a worker or scheduler lost, the study store failing to
      write (full disk, locked), out of memory, any other OS error while writing
2     bad input (:class:`~heli_mj.errors.InputError`): usage, settings, scenario,
      gains, a controller that cannot run, a study file or folder, an output that
      cannot be written (read-only, no permission, not a folder)
====  ==========================================================================
"""

from __future__ import annotations

import errno

from heli_mj.errors import InputError, WorkFailure

EXIT_FAILURE, EXIT_USAGE = 1, 2

#: the prefix of the line of an error of heli-mj (a :class:`UsageError` brings its own)
_PREFIX = "heli-mj: error: "


class UsageError(InputError):
    """Bad command-line input (exit 2); its text is the whole line (``heli-mj ...: ``)."""


#: the errors of heli_mj_controllers: bad input (exit 2), with the prefix of their line
_USAGE = {
    "heli_mj_controllers.faults.ScenarioError": _PREFIX,
    "heli_mj_controllers.gains.GainsError": _PREFIX,
}
#: the errors of heli_mj_controllers: failures of the work (exit 1), with their prefix
_FAILURE = {
    "heli_mj_controllers.synthesis.SynthesisError": "heli-mj: synthesis failed: ",
}


def _names(exc: BaseException) -> list[str]:
    return [f"{c.__module__}.{c.__qualname__}" for c in type(exc).__mro__]


def classify(exc: BaseException) -> tuple[int, str]:
    """The exit code and the one line of ``exc``; never raises."""
    try:
        return _classify(exc)
    except Exception:  # noqa: BLE001 - the handler itself must not fail
        return EXIT_FAILURE, f"heli-mj: unexpected error: {type(exc).__name__}"


def _classify(exc: BaseException) -> tuple[int, str]:
    if isinstance(exc, UsageError):
        return EXIT_USAGE, _fold(str(exc))
    if isinstance(exc, InputError):
        return EXIT_USAGE, _fold(f"{_PREFIX}{exc}")
    if isinstance(exc, WorkFailure):
        return EXIT_FAILURE, _fold(f"{_PREFIX}{exc}")
    for name in _names(exc):
        if name in _USAGE:
            return EXIT_USAGE, _fold(f"{_USAGE[name]}{exc}")
        if name in _FAILURE:
            return EXIT_FAILURE, _fold(f"{_FAILURE[name]}{exc}")
        if name.startswith("sqlite3."):
            return EXIT_FAILURE, _fold(
                f"heli-mj: error: the study store failed: {exc}; "
                "what was stored is kept, rerun to resume"
            )
    if isinstance(exc, OSError):
        if exc.errno == errno.ENOSPC:
            return EXIT_FAILURE, _fold(
                f"heli-mj: error: the disk is full (writing "
                f"{exc.filename or 'an output'}); free space and "
                "rerun"
            )
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOTDIR, errno.EISDIR):
            return EXIT_USAGE, _fold(
                f"heli-mj: error: cannot write {exc.filename or 'output'}: {exc.strerror}"
            )
        return EXIT_FAILURE, _fold(f"heli-mj: error: {exc.strerror or exc}: {exc.filename or ''}")
    if isinstance(exc, MemoryError):
        return EXIT_FAILURE, "heli-mj: error: out of memory (a shorter run or fewer workers)"
    if isinstance(exc, RuntimeError) and "can't start new thread" in str(exc):
        return EXIT_FAILURE, (
            "heli-mj: error: out of memory or threads (cannot start a "
            "thread; a limit such as ulimit -v or -u?)"
        )
    return EXIT_FAILURE, _fold(f"heli-mj: unexpected error: {type(exc).__name__}: {exc}")


def _fold(text: str) -> str:
    """``text`` on one line (its whitespace folded)."""
    return " ".join(text.split())
