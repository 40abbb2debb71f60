"""The errors of a study: a file or option that cannot run, and work that failed under it.

:class:`StudyError` is bad input (the CLI's exit 2), :class:`StudyFailure` a failure of
the work or the machine (exit 1). :class:`BadField` is raised while a study file is
read, naming the field at fault; the reader turns it into a :class:`StudyError` that
names the file too.
"""

from __future__ import annotations

from heli_mj.errors import InputError, WorkFailure
from heli_mj.settings import ConfigError


class StudyError(ConfigError):
    """A study file, folder or option that cannot run (one-line message)."""


class StudyFailure(RuntimeError, WorkFailure):
    """The work or the machine failed under a study (one line; the CLI's exit 1): a
    worker process died, the scheduler was lost, the store could not be written. What
    was stored is kept and a rerun resumes."""


class BadField(InputError):
    """One field of a study file is wrong: ``where`` (e.g. ``vary.params.K_f``) and why."""

    def __init__(self, where: str, problem: str) -> None:
        super().__init__(f"{where}: {problem}")
