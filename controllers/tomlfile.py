"""Reading the project's input files (TOML scenarios and studies, JSON gains and configs).

Every reader refuses, with one line naming the file, what is not a regular file of a
sane size (a FIFO would block, ``/dev/zero`` would fill memory), text that is not
UTF-8, syntax errors and nesting deeper than any heli-mj file has.
"""

from __future__ import annotations

import json
import os
import stat
import tomllib
from pathlib import Path
from typing import Any

MAX_BYTES = 4 * 1024 * 1024  # no heli-mj input file comes near this
MAX_DEPTH = 32  # tables in tables, lists in lists


def read_text(
    path: str | Path, kind: str, error: type[Exception], max_bytes: int = MAX_BYTES
) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``, else ``error`` (one line)."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{path}: {kind} file not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {kind} file: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path}: is a folder, not a {kind} file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: is not a regular file (a pipe or device?); give a {kind} file")
    if st.st_size > max_bytes:
        raise error(
            f"{path}: {st.st_size} bytes is too large for a {kind} file (limit {max_bytes} bytes)"
        )
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read the {kind} file: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise error(f"{path}: too large for a {kind} file (limit {max_bytes} bytes)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{path}: is not a text file (not UTF-8); give a {kind} file") from None


def _depth(obj: Any, limit: int = MAX_DEPTH) -> int:
    """Nesting depth of lists and tables, counted up to ``limit + 1`` (iteratively)."""
    deepest = 0
    stack = [(obj, 0)]
    while stack:
        item, d = stack.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, d + 1)
            if deepest > limit:
                return deepest
            stack.extend((v, d + 1) for v in (item.values() if isinstance(item, dict) else item))
    return deepest


def read_toml(path: str | Path, kind: str, error: type[Exception]) -> tuple[dict[str, Any], str]:
    """The table and the text of a TOML file (see the module docstring)."""
    path = Path(path)
    text = read_text(path, kind, error)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: TOML syntax error: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise error(f"{path}: nested deeper than any {kind} file (limit {MAX_DEPTH})") from None
    if _depth(data) > MAX_DEPTH:
        raise error(f"{path}: nested deeper than any {kind} file (limit {MAX_DEPTH})")
    return data, text


def read_json(path: str | Path, kind: str, error: type[Exception]) -> Any:
    """The value of a JSON file (see the module docstring)."""
    path = Path(path)
    text = read_text(path, kind, error)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise error(f"{path}: nested deeper than any {kind} file (limit {MAX_DEPTH})") from None
    if _depth(data) > MAX_DEPTH:
        raise error(f"{path}: nested deeper than any {kind} file (limit {MAX_DEPTH})")
    return data
