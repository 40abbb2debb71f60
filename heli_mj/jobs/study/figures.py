"""The figures of a study's report: robustness maps over two varied quantities (or a
curve over one), with a CSV of their cells, and the ECDFs of the RMS metrics.

How cells and bins are made is said in :mod:`heli_mj.jobs.study.report`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.study.stats import interval
from heli_mj.jobs.study.study import ReportOptions
from heli_mj.jobs.study.summary import fmt, groups, is_success
from heli_mj.records.figures import pyplot, save_png
from heli_mj.records.files import atomic_write

UNITS = {
    "params.J_eps": "kg m^2",
    "params.J_p": "kg m^2",
    "params.K_f": "N/V",
    "params.m_h": "kg",
    "params.L_a": "m",
    "params.L_h": "m",
    "params.g": "m/s^2",
    "params.u_max": "V",
    "params.elev_limit_deg": "deg",
    "params.pitch_limit_deg": "deg",
    "mismatch.motor_lag_s": "s",
    "mismatch.elev_friction": "N m",
    "mismatch.pitch_friction": "N m",
    "mismatch.elev_damping": "N m s/rad",
    "mismatch.pitch_damping": "N m s/rad",
    "mismatch.rotor_torque_ratio": "N m/N",
    "mismatch.counterweight_offset": "m",
    "mismatch.travel_damping": "N m s/rad",
    "mismatch.stop_timeconst": "s",
    "mismatch.stop_dampratio": "1",
    "noise_std": "rad",
    "filter_hz": "Hz",
    "fault.onset_shift": "s",
    "x0.elevation_deg": "deg",
    "x0.pitch_deg": "deg",
    "x0.elevation_rate_deg_s": "deg/s",
    "x0.pitch_rate_deg_s": "deg/s",
}
DIST_METRICS = (
    ("rms_elev_last10_deg", "RMS elevation, last 10 s (deg)"),
    ("rms_pitch_last10_deg", "RMS pitch, last 10 s (deg)"),
    ("fe_rms_V", "fault-estimate RMS (V)"),
)


def _panel_keys(info: Mapping[str, Any]) -> tuple[list[tuple[str, str]], list[str]]:
    return [(g, c) for c in info["cases"] for g in info["gains"]], list(info["designs"])


def _axis_label(var: Mapping[str, Any]) -> str:
    name = var["name"]
    if var.get("relative"):
        return f"{name} (x base value)"
    unit = UNITS.get(name)
    return f"{name} ({unit})" if unit else name


# -- maps ----------------------------------------------------------------------------


def file_safe(name: str) -> str:
    """``name`` with every character a file name should not hold replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


def _axis(
    var: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], n_points: int
) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """(edges, grid centres or None, log) of one map axis."""
    name, log = var["name"], bool(var.get("log"))
    if var["kind"] == "grid":
        c = np.array(sorted(var["values"]), dtype=float)
        if c.size == 1:
            edges = (
                np.array([c[0] * 0.9, c[0] * 1.1]) if log else np.array([c[0] - 0.5, c[0] + 0.5])
            )
            return edges, c, log
        t = np.log(c) if log else c
        mid = (t[1:] + t[:-1]) / 2
        e = np.concatenate([[t[0] - (mid[0] - t[0])], mid, [t[-1] + (t[-1] - mid[-1])]])
        return (np.exp(e) if log else e), c, log
    vals = np.array([r[name] for r in rows if r.get(name) is not None], dtype=float)
    lo, hi = (
        (var["low"], var["high"])
        if var["dist"] != "normal"
        else (float(vals.min()) if vals.size else 0.0, float(vals.max()) if vals.size else 1.0)
    )
    if hi <= lo:
        hi = lo + 1.0
    nb = int(np.clip(round(math.sqrt(max(n_points, 1) / 4.0)), 3, 12))
    edges = np.geomspace(lo, hi, nb + 1) if log else np.linspace(lo, hi, nb + 1)
    return edges, None, log


def _bin(values: np.ndarray, edges: np.ndarray, centres: np.ndarray | None) -> np.ndarray:
    if centres is not None:
        index = {float(c): i for i, c in enumerate(centres)}
        return np.array([index.get(float(v), -1) for v in values])
    i = np.searchsorted(edges, values, side="right") - 1
    i[values == edges[-1]] = edges.size - 2
    i[(i < 0) | (i >= edges.size - 1)] = -1
    return i


