"""The report scaffold of the searches: numbers as text, the Markdown and JSON files, figures.

Falsify, boundary and sensitivity each write ``<stem>.md``, ``<stem>.json`` and
``<stem>.png`` into their search folder around the same structure: a title, a list of
what was searched and how many runs it took, tables per design, the figure. What they
share lives here, once: :func:`fmt` (a number as the reports write it), :func:`box_text` (the
searched box), :func:`write_files` (the Markdown and JSON files, each written atomically)
and the figures' frame: :func:`panels` (a row of axes, one per design), :func:`box_axes`
(a panel's axes over the box) and :func:`save` (the title and the PNG file).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from heli_mj.records.files import atomic_write

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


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


def panels(n: int, figsize: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    """A figure of ``figsize`` (inches) with a row of ``n`` axes (``axes[0, i]``), laid
    out by matplotlib (constrained layout)."""
    from heli_mj.records.figures import pyplot

    fig, axes = pyplot().subplots(1, n, figsize=figsize, squeeze=False, layout="constrained")
    return fig, axes


@dataclass(frozen=True)
class BoxAxis:
    """One varied quantity as an axis of a panel: its range (as written), its scale, its label."""

    lo: float
    hi: float
    log: bool
    label: str

    @classmethod
    def of(cls, d: Mapping[str, Any], relative: str = " (x base value)") -> BoxAxis:
        """The axis of one variable of ``SearchResult.space``; ``relative`` follows the name
        of a variable given as a multiple of its base value."""
        return cls(
            d["lo"], d["hi"], bool(d["log"]), d["name"] + (relative if d["relative"] else "")
        )


def box_axes(ax: Axes, x: BoxAxis, y: BoxAxis | None = None) -> None:
    """Set the x (and y) axis of ``ax`` to the box: range, log scale on a log axis, label."""
    ax.set_xlim(x.lo, x.hi)
    if x.log:
        ax.set_xscale("log")
    ax.set_xlabel(x.label)
    if y is not None:
        ax.set_ylim(y.lo, y.hi)
        if y.log:
            ax.set_yscale("log")
        ax.set_ylabel(y.label)


def save(fig: Figure, path: Path, title: str | None = None) -> Path:
    """``fig`` (with ``title`` above its panels, if given) as the PNG ``path``; closed."""
    from heli_mj.jobs.study.figures import save_figure

    if title is not None:
        fig.suptitle(title)
    return save_figure(fig, path)
