"""The one base of heli-mj's errors, its two families, and an error as one line.

Every public exception type of ``heli_mj`` derives from :class:`HeliMjError` through
one of two families, which is how the command line decides its exit code
(``heli_mj/cli/errors.py``):

- :class:`InputError`: bad input (a setting, a file, a scenario, a rig, a controller
  that cannot run, an output folder); the user can fix it and rerun.
- :class:`WorkFailure`: the work itself failed (a study with no store, a render, a
  scheduler lost); the input was fine.

Each type keeps the name and module it always had and its standard base
(``ValueError``, ``RuntimeError``), so ``except ValueError`` still catches a bad
setting. ``heli_mj_controllers`` cannot import heli_mj: its types
(``ScenarioError``, ``GainsError``, ``SynthesisError``) stay outside this tree and the
command line names them. Stop signals that never leave their job
(``heli_mj.identify.fit.FitStopped``, ``heli_mj.jobs.falsify.engine.Interrupted``) are
not errors and do not derive from here.

This module imports nothing: the error handler of a failing command (often short of
memory) imports it at no cost.
"""

from __future__ import annotations

__all__ = ["HeliMjError", "InputError", "WorkFailure", "one_line"]


class HeliMjError(Exception):
    """The base of every public heli-mj error; raise one of its two families."""


class InputError(HeliMjError):
    """Bad input: the user can fix it (the command line exits 2)."""


class WorkFailure(HeliMjError):
    """The work or the machine failed on good input (the command line exits 1)."""


def one_line(exc: BaseException, *, limit: int = 300, with_type: bool = True) -> str:
    """``exc`` as one line: ``Type: message`` (``with_type``) with its whitespace folded,
    ``(no message)`` for an empty one, cut to ``limit`` characters (ending ``...``)."""
    text = " ".join(str(exc).split()) or "(no message)"
    if with_type:
        text = f"{type(exc).__name__}: {text}"
    return text if len(text) <= limit else text[: limit - 3] + "..."