def _cell(
    rows: Sequence[Mapping[str, Any]], opts: ReportOptions
) -> tuple[float, int, int, float, float]:
    """``(value, runs, successes, ci_lo, ci_hi)`` of one map cell: the success rate and
    its interval, or the median of the metric (successes and interval then NaN/-1)."""
    ran = [r for r in rows if r["status"] != "error"]
    if not ran:
        return math.nan, 0, 0, math.nan, math.nan
    if opts.metric == "success":
        k = sum(is_success(r, opts.success_deg) for r in ran)
        lo, hi = interval(k, len(ran), opts.interval)
        return k / len(ran), len(ran), k, lo, hi
    vals = [float(r[opts.metric]) for r in ran if r.get(opts.metric) is not None]
    return (float(np.median(vals)) if vals else math.nan), len(vals), -1, math.nan, math.nan


def _map_label(opts: ReportOptions) -> str:
    if opts.metric == "success":
        return f"success rate (RMS < {fmt(opts.success_deg)} deg)"
    if opts.metric.startswith("rho."):
        return f"median robustness of {opts.metric.removeprefix('rho.')}"
    return f"median {opts.metric}"


def _norm(opts: ReportOptions, finite: np.ndarray) -> tuple[Any, str]:
    from matplotlib.colors import LogNorm, Normalize, TwoSlopeNorm

    if opts.metric == "success":
        return Normalize(0.0, 1.0), "RdYlGn"
    if opts.metric.startswith("rho."):  # robustness: red below 0, green above
        finite = finite[np.isfinite(finite)]
        lo = min(float(finite.min()), -1e-9) if finite.size else -1.0
        hi = max(float(finite.max()), 1e-9) if finite.size else 1.0
        return TwoSlopeNorm(0.0, lo, hi), "RdYlGn"
    if finite.size and finite.min() > 0 and finite.max() > 10 * finite.min():
        return LogNorm(finite.min(), finite.max()), "viridis_r"
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    return Normalize(lo, hi if hi > lo else lo + 1.0), "viridis_r"


Overlay = Any  # Callable[[Axes, design, gains, case], None]


