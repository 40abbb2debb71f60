"""The report scaffold of the searches: numbers as text, the Markdown and JSON files, figures.

Falsify, boundary and sensitivity each write ``<stem>.md``, ``<stem>.json`` and
``<stem>.png`` into their search folder around the same structure: a title, a list of
what was searched and how many runs it took, tables per design, the figure. What they
share lives here, once: :func:`fmt` (a number as the reports write it), :func:`box_text` (the
searched box), :func:`write_files` (the Markdown and JSON files, each written atomically)
and :func:`use_agg` (matplotlib on its file-only backend).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.records.files import atomic_write


def fmt(v: float | None, digits: int = 4, missing: str = "n/a") -> str:
    """``v`` to ``digits`` significant digits; ``missing`` for None or NaN, ``+inf``/``-inf``."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return missing
    if isinstance(v, float) and math.isinf(v):
        return "+inf" if v > 0 else "-inf"
    return f"{v:.{digits}g}"


def fixed(v: float, decimals: int = 3) -> str:
    """``v`` with ``decimals`` decimals (an index in [0, 1]); ``-`` when not finite."""
    return "-" if not math.isfinite(v) else f"{v:.{decimals}f}"


def box_text(space: Sequence[Mapping[str, Any]], log_scale: bool = False) -> str:
    """The box of a search (``SearchResult.space``): ```name` in [lo, hi]`` per variable,
    ``(x base value)`` on a relative one and, with ``log_scale``, ``, log scale`` on a log axis."""
    parts = []
    for d in space:
        rel = " (x base value)" if d["relative"] else ""
        scale = ", log scale" if log_scale and d["log"] else ""
        parts.append(f"`{d['name']}` in [{fmt(d['lo'])}, {fmt(d['hi'])}]{rel}{scale}")
    return "; ".join(parts)


def json_default(v: Any) -> Any:
    """What :func:`json.dumps` cannot write itself: numpy scalars and arrays."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(type(v).__name__)


def write_files(
    out: Path, stem: str, lines: Sequence[str], data: Mapping[str, Any]
) -> tuple[Path, Path]:
    """``out/<stem>.md`` (one line per item of ``lines``) and ``out/<stem>.json``
    (``data``, NaN written as ``NaN``); each written atomically. Returns both paths."""
    md = atomic_write(out / f"{stem}.md", "\n".join(lines) + "\n")
    js = atomic_write(out / f"{stem}.json", json.dumps(data, indent=1, default=json_default) + "\n")
    return md, js


def use_agg() -> None:
    """Put matplotlib on its Agg backend (files only: no display is needed), before pyplot."""
    import matplotlib

    matplotlib.use("Agg")
