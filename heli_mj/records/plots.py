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
(``tight_layout`` drew every figure twice), and Matplotlib runs with the Agg backend: that
scaffold is :mod:`heli_mj.records.figures`, the markers :mod:`heli_mj.records.fault_markers`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from heli_mj.records.fault_markers import (
    FaultMarker,
    fault_markers,
    markers_from_faults,
    run_markers,
)
from heli_mj.records.fault_state import fault_episodes
from heli_mj.records.figures import (
    BINS,
    STOP_STYLE,
    LineStyle,
    draw_markers,
    envelope,
    focus_after_transient,
    new_figure,
    padded_limits,
    plot_envelope,
    save_png,
    side_legend,
)
from heli_mj.records.trajectory import MOTORS, Trajectory
from heli_mj_controllers.params import NOMINAL, HeliParams

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from heli_mj_controllers.faults import Scenario

__all__ = [
    "BINS",
    "FaultMarker",
    "envelope",
    "fault_episodes",
    "fault_markers",
    "markers_from_faults",
    "plot_angles",
    "plot_efforts",
    "plot_fault_estimates",
    "plot_run",
    "plot_travel",
]

STYLES: dict[str, LineStyle] = {
    "nominal": LineStyle(color="tab:gray", ls=":"),
    "separated": LineStyle(color="tab:orange", ls="--"),
    "integrated": LineStyle(color="tab:blue", ls="-"),
    "analytic": LineStyle(color="tab:gray", ls="--"),
    "mujoco": LineStyle(color="tab:blue", ls="-"),
}
ZOOM_FROM_S = 5.0
"""Default start of the zoom on the settled part (the paper's metrics start there)."""


def _style(label: str, i: int) -> LineStyle:
    for key, style in STYLES.items():
        if label.startswith(key):
            return style
    return LineStyle(color=f"C{i}", ls="-")