def robustness_map(
    rows: Sequence[Mapping[str, Any]],
    info: Mapping[str, Any],
    x: str,
    y: str | None,
    opts: ReportOptions,
    out: Path,
    *,
    overlay: Overlay | None = None,
    path: Path | None = None,
    title: str | None = None,
) -> Path:
    """Success rate (or a metric) over ``x`` and ``y``, one panel per design; the PNG path.

    Every cell's runs, successes, rate and interval also go to a CSV beside the PNG.
    ``overlay(ax, design, gains, case)`` draws on each panel after the map (a failure
    boundary); ``path`` and ``title`` replace the default file name and title.
    """
    plt = pyplot()
    from matplotlib.ticker import NullFormatter

    var = {v["name"]: v for v in info["variables"]}
    panel_rows, designs = _panel_keys(info)
    n_points = max(1, len({r["sample"] for r in rows}))
    success_map = opts.metric == "success"
    label = _map_label(opts)
    nr, nc = len(panel_rows), len(designs)
    csv = [
        "design,gains,case,"
        + (f"{x}_lo,{x}_hi" if y is not None else x)
        + (f",{y}_lo,{y}_hi" if y is not None else "")
        + ",runs,successes,value,ci_lo,ci_hi"
    ]

    def csv_row(d: str, g: str, c: str, where: Sequence[float], cell: tuple) -> None:
        value, n, k, lo, hi = cell
        nums = [*where, value, lo, hi]
        text = [repr(float(v)) if math.isfinite(v) else "" for v in nums]
        csv.append(
            ",".join(
                [
                    d,
                    g,
                    c,
                    *text[: len(where)],
                    str(n),
                    str(k) if k >= 0 else "",
                    *text[len(where) :],
                ]
            )
        )

    if y is None:
        fig, axes = plt.subplots(nr, 1, figsize=(6.4, 3.6 * nr + 0.6), squeeze=False)
        edges, centres, log = _axis(var[x], rows, n_points)
        xs = (
            centres
            if centres is not None
            else (np.sqrt(edges[1:] * edges[:-1]) if log else (edges[1:] + edges[:-1]) / 2)
        )
        for i, (g, c) in enumerate(panel_rows):
            ax = axes[i, 0]
            for d in designs:
                sel = [r for r in rows if (r["design"], r["gains"], r["case"]) == (d, g, c)]
                bins = _bin(np.array([r[x] for r in sel], dtype=float), edges, centres)
                cells = [
                    _cell([r for r, b in zip(sel, bins, strict=True) if b == k], opts)
                    for k in range(xs.size)
                ]
                for k, cell in enumerate(cells):
                    if cell[1]:
                        csv_row(d, g, c, [xs[k]], cell)
                ys = np.array([cl[0] for cl in cells])
                if success_map:
                    lo = np.array([cl[3] for cl in cells])
                    hi = np.array([cl[4] for cl in cells])
                    err = [
                        np.maximum(np.nan_to_num(ys - lo), 0.0),
                        np.maximum(np.nan_to_num(hi - ys), 0.0),
                    ]
                    ax.errorbar(xs, ys, yerr=err, fmt="o-", capsize=3, label=f"{d} (95 % CI)")
                else:
                    ax.plot(xs, ys, "o-", label=d)
                if overlay is not None:
                    overlay(ax, d, g, c)
            if log:
                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())
            if success_map:
                ax.set_ylim(-0.05, 1.05)
            ax.set_xlabel(_axis_label(var[x]))
            ax.set_ylabel(label)
            ax.set_title(f"{g} gains, {c}" if nr > 1 else "")
            ax.grid(True, alpha=0.3)
            ax.legend()
        fig.suptitle(title or f"{info['name']}: {label} vs {x}")
        path = path or out / f"map_{file_safe(x)}.png"
    else:
        ex, cx, logx = _axis(var[x], rows, n_points)
        ey, cy, logy = _axis(var[y], rows, n_points)
        Z = np.full((nr, nc, ey.size - 1, ex.size - 1), np.nan)
        N = np.zeros(Z.shape, dtype=int)  # runs per cell
        LO = np.full(Z.shape, np.nan)
        HI = np.full(Z.shape, np.nan)
        for i, (g, c) in enumerate(panel_rows):
            for j, d in enumerate(designs):
                sel = [r for r in rows if (r["design"], r["gains"], r["case"]) == (d, g, c)]
                if not sel:
                    continue
                bx = _bin(np.array([r[x] for r in sel], dtype=float), ex, cx)
                by = _bin(np.array([r[y] for r in sel], dtype=float), ey, cy)
                cell_rows: dict[tuple[int, int], list[Mapping[str, Any]]] = {}
                for r, a, b in zip(sel, bx, by, strict=True):
                    if a >= 0 and b >= 0:
                        cell_rows.setdefault((b, a), []).append(r)
                for (b, a), rs in sorted(cell_rows.items()):
                    cell = _cell(rs, opts)
                    Z[i, j, b, a], N[i, j, b, a] = cell[0], cell[1]
                    LO[i, j, b, a], HI[i, j, b, a] = cell[3], cell[4]
                    csv_row(d, g, c, [ex[a], ex[a + 1], ey[b], ey[b + 1]], cell)
        norm, cmap = _norm(opts, Z[np.isfinite(Z)])
        fig, axes = plt.subplots(
            nr,
            nc,
            figsize=(4.0 * nc + 1.4, 3.6 * nr + 0.8),
            squeeze=False,
            sharex=True,
            sharey=True,
            layout="constrained",
        )
        n_cells = (ex.size - 1) * (ey.size - 1)
        annotate = n_cells <= 120 and overlay is None  # an overlay brings its own marks
        show_ci = success_map and n_cells <= 48
        for i, (g, c) in enumerate(panel_rows):
            for j, d in enumerate(designs):
                ax = axes[i, j]
                ax.set_facecolor("0.85")
                mesh = ax.pcolormesh(
                    ex, ey, np.ma.masked_invalid(Z[i, j]), cmap=cmap, norm=norm, shading="flat"
                )
                if logx:
                    ax.set_xscale("log")
                    ax.xaxis.set_minor_formatter(NullFormatter())
                if logy:
                    ax.set_yscale("log")
                    ax.yaxis.set_minor_formatter(NullFormatter())
                counts = {int(v) for v in N[i, j][N[i, j] > 0]}
                uniform = len(counts) == 1
                if annotate:
                    for b in range(ey.size - 1):
                        for a in range(ex.size - 1):
                            v = Z[i, j, b, a]
                            if not math.isfinite(v):
                                continue
                            xm = math.sqrt(ex[a] * ex[a + 1]) if logx else (ex[a] + ex[a + 1]) / 2
                            ym = math.sqrt(ey[b] * ey[b + 1]) if logy else (ey[b] + ey[b + 1]) / 2
                            text = f"{100 * v:.0f}" if success_map else fmt(v, 2)
                            if show_ci and N[i, j, b, a] > 1:
                                text += f"\n[{100 * LO[i, j, b, a]:.0f}-{100 * HI[i, j, b, a]:.0f}]"
                            if not uniform:
                                text += f"\nn={int(N[i, j, b, a])}"
                            ax.text(
                                xm,
                                ym,
                                text,
                                ha="center",
                                va="center",
                                fontsize=6 if n_cells > 48 else 7,
                                color="black",
                            )
                if cx is not None and cx.size <= 12:
                    ax.set_xticks(cx, [fmt(t, 3) for t in cx])
                    ax.minorticks_off()
                if cy is not None and cy.size <= 12:
                    ax.set_yticks(cy, [fmt(t, 3) for t in cy])
                    ax.minorticks_off()
                name = d if nr == 1 else f"{d} ({g} gains, {c})"
                if uniform:
                    n1 = counts.pop()
                    name += f", {n1} run{'s' if n1 != 1 else ''} per cell"
                ax.set_title(name, fontsize=10)
                if overlay is not None:
                    overlay(ax, d, g, c)
                    ax.set_xlim(ex[0], ex[-1])
                    ax.set_ylim(ey[0], ey[-1])
                if i == nr - 1:
                    ax.set_xlabel(_axis_label(var[x]))
                if j == 0:
                    ax.set_ylabel(_axis_label(var[y]))
        cbar = fig.colorbar(mesh, ax=axes, shrink=0.9)
        cbar.set_label(label + (" (cell text in %)" if success_map and annotate else ""))
        fig.suptitle(title or f"{info['name']}: {label}")
        path = path or out / f"map_{file_safe(x)}__{file_safe(y)}.png"
    save_figure(fig, path)
    atomic_write(path.with_suffix(".csv"), "\n".join(csv) + "\n")
    return path


