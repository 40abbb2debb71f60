"""The run metadata of an MCAP log: the ``heli-mj`` record with versions and git revision.

:class:`~heli_mj.records.mcap.writer.RunLogger` writes :func:`default_metadata` as the
metadata record :data:`METADATA_NAME` when it opens, so that even a file whose run was
interrupted says which code, libraries and settings produced it.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import platform
import re
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["METADATA_NAME", "default_metadata", "package_version"]

METADATA_NAME = "heli-mj"
"""Name of the metadata record that :func:`default_metadata` fills."""


def package_version() -> str:
    """``heli_mj.__version__``, else the installed distribution's version."""
    version = getattr(importlib.import_module("heli_mj"), "__version__", None)
    if version:
        return str(version)
    try:
        return importlib.metadata.version("heli-mj")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _git_revision() -> str:
    """``git rev-parse HEAD`` of the checkout holding this package, else ``"unknown"``."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    rev = out.stdout.strip()
    if not re.fullmatch(r"[0-9a-f]{40}", rev):
        return "unknown"
    try:  # a run from a modified checkout says so
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        dirty = ""
    return rev + ("-dirty" if dirty else "")


def default_metadata(**extra: Any) -> dict[str, str]:
    """The ``heli-mj`` metadata record: versions, git revision and the run's own keys.

    Args:
        **extra: Run-specific entries such as ``seed``, ``plant``, ``case``, ``design``;
            values are converted with ``str`` (they override the defaults).

    Returns:
        String-to-string mapping with ``heli_mj_version``, ``mujoco_version``,
        ``numpy_version``, ``python_version``, ``git_revision`` (``"unknown"`` outside a
        git checkout), ``seed``, ``plant``, ``case``, ``design`` (``"unknown"`` unless
        given) and every key of ``extra``.
    """
    try:
        import mujoco

        mujoco_version = mujoco.__version__
    except ImportError:  # pragma: no cover - mujoco is a dependency
        mujoco_version = "unavailable"
    meta = {
        "heli_mj_version": package_version(),
        "mujoco_version": mujoco_version,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "git_revision": _git_revision(),
        "seed": "unknown",
        "plant": "unknown",
        "case": "unknown",
        "design": "unknown",
    }
    meta.update({str(k): str(v) for k, v in extra.items()})
    return meta
