"""Figures in the manner of the paper's Figs. 4-8: angles, control effort, fault estimates.

Each figure function takes ``{label: Trajectory}`` so that designs (or plants) overlay
on one figure, and writes a PNG; :func:`plot_run` writes the standard figures of one
run. What each figure shows:

* angles: elevation and pitch with the mechanical stops, the reference when it is not
  zero, the fault markers, and optionally a zoom on the settled part (its own scale:
  a 0.1 deg residual is invisible on the +-30 deg scale of the stops) and the
  difference from a reference trajectory (``MuJoCo - analytic``).
* efforts: per motor the controller's command ``u_ctrl``, the command after the
  command path ``u0`` (where it differs), the actuator input ``v = u0 + fa`` and the
  applied input ``u = sat(v)``, with the saturation limits: a compensated fault shows
  as a command that moves against the fault while the applied input stays.
* fault estimates: the composite fault ``f0 = u - u0`` (the actuator fault plus what
  saturation takes off, eqs. (2)/(4)), its estimate ``f_hat`` and the actuator fault.
* travel (runs with a travel reference, the lab's task): travel and its reference, and
  the travel error.

Fault markers (vertical lines: onset, switch, end) come from the run's scenario
(:func:`fault_markers`) or, without one, from where the recorded fault becomes
nonzero and zero again (:func:`markers_from_faults`).

Drawing is kept cheap (a run has 20 000 rows per signal): every line is reduced to
the minimum and maximum of each of about 1000 bins (:func:`envelope`, so no spike is
lost at the figure's resolution), the layout is fixed rather than computed
(``tight_layout`` drew every figure twice), and Matplotlib runs with the Agg backend.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from heli_mj.records.fault_state import fault_episodes  # noqa: E402
from heli_mj.records.files import atomic_file  # noqa: E402
from heli_mj.records.trajectory import MOTORS, Trajectory  # noqa: E402
from heli_mj_controllers.params import NOMINAL, HeliParams  # noqa: E402

__all__ = [
    "FaultMarker",
    "envelope",
    "fault_episodes",
    "fault_markers",
    "markers_from_faults",
    "plot_angles",
    "plot_efforts",
    "plot_fault_estimates",
    "plot_run",
]

STYLES = {
    "nominal": dict(color="tab:gray", ls=":"),
    "separated": dict(color="tab:orange", ls="--"),
    "integrated": dict(color="tab:blue", ls="-"),
    "analytic": dict(color="tab:gray", ls="--"),
    "mujoco": dict(color="tab:blue", ls="-"),
}
BINS = 1000
"""Bins per line for :func:`envelope`: more than the pixel columns of any panel here."""
DPI = 100
ZOOM_FROM_S = 5.0
"""Default start of the zoom on the settled part (the paper's metrics start there)."""

_MARKER_STYLE = {
    "onset": dict(color="tab:red", ls="--", lw=0.9),
    "switch": dict(color="tab:purple", ls=":", lw=1.1),
    "end": dict(color="tab:green", ls="-.", lw=0.9),
}
_STOP_STYLE = dict(color="k", lw=0.7, ls="-.", alpha=0.55)


def _style(label: str, i: int) -> dict:
    for key, style in STYLES.items():
        if label.startswith(key):
            return style
    return dict(color=f"C{i}", ls="-")


# --------------------------------------------------------------------------- helpers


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


@dataclass(frozen=True)
class FaultMarker:
    """A moment where the fault state of one or more motors changes.

    Attributes:
        t: Time, s.
        kind: ``"onset"`` (a healthy motor becomes faulty), ``"switch"`` (a faulty
            motor's fault changes: one component ends or starts while another is
            active) or ``"end"`` (a faulty motor becomes healthy).
        motors: The motors concerned, ``("front",)``, ``("back",)`` or both.
    """

    t: float
    kind: str
    motors: tuple[str, ...]

    @property
    def label(self) -> str:
        return f"fault {self.kind}"


def _group(events: list[tuple[float, str, int]]) -> list[FaultMarker]:
    """``(t, kind, motor)`` events -> markers, one per time and kind, motors in order."""
    grouped: dict[tuple[float, str], set[int]] = {}
    for t, kind, motor in events:
        grouped.setdefault((round(t, 9), kind), set()).add(motor)
    order = {"end": 0, "switch": 1, "onset": 2}
    return [
        FaultMarker(t, kind, tuple(MOTORS[m] for m in sorted(motors)))
        for (t, kind), motors in sorted(grouped.items(), key=lambda kv: (kv[0][0], order[kv[0][1]]))
    ]


def fault_markers(scenario: Any, t_end: float = math.inf) -> list[FaultMarker]:
    """Onsets, switches and ends of the scenario's faults before ``t_end``.

    A boundary of a component (its onset, or a finite end) on a motor is an onset if
    the motor was healthy just before and is faulty from then on, an end if the
    reverse, and a switch if it is faulty on both sides (case 2's front fault turns
    from a drift into an oscillation at 10 s). Boundaries at or after ``t_end`` (the
    end of the run) are left out.
    """
    events = []
    for m in range(len(MOTORS)):
        comps = [c for c in scenario.components if c.motor == m]
        times = sorted({c.onset for c in comps} | {c.end for c in comps if math.isfinite(c.end)})
        for b in times:
            if b >= t_end:
                continue
            before = any(c.onset < b <= c.end for c in comps)
            after = any(c.onset <= b < c.end for c in comps)
            if after and not before:
                events.append((b, "onset", m))
            elif before and not after:
                events.append((b, "end", m))
            elif before and after:
                events.append((b, "switch", m))
    return _group(events)


def markers_from_faults(
    t: np.ndarray, fa: np.ndarray, tol: float = 1e-9, min_gap_s: float = 0.1
) -> list[FaultMarker]:
    """Onsets and ends of a recorded actuator fault ``fa`` (n, 2): where ``|fa| > tol``
    starts and stops.

    A fault that only touches zero (case 3's back fault ``sin(t/2) + sin(t)/2`` has a
    double zero at ``2 pi``) is not ended: healthy stretches shorter than ``min_gap_s``
    between faulty ones are taken as faulty. Without the scenario a switch (one fault
    turning into another) cannot be told from the fault's own course, so there are none.
    """
    events = []
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    short = max(1, int(round(min_gap_s / dt))) if dt > 0 else 1
    for m in range(fa.shape[1]):
        active = np.abs(np.nan_to_num(fa[:, m])) > tol
        change = np.flatnonzero(np.diff(active.astype(np.int8))) + 1
        bounds = [0, *change.tolist(), active.size]
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            if not active[a] and a > 0 and b < active.size and b - a < short:
                active[a:b] = True  # a brief touch of zero inside a fault
        change = np.flatnonzero(np.diff(active.astype(np.int8))) + 1
        if active.size and active[0]:
            events.append((float(t[0]), "onset", m))
        for k in change:
            events.append((float(t[k]), "onset" if active[k] else "end", m))
    return _group(events)


def _markers(traj: Trajectory, scenario: Any | None) -> list[FaultMarker]:
    if scenario is not None:
        t_end = float(traj.t[-1] + (traj.dt if traj.n > 1 else 0.0))
        return fault_markers(scenario, t_end)
    return markers_from_faults(traj.t, traj.fa)


# --------------------------------------------------------------------------- drawing


def _line(ax: Axes, t: np.ndarray, y: np.ndarray, **kw: Any) -> Line2D:
    td, yd = envelope(t, y)
    return ax.plot(td, yd, **kw)[0]


def _draw_markers(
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


def _figure(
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
    fig = plt.figure(figsize=(width, height), dpi=DPI)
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


def _legend(fig: Figure, handles: list[Any], title: str | None = None) -> None:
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


def _save(fig: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # zlib level 1: a third faster than the default 6, files 6-11 % larger. Written under
    # a temporary name and renamed, so no partial PNG ever sits under the final name.
    try:
        with atomic_file(path) as f:
            fig.savefig(f, format="png", dpi=DPI, pil_kwargs={"compress_level": 1})
    finally:
        plt.close(fig)
    return path


def _padded(
    values: list[np.ndarray], pad: float = 0.15, floor: float = 1e-6
) -> tuple[float, float] | None:
    finite = [v[np.isfinite(v)] for v in values if v.size]
    finite = [v for v in finite if v.size]
    if not finite:
        return None
    lo, hi = min(float(v.min()) for v in finite), max(float(v.max()) for v in finite)
    span = max(hi - lo, floor)
    return lo - pad * span, hi + pad * span


def _reference_label(trajs: Mapping[str, Trajectory], residual: str | bool | None) -> str | None:
    if residual is False or len(trajs) < 2:
        return None
    if isinstance(residual, str):
        if residual not in trajs:
            raise ValueError(f"residual: {residual!r} is not one of {sorted(trajs)}")
        return residual
    return next((label for label in trajs if label.startswith("analytic")), None)


def _on(t_ref: np.ndarray, tr: Trajectory, y: np.ndarray) -> np.ndarray:
    """``y`` of ``tr`` on the times ``t_ref`` (the same grid in the usual case)."""
    if tr.t.shape == t_ref.shape and np.array_equal(tr.t, t_ref):
        return y
    return np.interp(t_ref, tr.t, y, left=np.nan, right=np.nan)


# --------------------------------------------------------------------------- figures


def _default_zoom(traj: Trajectory) -> float:
    """:data:`ZOOM_FROM_S`, or half the run if it is shorter than 1.5 times that."""
    duration = float(traj.t[-1] - traj.t[0]) if traj.n > 1 else 0.0
    return ZOOM_FROM_S if duration >= 1.5 * ZOOM_FROM_S else float(traj.t[0]) + duration / 2


def plot_angles(
    trajs: Mapping[str, Trajectory],
    path: Path,
    title: str = "",
    params: HeliParams = NOMINAL,
    *,
    scenario: Any | None = None,
    markers: bool = True,
    zoom_from: float | str | None = "auto",
    residual: str | bool | None = None,
) -> Path:
    """Elevation and pitch (deg) with the mechanical stops (Figs. 4a, 6a, 8a).

    Args:
        trajs: ``{label: Trajectory}``, overlaid.
        path: Output PNG.
        title: Figure title.
        params: For the stops.
        scenario: For the fault markers; without it they come from the first
            trajectory's recorded fault.
        markers: Draw fault markers.
        zoom_from: Add panels zoomed on ``t >= zoom_from`` s, with their own scale (of
            each angle, or with a residual of the differences); ``"auto"``: at
            :data:`ZOOM_FROM_S` when there is a residual (two nearly equal runs) and the
            run is long enough, else none; ``None``: none.
        residual: Label of the trajectory the others are compared with (a panel of
            ``label - residual`` for both angles); ``None`` picks one whose label
            starts with ``"analytic"`` if there are several trajectories; ``False``
            draws none.
    """
    first = next(iter(trajs.values()))
    ref_label = _reference_label(trajs, residual)
    if zoom_from == "auto":
        zoom_from = _default_zoom(first) if ref_label else None
    elif zoom_from is not None:
        zoom_from = float(zoom_from)
    names = ("elevation", "pitch")
    if ref_label:  # the angles, then their differences; zoomed: the differences
        fig, left, side = _figure(
            3,
            height=7.5,
            height_ratios=[3.0, 3.0, 2.2],
            side=[(0, 3)] if zoom_from is not None else [],
        )
    else:
        fig, left, side = _figure(2, side=[(0, 1), (1, 2)] if zoom_from is not None else [])
    limits = (params.elev_limit_deg, params.pitch_limit_deg)
    handles: list[Any] = []
    marks = _markers(first, scenario) if markers else []
    for idx, (name, lim, ax) in enumerate(zip(names, limits, left, strict=False)):
        for i, (label, tr) in enumerate(trajs.items()):
            handles.append(
                _line(ax, tr.t, np.degrees(tr.x[:, idx]), label=label, lw=1.3, **_style(label, i))
            )
            if np.any(tr.r[:, idx] != 0.0):
                handles.append(
                    _line(
                        ax,
                        tr.t,
                        np.degrees(tr.r[:, idx]),
                        color="k",
                        lw=0.9,
                        ls=(0, (4, 2)),
                        label="reference",
                    )
                )
        for sign in (-1, 1):
            stop = ax.axhline(sign * lim, **_STOP_STYLE)
        stop.set_label(f"mechanical stops\n(elevation ±{limits[0]:g}°, pitch ±{limits[1]:g}°)")
        handles.append(stop)
        ax.axhline(0.0, color="k", lw=0.4, alpha=0.4)
        ax.set_ylabel(f"{name} (deg)")
    series = []  # the differences, for the zoom
    if ref_label:
        ref = trajs[ref_label]
        for idx, name in enumerate(names):
            for i, (label, tr) in enumerate(trajs.items()):
                if label == ref_label:
                    continue
                diff = np.degrees(tr.x[:, idx] - _on(tr.t, ref, ref.x[:, idx]))
                style = dict(color=_ANGLE_COLOURS[idx], ls=_style(label, i)["ls"])
                text = f"{name}: {label} − {ref_label}"
                handles.append(_line(left[2], tr.t, diff, lw=1.0, label=text, **style))
                series.append((text, style, tr.t, diff))
        left[2].axhline(0.0, color="k", lw=0.4, alpha=0.4)
        left[2].set_ylabel("difference (deg)", fontsize=9)
        if side:
            _zoom(side[0], series, zoom_from, marks, "difference")
    elif side:
        for idx, name in enumerate(names):
            rows = [
                (label, _style(label, i), tr.t, np.degrees(tr.x[:, idx]))
                for i, (label, tr) in enumerate(trajs.items())
            ]
            _zoom(side[idx], rows, zoom_from, marks, name)
    if marks:
        handles += _draw_markers(left, marks)
    fig.suptitle(title or "Angle response (dash-dot: mechanical stops)", fontsize=11)
    _legend(fig, handles)
    return _save(fig, path)


_ANGLE_COLOURS = ("tab:blue", "tab:orange")


def _zoom(
    ax: Axes,
    series: list[tuple[str, dict, np.ndarray, np.ndarray]],
    t_from: float,
    marks: list[FaultMarker],
    caption: str,
) -> None:
    """The part ``t >= t_from`` of each series ``(label, style, t, deg)`` on its own scale.

    Values under 0.01 deg are drawn in millidegrees, under 0.001 deg in microdegrees,
    so that the tick labels stay short and no offset text (``1e-5``) collides with the
    caption.
    """
    parts = []
    for label, style, t, y in series:
        keep = t >= t_from
        if keep.any():
            parts.append((label, style, t[keep], y[keep]))
    values = [y for *_, y in parts]
    peak = max((float(np.nanmax(np.abs(y))) for y in values if np.isfinite(y).any()), default=0.0)
    scale, unit = (1.0, "deg") if peak >= 0.01 else (1e3, "mdeg") if peak >= 1e-3 else (1e6, "µdeg")
    for label, style, t, y in parts:
        _line(ax, t, y * scale, lw=1.1, label=label, **style)
    ax.axhline(0.0, color="k", lw=0.4, alpha=0.4)
    span = _padded([y * scale for y in values])
    if span is not None:
        ax.set_ylim(*span)
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    if marks:
        _draw_markers([ax], marks, t_from=t_from)
    ax.tick_params(labelsize=8)
    ax.set_ylabel(f"({unit})", fontsize=8, labelpad=2)
    # A text, not set_title: a title's placement measures the axis (0.08 s a panel).
    ax.text(
        0.5,
        1.02,
        f"{caption}, t ≥ {t_from:g} s (own scale)",
        transform=ax.transAxes,
        ha="center",
        va="bottom",
        fontsize=9,
    )


def plot_efforts(
    trajs: Mapping[str, Trajectory],
    path: Path,
    title: str = "",
    params: HeliParams = NOMINAL,
    *,
    scenario: Any | None = None,
    markers: bool = True,
    u_max: float | None = None,
    detail: bool | None = None,
) -> Path:
    """Control effort per motor (V) with the saturation limits (Figs. 4b, 6b, 8b).

    With one trajectory (``detail``, the default then) each motor's panel shows the
    controller's command ``u_ctrl``, the command after the command path ``u0`` where
    it differs, the actuator input ``v = u0 + fa`` and the applied input
    ``u = sat(v)``; with several, the applied input of each (and its command, thin).

    Args:
        trajs: ``{label: Trajectory}``.
        path: Output PNG.
        title: Figure title.
        params: For the limit ``u_max`` unless given.
        scenario: For the fault markers (see :func:`plot_angles`).
        markers: Draw fault markers.
        u_max: Saturation limit, V.
        detail: All four signals per trajectory.
    """
    u_max = params.u_max if u_max is None else float(u_max)
    detail = len(trajs) == 1 if detail is None else detail
    first = next(iter(trajs.values()))
    fig, axes, _ = _figure(2)
    handles: list[Any] = []
    peak = 0.0
    for idx, (ax, name) in enumerate(zip(axes, MOTORS, strict=True)):
        for i, (label, tr) in enumerate(trajs.items()):
            style = _style(label, i)
            suffix = "" if len(trajs) == 1 else f" ({label})"
            cmd = tr.u_ctrl[:, idx]
            if detail:
                handles.append(
                    _line(
                        ax,
                        tr.t,
                        tr.v[:, idx],
                        color="tab:gray",
                        lw=2.4,
                        alpha=0.45,
                        label="actuator input v = u0 + fa\n(before saturation)" + suffix,
                    )
                )
                handles.append(
                    _line(
                        ax,
                        tr.t,
                        cmd,
                        color="tab:blue",
                        lw=1.2,
                        label="controller command u_ctrl" + suffix,
                    )
                )
                if not np.allclose(tr.u0[:, idx], cmd, equal_nan=True):
                    handles.append(
                        _line(
                            ax,
                            tr.t,
                            tr.u0[:, idx],
                            color="tab:cyan",
                            lw=1.0,
                            ls="--",
                            label="command after command path u0" + suffix,
                        )
                    )
                handles.append(
                    _line(
                        ax,
                        tr.t,
                        tr.u[:, idx],
                        color="k",
                        lw=0.9,
                        label="applied input u = sat(v)" + suffix,
                    )
                )
            else:
                handles.append(
                    _line(ax, tr.t, tr.u[:, idx], lw=1.1, label=f"applied u ({label})", **style)
                )
                handles.append(
                    _line(
                        ax,
                        tr.t,
                        cmd,
                        lw=0.6,
                        alpha=0.6,
                        color=style["color"],
                        ls=":",
                        label=f"command u_ctrl ({label})",
                    )
                )
            finite = cmd[np.isfinite(cmd)]
            peak = max(peak, float(np.abs(finite).max()) if finite.size else 0.0)
        for sign in (-1, 1):
            limit = ax.axhline(sign * u_max, **_STOP_STYLE)
        limit.set_label(f"saturation ±{u_max:g} V")
        handles.append(limit)
        ax.axhline(0.0, color="k", lw=0.4, alpha=0.4)
        ax.set_ylabel(f"{name} motor (V)")
    top = 1.25 * u_max
    for ax in axes:
        ax.set_ylim(-top, top)
    if peak > top:
        axes[0].text(
            0.99,
            0.03,
            f"command reaches {peak:.3g} V (off scale)",
            transform=axes[0].transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.35",
        )
    if markers:
        handles += _draw_markers(axes, _markers(first, scenario))
    fig.suptitle(title or "Control effort: command and applied input", fontsize=11)
    _legend(fig, handles)
    return _save(fig, path)


def plot_fault_estimates(
    trajs: Mapping[str, Trajectory],
    path: Path,
    title: str = "",
    *,
    scenario: Any | None = None,
    markers: bool = True,
) -> Path:
    """Composite fault ``f0 = u - u0`` and its estimate ``f_hat`` per motor (Figs. 5, 7).

    Args:
        trajs: ``{label: Trajectory}`` of controllers with a fault estimate.
        path: Output PNG.
        title: Figure title.
        scenario: For the fault markers (see :func:`plot_angles`).
        markers: Draw fault markers.
    """
    first = next(iter(trajs.values()))
    fig, axes, _ = _figure(2)
    handles: list[Any] = []
    for idx, (ax, name) in enumerate(zip(axes, MOTORS, strict=True)):
        handles.append(
            _line(
                ax,
                first.t,
                first.fa[:, idx],
                color="k",
                lw=0.8,
                ls=":",
                label="actuator fault fa = v - u0",
            )
        )
        for i, (label, tr) in enumerate(trajs.items()):
            style = _style(label, i)
            suffix = "" if len(trajs) == 1 else f" ({label})"
            handles.append(
                _line(
                    ax,
                    tr.t,
                    tr.f0[:, idx],
                    color=style["color"],
                    lw=2.2,
                    alpha=0.35,
                    label="composite fault f0 = u - u0\n(fault + saturation)" + suffix,
                )
            )
            handles.append(
                _line(ax, tr.t, tr.fhat[:, idx], lw=1.1, label="estimate f_hat" + suffix, **style)
            )
        ax.set_ylabel(f"{name} motor (V)")
        _focus(
            ax,
            [first.fa[:, idx]]
            + [tr.f0[:, idx] for tr in trajs.values()]
            + [tr.fhat[:, idx] for tr in trajs.values()],
            [first.t] + [tr.t for tr in trajs.values()] * 2,
        )
    if markers:
        handles += _draw_markers(axes, _markers(first, scenario))
    fig.suptitle(title or "Fault estimation: composite fault f0 and estimate f_hat", fontsize=11)
    _legend(fig, handles)
    return _save(fig, path)


def plot_travel(
    trajs: Mapping[str, Trajectory],
    path: Path,
    title: str = "",
    *,
    scenario: Any | None = None,
    markers: bool = True,
) -> Path:
    """Travel and its reference (deg), and the travel error ``travel - reference``.

    Args:
        trajs: ``{label: Trajectory}``, overlaid.
        path: Output PNG.
        title: Figure title.
        scenario: For the fault markers (see :func:`plot_angles`).
        markers: Draw fault markers.
    """
    first = next(iter(trajs.values()))
    fig, axes, _ = _figure(2, height_ratios=[3.0, 2.0])
    handles: list[Any] = [
        _line(
            axes[0],
            first.t,
            np.degrees(first.r[:, 4]),
            color="k",
            lw=0.9,
            ls=(0, (4, 2)),
            label="travel reference",
        )
    ]
    for i, (label, tr) in enumerate(trajs.items()):
        style = _style(label, i)
        handles.append(_line(axes[0], tr.t, np.degrees(tr.x[:, 4]), lw=1.3, label=label, **style))
        _line(axes[1], tr.t, np.degrees(tr.x[:, 4] - tr.r[:, 4]), lw=1.0, **style)
    axes[0].set_ylabel("travel (deg)")
    axes[1].axhline(0.0, color="k", lw=0.4, alpha=0.4)
    axes[1].set_ylabel("travel error (deg)")
    if markers:
        handles += _draw_markers(axes, _markers(first, scenario))
    fig.suptitle(title or "Travel against its reference", fontsize=11)
    _legend(fig, handles)
    return _save(fig, path)


def _focus(ax: Axes, series: list[np.ndarray], times: list[np.ndarray], after: float = 1.0) -> None:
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


def plot_run(
    traj: Trajectory,
    out: Path,
    label: str,
    title: str = "",
    *,
    scenario: Any | None = None,
    u_max: float | None = None,
    params: HeliParams = NOMINAL,
    zoom_from: float | None = None,
) -> dict[str, Path]:
    """The standard figures of one run: ``angles.png``, ``efforts.png``, for a
    controller with a fault estimate ``fault_estimates.png``, and for a run with a
    travel reference ``travel.png``.

    Args:
        traj: The run.
        out: Folder for the PNGs.
        label: The run's name in the legends.
        title: Figure titles.
        scenario: The run's fault scenario, for fault markers with switches; without
            it onsets and ends come from the recorded fault.
        u_max: Saturation limit, V (default ``params.u_max``).
        params: For the stops and the limit.
        zoom_from: Start of the angles' zoom on the settled part; default 5 s, or half
            the run if that is shorter than 7.5 s.

    Returns:
        ``{"angles": path, "efforts": path[, "fault_estimates": path][, "travel": path]}``.
    """
    out = Path(out)
    one = {label: traj}
    zoom_from = _default_zoom(traj) if zoom_from is None else zoom_from
    files = {
        "angles": plot_angles(
            one,
            out / "angles.png",
            title and f"{title}: angles",
            params,
            scenario=scenario,
            zoom_from=zoom_from,
        ),
        "efforts": plot_efforts(
            one,
            out / "efforts.png",
            title and f"{title}: control effort",
            params,
            scenario=scenario,
            u_max=u_max,
        ),
    }
    if np.isfinite(traj.fhat).any():
        files["fault_estimates"] = plot_fault_estimates(
            one,
            out / "fault_estimates.png",
            title and f"{title}: fault estimation",
            scenario=scenario,
        )
    if np.any(traj.r[:, 4] != 0.0):
        files["travel"] = plot_travel(
            one, out / "travel.png", title and f"{title}: travel", scenario=scenario
        )
    return files