# --------------------------------------------------------------------------- helpers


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
    scenario: Scenario | None = None,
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
        fig, left, side = new_figure(
            3,
            height=7.5,
            height_ratios=[3.0, 3.0, 2.2],
            side=[(0, 3)] if zoom_from is not None else [],
        )
    else:
        fig, left, side = new_figure(2, side=[(0, 1), (1, 2)] if zoom_from is not None else [])
    limits = (params.elev_limit_deg, params.pitch_limit_deg)
    handles: list[Any] = []
    marks = run_markers(first, scenario) if markers else []
    for idx, (name, lim, ax) in enumerate(zip(names, limits, left, strict=False)):
        for i, (label, tr) in enumerate(trajs.items()):
            handles.append(
                plot_envelope(
                    ax, tr.t, np.degrees(tr.x[:, idx]), label=label, lw=1.3, **_style(label, i)
                )
            )
            if np.any(tr.r[:, idx] != 0.0):
                handles.append(
                    plot_envelope(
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
            stop = ax.axhline(sign * lim, **STOP_STYLE)
        stop.set_label(f"mechanical stops\n(elevation ±{limits[0]:g}°, pitch ±{limits[1]:g}°)")
        handles.append(stop)
        ax.axhline(0.0, color="k", lw=0.4, alpha=0.4)
        ax.set_ylabel(f"{name} (deg)")
    series: list[tuple[str, LineStyle, np.ndarray, np.ndarray]] = []  # the differences, zoomed
    if ref_label:
        ref = trajs[ref_label]
        for idx, name in enumerate(names):
            for i, (label, tr) in enumerate(trajs.items()):
                if label == ref_label:
                    continue
                diff = np.degrees(tr.x[:, idx] - _on(tr.t, ref, ref.x[:, idx]))
                style = LineStyle(color=_ANGLE_COLOURS[idx], ls=_style(label, i)["ls"])
                text = f"{name}: {label} − {ref_label}"
                handles.append(plot_envelope(left[2], tr.t, diff, lw=1.0, label=text, **style))
                series.append((text, style, tr.t, diff))
        left[2].axhline(0.0, color="k", lw=0.4, alpha=0.4)
        left[2].set_ylabel("difference (deg)", fontsize=9)
        if side and zoom_from is not None:
            _zoom(side[0], series, zoom_from, marks, "difference")
    elif side and zoom_from is not None:
        for idx, name in enumerate(names):
            rows = [
                (label, _style(label, i), tr.t, np.degrees(tr.x[:, idx]))
                for i, (label, tr) in enumerate(trajs.items())
            ]
            _zoom(side[idx], rows, zoom_from, marks, name)
    if marks:
        handles += draw_markers(left, marks)
    fig.suptitle(title or "Angle response (dash-dot: mechanical stops)", fontsize=11)
    side_legend(fig, handles)
    return save_png(fig, path)


_ANGLE_COLOURS = ("tab:blue", "tab:orange")


def _zoom(
    ax: Axes,
    series: list[tuple[str, LineStyle, np.ndarray, np.ndarray]],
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
        plot_envelope(ax, t, y * scale, lw=1.1, label=label, **style)
    ax.axhline(0.0, color="k", lw=0.4, alpha=0.4)
    span = padded_limits([y * scale for y in values])
    if span is not None:
        ax.set_ylim(*span)
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    if marks:
        draw_markers([ax], marks, t_from=t_from)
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
    scenario: Scenario | None = None,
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
    fig, axes, _ = new_figure(2)
    handles: list[Any] = []
    peak = 0.0
    for idx, (ax, name) in enumerate(zip(axes, MOTORS, strict=True)):
        for i, (label, tr) in enumerate(trajs.items()):
            style = _style(label, i)
            suffix = "" if len(trajs) == 1 else f" ({label})"
            cmd = tr.u_ctrl[:, idx]
            if detail:
                handles.append(
                    plot_envelope(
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
                    plot_envelope(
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
                        plot_envelope(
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
                    plot_envelope(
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
                    plot_envelope(
                        ax, tr.t, tr.u[:, idx], lw=1.1, label=f"applied u ({label})", **style
                    )
                )
                handles.append(
                    plot_envelope(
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
            limit = ax.axhline(sign * u_max, **STOP_STYLE)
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
        handles += draw_markers(axes, run_markers(first, scenario))
    fig.suptitle(title or "Control effort: command and applied input", fontsize=11)
    side_legend(fig, handles)
    return save_png(fig, path)


def plot_fault_estimates(
    trajs: Mapping[str, Trajectory],
    path: Path,
    title: str = "",
    *,
    scenario: Scenario | None = None,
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
    fig, axes, _ = new_figure(2)
    handles: list[Any] = []
    for idx, (ax, name) in enumerate(zip(axes, MOTORS, strict=True)):
        handles.append(
            plot_envelope(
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
                plot_envelope(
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
                plot_envelope(
                    ax, tr.t, tr.fhat[:, idx], lw=1.1, label="estimate f_hat" + suffix, **style
                )
            )
        ax.set_ylabel(f"{name} motor (V)")
        focus_after_transient(
            ax,
            [first.fa[:, idx]]
            + [tr.f0[:, idx] for tr in trajs.values()]
            + [tr.fhat[:, idx] for tr in trajs.values()],
            [first.t] + [tr.t for tr in trajs.values()] * 2,
        )
    if markers:
        handles += draw_markers(axes, run_markers(first, scenario))
    fig.suptitle(title or "Fault estimation: composite fault f0 and estimate f_hat", fontsize=11)
    side_legend(fig, handles)
    return save_png(fig, path)


def plot_travel(
    trajs: Mapping[str, Trajectory],
    path: Path,
    title: str = "",
    *,
    scenario: Scenario | None = None,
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
    fig, axes, _ = new_figure(2, height_ratios=[3.0, 2.0])
    handles: list[Any] = [
        plot_envelope(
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
        handles.append(
            plot_envelope(axes[0], tr.t, np.degrees(tr.x[:, 4]), lw=1.3, label=label, **style)
        )
        plot_envelope(axes[1], tr.t, np.degrees(tr.x[:, 4] - tr.r[:, 4]), lw=1.0, **style)
    axes[0].set_ylabel("travel (deg)")
    axes[1].axhline(0.0, color="k", lw=0.4, alpha=0.4)
    axes[1].set_ylabel("travel error (deg)")
    if markers:
        handles += draw_markers(axes, run_markers(first, scenario))
    fig.suptitle(title or "Travel against its reference", fontsize=11)
    side_legend(fig, handles)
    return save_png(fig, path)


def plot_run(
    traj: Trajectory,
    out: Path,
    label: str,
    title: str = "",
    *,
    scenario: Scenario | None = None,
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
