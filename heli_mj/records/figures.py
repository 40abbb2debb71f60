"""The one way this project makes a figure: Matplotlib on Agg, fixed layouts, cheap lines.

:func:`pyplot` selects the Agg backend (files only, no display) once and returns
``matplotlib.pyplot``; Matplotlib is imported on its first call, not when this module is
imported, so a run without plots imports none of it. The rest is the scaffold of the run
figures (:mod:`heli_mj.records.plots`): every line reduced to the minimum and maximum of each
of about 1000 bins (:func:`envelope`, so no spike is lost at the figure's resolution), a
layout fixed rather than computed (:func:`new_figure`; ``tight_layout`` drew every figure
twice), the legend in a column of its own, fault markers as vertical lines, and PNGs
written atomically.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np

from heli_mj.records.fault_markers import FaultMarker
from heli_mj.records.files import atomic_file

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

__all__ = [
    "BINS",
    "DPI",
    "STOP_STYLE",
    "LineStyle",
    "draw_markers",
    "envelope",
    "focus_after_transient",
    "new_figure",
    "padded_limits",
    "plot_envelope",
    "pyplot",
    "save_png",
    "side_legend",
]

BINS = 1000
"""Bins per line for :func:`envelope`: more than the pixel columns of any panel here."""
DPI = 100


@functools.cache
def pyplot() -> ModuleType:
    """``matplotlib.pyplot`` with the Agg backend, selected on the first call."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


class LineStyle(TypedDict, total=False):
    """Keyword arguments of a line (``plot``, ``axhline``, ``axvline``)."""

    color: str
    ls: str | tuple[int, tuple[int, int]]
    lw: float
    alpha: float


_MARKER_STYLE: dict[str, LineStyle] = {
    "onset": LineStyle(color="tab:red", ls="--", lw=0.9),
    "switch": LineStyle(color="tab:purple", ls=":", lw=1.1),
    "end": LineStyle(color="tab:green", ls="-.", lw=0.9),
}
STOP_STYLE = LineStyle(color="k", lw=0.7, ls="-.", alpha=0.55)
"""Mechanical stops and saturation limits."""


def envelope(t: np.ndarray, y: np.ndarray, bins: int = BINS) -> tuple[np.ndarray, np.ndarray]:
    """Reduce a long series for drawing: the minimum and the maximum of each bin.

    The samples are cut into ``bins`` runs of consecutive indices (lengths differing by
    at most one); each run keeps its smallest and largest value, in time order, so the
    drawn line covers exactly the range the full series covers in that run and a
    one-sample spike survives. NaN is ignored unless a whole run is NaN (then it stays,
    and the line has a gap there).

    Args:
        t: Times, shape ``(n,)``.
        y: Values, shape ``(n,)``.
        bins: Number of runs; series of at most ``2 * bins`` samples are returned whole.

    Returns:
        ``(t, y)`` of at most ``2 * bins`` samples, a subsequence of the input.
    """
    t, y = np.asarray(t), np.asarray(y)
    n = y.shape[0]
    if t.shape != y.shape or y.ndim != 1:
        raise ValueError(f"t and y: expected the same shape (n,), found {t.shape} and {y.shape}")
    if n <= 2 * bins:
        return t, y
    edges = np.linspace(0, n, bins + 1).astype(np.int64)
    width = int(np.max(np.diff(edges)))
    idx = edges[:-1, None] + np.arange(width)[None, :]
    inside = idx < edges[1:, None]
    idx = np.minimum(idx, n - 1)
    values = y[idx]
    nan = np.isnan(values) | ~inside
    lo = np.argmin(np.where(nan, np.inf, values), axis=1)
    hi = np.argmax(np.where(nan, -np.inf, values), axis=1)
    rows = np.arange(bins)
    picks = np.sort(np.column_stack([idx[rows, lo], idx[rows, hi]]), axis=1).ravel()
    return t[picks], y[picks]


def plot_envelope(ax: Axes, t: np.ndarray, y: np.ndarray, **kw: Any) -> Line2D:
    """``ax.plot`` of the :func:`envelope` of ``(t, y)``."""
    td, yd = envelope(t, y)
    return ax.plot(td, yd, **kw)[0]


def draw_markers(
    axes: Sequence[Axes], markers: list[FaultMarker], t_from: float = -math.inf
) -> list[Line2D]:
    """Vertical lines for the markers on every axis; one legend entry per kind, with the
    times and motors (``fault onset: 0 s front, back``)."""
    lines: dict[str, Line2D] = {}
    said: dict[str, list[str]] = {}
    for mk in markers:
        if mk.t < t_from:
            continue
        for ax in axes:
            lines.setdefault(mk.kind, ax.axvline(mk.t, **_MARKER_STYLE[mk.kind]))
        said.setdefault(mk.kind, []).append(f"{mk.t:.4g} s {', '.join(mk.motors)}")
    for kind, line in lines.items():
        times = said[kind][:3] + (["..."] if len(said[kind]) > 3 else [])
        line.set_label(f"fault {kind}: " + "\n    ".join(times))
    return [lines[k] for k in ("onset", "switch", "end") if k in lines]


