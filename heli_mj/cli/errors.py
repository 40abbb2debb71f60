"""The exit code and the one line of an error, decided without importing anything heavy.

The error handler is the last code a failing command runs, often because the machine is
short of something (memory under ``ulimit -v``, a full disk): it must not import cvxpy,
scipy or MuJoCo to learn what an exception is. So exceptions are recognised by the
names of their classes (``module.Class`` along the MRO), not by ``isinstance`` against
imported classes; subclasses are recognised through their bases.

====  ==========================================================================
exit  errors
====  ==========================================================================
1     the work or the machine failed: a synthesis, a render, a worker or scheduler
      lost, the study store failing to write (full disk, locked), out of memory,
      any other OS error while writing
2     bad input: usage, settings, scenario, gains, a controller that cannot run, a
      study file or folder, an output that cannot be written (read-only, no
      permission, not a folder)
====  ==========================================================================
"""

from __future__ import annotations

import errno

EXIT_FAILURE, EXIT_USAGE = 1, 2

#: bad input (exit 2), with the prefix of its line
_USAGE = {
    "heli_mj.cli.parser.UsageError": "",
    "heli_mj.settings.ConfigError": "heli-mj: error: ",
    "heli_mj_controllers.faults.ScenarioError": "heli-mj: error: ",
    "heli_mj_controllers.gains.GainsError": "heli-mj: error: ",
    "heli_mj.loop.controller.ControllerError": "heli-mj: error: ",
    "heli_mj.identify.errors.IdentifyError": "heli-mj: error: ",
    "heli_mj.plants.presets.PresetError": "heli-mj: error: ",
}
#: failures of the work or the machine (exit 1), with the prefix of their line
_FAILURE = {
    "heli_mj.jobs.study.errors.StudyFailure": "heli-mj: error: ",
    "heli_mj_controllers.synthesis.SynthesisError": "heli-mj: synthesis failed: ",
    "heli_mj.records.video.RenderError": "heli-mj: error: ",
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
    for name in _names(exc):
        if name in _USAGE:
            return EXIT_USAGE, one_line(f"{_USAGE[name]}{exc}")
        if name in _FAILURE:
            return EXIT_FAILURE, one_line(f"{_FAILURE[name]}{exc}")
        if name.startswith("sqlite3."):
            return EXIT_FAILURE, one_line(
                f"heli-mj: error: the study store failed: {exc}; "
                "what was stored is kept, rerun to resume"
            )
    if isinstance(exc, OSError):
        if exc.errno == errno.ENOSPC:
            return EXIT_FAILURE, one_line(
                f"heli-mj: error: the disk is full (writing "
                f"{exc.filename or 'an output'}); free space and "
                "rerun"
            )
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOTDIR, errno.EISDIR):
            return EXIT_USAGE, one_line(
                f"heli-mj: error: cannot write {exc.filename or 'output'}: {exc.strerror}"
            )
        return EXIT_FAILURE, one_line(
            f"heli-mj: error: {exc.strerror or exc}: {exc.filename or ''}"
        )
    if isinstance(exc, MemoryError):
        return EXIT_FAILURE, "heli-mj: error: out of memory (a shorter run or fewer workers)"
    if isinstance(exc, RuntimeError) and "can't start new thread" in str(exc):
        return EXIT_FAILURE, (
            "heli-mj: error: out of memory or threads (cannot start a "
            "thread; a limit such as ulimit -v or -u?)"
        )
    return EXIT_FAILURE, one_line(f"heli-mj: unexpected error: {type(exc).__name__}: {exc}")


def one_line(text: str) -> str:
    return " ".join(text.split())
