"""Compile the pure functions of this package with numba when it is installed.

The controller mathematics (NUIO, SMC law, fault table, saturation) is written in the
subset of Python that ``numba.njit`` compiles: scalars, explicit loops over small
fixed sizes, ``math``, no objects and no exceptions. :func:`jit` compiles such a
function lazily on its first call (and caches the machine code on disk); the
original Python function stays available as ``fn.py_func`` for tests and readers.
Without numba the functions run as plain Python, with the same results.

The modules under mutation testing (``docs/testing.md``) declare a compiled function
as a plain ``def f(...)`` followed by ``f = jit(f)`` rather than with ``@jit``: the
mutation tester skips decorated functions. Both forms compile the same function.
Under ``NUMBA_DISABLE_JIT=1`` (numba's own switch, which the mutation run uses)
numba hands the Python function back; :func:`jit` then gives it ``py_func`` too, so
every caller sees the same interface.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

# numba is a dependency of heli-mj; controllers/ alone also works without it. Held as a
# plain module: numba's own annotations declare no ``config`` attributes and no ``njit``
# overload for the keywords used below.
_numba: ModuleType | None
try:
    import numba

    _numba = numba
except ImportError:  # pragma: no cover - exercised only without numba
    _numba = None

# Compiled functions inline their callees, but numba's cache checks only the file of
# the function itself: a changed callee in another file would load stale machine code.
# So the cache lives in a folder named after the source of every module that holds
# compiled code; a change anywhere gives a fresh folder.
_COMPILED_SOURCES = (
    "controllers",
    "heli_mj/plants",
    "heli_mj/sensing",
    "heli_mj/actuation",
    "heli_mj/tasks",
    "heli_mj/loop",
)


def source_digest() -> str:
    """sha256[:16] of the modules that hold compiled code (see above)."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256(str(getattr(_numba, "__version__", "")).encode())
    for folder in _COMPILED_SOURCES:
        for path in sorted((root / folder).glob("*.py")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where numba keeps heli-mj's compiled code (under ``NUMBA_CACHE_DIR`` if set)."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "heli-mj", "numba"
    )
    return Path(base) / source_digest()


if _numba is not None:
    _numba.config.CACHE_DIR = str(cache_dir())


def jit(fn: F) -> F:
    """``numba.njit(cache=True)(fn)``, or ``fn`` itself (with ``py_func = fn``) without numba.

    Compiled callers inline the function (``inline="always"``): a controller sample is
    a handful of tiny functions, and calls between separately compiled functions
    cost more than their arithmetic.
    """
    return _compile(fn, "always")


def stage(fn: F) -> F:
    """Like :func:`jit` but not inlined: a loop stage, called once per period."""
    return _compile(fn, "never")


def _compile(fn: F, inline: str) -> F:
    if _numba is None:  # pragma: no cover
        setattr(fn, "py_func", fn)  # noqa: B010 - a function has no declared py_func
        return fn
    compiled: F = _numba.njit(cache=True, inline=inline, error_model="numpy")(fn)
    if compiled is fn:  # NUMBA_DISABLE_JIT=1: numba returns the function itself
        setattr(fn, "py_func", fn)  # noqa: B010 - a function has no declared py_func
    return compiled


def disabled() -> bool:
    """Whether compiled functions run as Python (no numba, or ``NUMBA_DISABLE_JIT=1``)."""
    return _numba is None or bool(_numba.config.DISABLE_JIT)