def new_figure(
    rows: int,
    *,
    width: float = 10.0,
    height: float = 6.0,
    height_ratios: Sequence[float] | None = None,
    side: Sequence[tuple[int, int]] = (),
) -> tuple[Figure, list[Axes], list[Axes]]:
    """A figure with fixed margins and a column on the right for the legend.

    ``rows`` panels on the left share their time axis; ``side`` adds a narrower
    column of panels spanning the given ``(first, end)`` rows (sharing their own).

    Returns:
        The figure, the left panels and the side panels.
    """
    from matplotlib.ticker import MaxNLocator

    fig = pyplot().figure(figsize=(width, height), dpi=DPI)
    grid = fig.add_gridspec(
        rows,
        2 if side else 1,
        left=0.08,
        right=0.76,
        top=0.91,
        bottom=0.085,
        hspace=0.32,
        wspace=0.22,
        height_ratios=height_ratios,
        width_ratios=[2.3, 1.0] if side else None,
    )
    columns: list[list[Axes]] = []
    for col, spans in enumerate(([(r, r + 1) for r in range(rows)], list(side))):
        panels: list[Axes] = []
        for first, end in spans:
            ax = fig.add_subplot(grid[first:end, col], sharex=panels[0] if panels else None)
            # Few ticks: each one is a handful of artists, and ticks are most of a
            # figure's cost.
            ax.xaxis.set_major_locator(MaxNLocator(5 if col == 0 else 4))
            ax.yaxis.set_major_locator(MaxNLocator(5 if col == 0 else 4))
            ax.grid(alpha=0.3)
            panels.append(ax)
        for ax in panels[:-1]:
            ax.tick_params(labelbottom=False)
        if panels:
            panels[-1].set_xlabel("time (s)")
        columns.append(panels)
    return fig, columns[0], columns[1]


def side_legend(fig: Figure, handles: list[Any], title: str | None = None) -> None:
    """The figure's legend in the right-hand column (it never covers data)."""
    seen: dict[str, Any] = {}
    for h in handles:
        label = h.get_label()
        if label and not label.startswith("_"):
            seen.setdefault(label, h)
    fig.legend(
        list(seen.values()),
        list(seen),
        loc="upper left",
        bbox_to_anchor=(0.775, 0.91),
        fontsize=8,
        frameon=False,
        title=title,
        title_fontsize=8,
        alignment="left",
    )


def save_png(fig: Figure, path: Path, *, dpi: int = DPI, compress_level: int | None = 1) -> Path:
    """Write ``fig`` to ``path`` as PNG (atomically) and close it.

    ``compress_level``: zlib's level; the run figures' 1 is a third faster than the
    default 6, files 6-11 % larger; None: Matplotlib's default. Written under a temporary
    name and renamed, so no partial PNG ever sits under the final name."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    extra: dict[str, Any] = {}
    if compress_level is not None:
        extra["pil_kwargs"] = {"compress_level": compress_level}
    try:
        with atomic_file(path) as f:
            fig.savefig(f, format="png", dpi=dpi, **extra)
    finally:
        pyplot().close(fig)
    return path


def padded_limits(
    values: list[np.ndarray], pad: float = 0.15, floor: float = 1e-6
) -> tuple[float, float] | None:
    """Limits around the finite values of ``values``, widened by ``pad`` of their span
    (at least ``floor``); None when there is no finite value."""
    finite = [v[np.isfinite(v)] for v in values if v.size]
    finite = [v for v in finite if v.size]
    if not finite:
        return None
    lo, hi = min(float(v.min()) for v in finite), max(float(v.max()) for v in finite)
    span = max(hi - lo, floor)
    return lo - pad * span, hi + pad * span


def focus_after_transient(
    ax: Axes, series: list[np.ndarray], times: list[np.ndarray], after: float = 1.0
) -> None:
    """Scale the y axis to the signals after the start-up transient (saturation at start
    can make f0 reach tens of volts for a fraction of a second); say so when clipped."""
    lo, hi, full_lo, full_hi = np.inf, -np.inf, np.inf, -np.inf
    for y in series:
        y = y[np.isfinite(y)] if y.size else y
        if y.size == 0:
            continue
        full_lo, full_hi = min(full_lo, y.min()), max(full_hi, y.max())
    for y, t in zip(series, times, strict=True):
        late = y[(t >= after) & np.isfinite(y)]
        if late.size:
            lo, hi = min(lo, late.min()), max(hi, late.max())
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return
    pad = max(0.5, 0.15 * (hi - lo))
    if full_lo < lo - pad or full_hi > hi + pad:
        ax.set_ylim(lo - pad, hi + pad)
        ax.text(
            0.99,
            0.03,
            f"t < {after:g} s transient off scale",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.4",
        )