def save_figure(fig: Any, path: Path, dpi: int = 110) -> Path:
    """Save a study or search figure as PNG (:func:`heli_mj.records.figures.save_png`, at
    the searches' 110 dpi and Matplotlib's default compression), then close it."""
    return save_png(fig, path, dpi=dpi, compress_level=None)


# -- distributions ---------------------------------------------------------------


def distribution_plot(
    rows: Sequence[Mapping[str, Any]], info: Mapping[str, Any], opts: ReportOptions, path: Path
) -> Path | None:
    """ECDFs of the RMS metrics and the fault-estimate RMS, one line per design (x gains x case)."""
    plt = pyplot()

    ran = [r for r in rows if r["status"] != "error"]
    if not ran:
        return None
    keys = groups(ran, info)
    several = len(info["gains"]) > 1 or len(info["cases"]) > 1
    fig, axes = plt.subplots(
        1, len(DIST_METRICS), figsize=(5.0 * len(DIST_METRICS), 4.0), layout="constrained"
    )
    for ax, (key, title) in zip(axes, DIST_METRICS, strict=True):
        for d, g, c in keys:
            sel = [r for r in ran if (r["design"], r["gains"], r["case"]) == (d, g, c)]
            vals = np.sort(np.array([r[key] for r in sel if r.get(key) is not None], float))
            if not vals.size:
                continue
            vals = np.maximum(vals, 1e-6)
            frac = np.arange(1, vals.size + 1) / len(sel)  # missing values: the curve ends < 1
            ax.step(vals, frac, where="post", label=f"{d}, {g}, {c}" if several else d)
        if key != "fe_rms_V":
            ax.axvline(opts.success_deg, color="k", ls="--", lw=0.8, label="success threshold")
        ax.set_xscale("log")
        ax.set_ylim(0, 1.02)
        ax.set_xlabel(title)
        ax.set_ylabel("fraction of runs <= x")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best")
    fig.suptitle(
        f"{info['name']}: distributions over {len(ran)} runs "
        "(diverged runs have no value: curves end below 1)"
    )
    return save_figure(fig, path)
