"""What identification writes: the rig file, the Markdown report and the overlay plot.

The rig file is the contract shared with ``--rig FILE`` (``docs/rigs.md``)::

    # heli-mj rig file (docs/rigs.md)
    name = "my-lab-rig"
    description = "identified by heli-mj identify from ... on ..."
    base = "paper"
    [set]
    K_f = 0.52

written with ``tomli-w``; the fitted values (and the fixed ``--set`` values the fit held)
are under ``[set]`` by their ``--set`` names, in their units. The 95 % intervals are
comment lines above the values, and an interrupted fit says so in a comment and in the
description. Functions here only format and draw; the job writes the files atomically.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

DOF_NAMES = ("elevation", "pitch", "travel")
#: The benchmark's RMS of model minus experiment, deg (Brentari et al. 2018, Figs. 4-5).
BENCHMARK_RMS = {
    ("identification", "mechanical"): (0.913, 6.835, 2.805),
    ("identification", "control"): (1.070, 8.680, 4.297),
    ("validation", "mechanical"): (0.268, 5.749, 36.723),
    ("validation", "control"): (0.897, 5.947, 14.704),
}


def rms_deg(sim: np.ndarray, meas: np.ndarray) -> tuple[float, float, float]:
    """RMS of simulated minus measured angle per DOF, deg (NaN where not measured)."""
    d = sim - meas

    def rms(i: int) -> float:
        if not np.isfinite(d[:, i]).all():
            return math.nan
        return float(np.degrees(np.sqrt(np.mean(d[:, i] ** 2))))

    return (rms(0), rms(1), rms(2))


def noise_floor_deg(meas: np.ndarray) -> tuple[float, float, float]:
    """The white measurement noise of each angle, deg, estimated from the data alone:
    ``std(second difference) / sqrt(6)`` (white noise of variance s^2 gives second
    differences of variance 6 s^2; a smooth motion sampled fast adds almost nothing). A
    model that explains the data leaves an RMS near this floor."""
    d2 = np.diff(meas, n=2, axis=0)

    def floor(i: int) -> float:
        if not np.isfinite(d2[:, i]).all():
            return math.nan
        return float(np.degrees(np.std(d2[:, i]) / math.sqrt(6.0)))

    return (floor(0), floor(1), floor(2))


def rig_file_text(
    name: str,
    description: str,
    base: str,
    values: Mapping[str, float],
    intervals: Mapping[str, tuple[float, float]] | None = None,
    units: Mapping[str, str] | None = None,
    interrupted: bool = False,
    notes: Sequence[str] = (),
) -> str:
    """The rig file (module docstring)."""
    import tomli_w

    head = ["# heli-mj rig file (docs/rigs.md)"]
    if interrupted:
        head.append("# INTERRUPTED: the best fit found before the stop, not a converged one")
    head += [f"# {line}" for line in notes]
    body = tomli_w.dumps({"name": name, "description": description, "base": base})
    lines = ["[set]"]
    for key, value in values.items():
        if intervals and key in intervals:
            lo, hi = intervals[key]
            unit = (units or {}).get(key, "")
            lines.append(
                f"# {key}: 95 % interval {lo:.6g} .. {hi:.6g}" + (f" {unit}" if unit else "")
            )
        lines.append(tomli_w.dumps({key: float(value)}).strip())
    return "\n".join(head) + "\n" + body + "\n".join(lines) + "\n"


def _fmt(v: float, digits: int = 3) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def rms_table(rows: Sequence[tuple[str, str, tuple[float, float, float]]]) -> list[str]:
    """Markdown rows: set, experiment, elevation, pitch, travel RMS in deg."""
    out = ["| data set | experiment | elevation | pitch | travel |", "|---|---|---|---|---|"]
    for set_name, exp, r in rows:
        out.append(
            f"| {set_name} | {exp} | {_fmt(r[0])} deg | {_fmt(r[1])} deg | {_fmt(r[2])} deg |"
        )
    return out


def report_markdown(info: Mapping[str, Any]) -> str:
    """The report of a fit; ``info`` is the job's summary (see :mod:`heli_mj.identify.job`)."""
    L: list[str] = [f"# heli-mj identify: {info['name']}", ""]
    if info.get("interrupted"):
        L += [
            "**INTERRUPTED**: the fit was stopped; what follows is the best point found "
            f"before the stop ({info['stage']}, {info['evaluations']} rollouts), not a "
            "converged fit.",
            "",
        ]
    if info.get("identification"):
        L += [
            f"- base preset: `{info['base']}`; plant: `{info['plant']}`",
            f"- identification data: {', '.join(f'`{s}`' for s in info['identification'])}",
            f"- validation data: {', '.join(f'`{s}`' for s in info['validation']) or 'none'}",
            f"- fitted degrees of freedom: {', '.join(info['dofs'])}",
            f"- search: {info['search']}; {info['evaluations']} rollouts in {info['wall_s']:.1f} s",
            "",
        ]
    if info.get("parameters"):
        L += [
            "## Parameters",
            "",
            "| parameter | start | fitted | 95 % interval | unit | bounds |",
            "|---|---|---|---|---|---|",
        ]
        for p in info["parameters"]:
            lo, hi = p["interval"]
            iv = (
                f"{lo:.5g} .. {hi:.5g}"
                if math.isfinite(lo) and math.isfinite(hi)
                else "not identifiable"
            )
            L.append(
                f"| `{p['name']}` | {p['start']:.5g} | {p['value']:.5g} | {iv} | "
                f"{p['unit']} | {p['lo']:.4g} .. {p['hi']:.4g} |"
            )
        L += [
            "",
            f"Residual standard deviation {info['residual_std_deg']:.4f} deg; condition "
            f"number of the (column-normalised) Jacobian {info['condition']:.3g}. The "
            "intervals are the Gauss-Newton ones (independent residuals of one variance); "
            "where the residual is well above the noise floor they are optimistic.",
            "",
        ]
        for w in info.get("warnings", []):
            L.append(f"- **warning**: {w}")
        if info.get("warnings"):
            L.append("")
        L += ["## Fit RMS per degree of freedom (simulated minus measured)", ""]
        L += rms_table(
            info["rms_rows"]
            + [("noise floor (from the data)", e, r) for e, r in info.get("floors", [])]
        )
        L += [
            "",
            "The noise floor is the white measurement noise estimated from each "
            "recording alone (second differences); an RMS near it means the model explains "
            "the data, an RMS well above it an effect the model lacks.",
        ]
        L += [
            "",
            "The benchmark's own model against its rig (Brentari et al. 2018, Figs. 4-5; "
            "another rig and other experiments, for scale):",
            "",
            "| data set | model | elevation | pitch | travel |",
            "|---|---|---|---|---|",
        ]
        for (ds, model), r in BENCHMARK_RMS.items():
            L.append(f"| {ds} | {model} | {r[0]:.3f} deg | {r[1]:.3f} deg | {r[2]:.3f} deg |")
        L += ["", f"Overlay: `{info.get('figure', 'overlay.png')}`.", ""]
    static = info.get("static")
    if static:
        f, n = static["fitted"], static["normalised_at_10V"]
        L += [
            "## Static thrust map (C1 piecewise, Brentari et al. 2018 Sec. IV-A)",
            "",
            f"Fitted to {static['points']} steady-state points of `{static['source']}` "
            f"({static['v_range_V'][0]:g} .. {static['v_range_V'][1]:g} V): residual RMS "
            f"{static['rms_sin']:.4g} in sin(eps), {static['rms_deg']:.3f} deg in elevation. "
            f"The map is {static['map_at_10V']:.4g} at 10 V; the benchmark normalises it "
            "to 1 there, so the normalised column compares with its Table I.",
            "",
            "| parameter | fitted | normalised (1 at 10 V) | benchmark |",
            "|---|---|---|---|",
        ]
        from heli_mj.identify.thrust_map import BENCHMARK

        b = BENCHMARK.to_dict()
        for k in ("p1-", "v_sn", "p1+", "v_sp", "p2-", "p3-", "p2+", "p3+"):
            L.append(f"| {k} | {f[k]:.6g} | {n[k]:.6g} | {b[k]:.6g} |")
        L += [
            "",
            "The map's shape as the rig's per-motor `--set` values (docs/rigs.md; the "
            "scale goes with the rig's K_f): "
            + ", ".join(f"`{k} = {v:.6g}`" for k, v in static["motor_settings"].items()),
            "",
        ]
    return "\n".join(L) + "\n"


def overlay_figure(
    path: Path, sets: Sequence[tuple[str, str, np.ndarray, np.ndarray, np.ndarray]]
) -> Path:
    """Measured against simulated angles: one column per experiment ``(set, source, t,
    measured, simulated)``, one row per DOF, deg."""
    from heli_mj.records.figures import pyplot, save_png

    plt = pyplot()
    cols = max(1, len(sets))
    fig, axes = plt.subplots(3, cols, figsize=(4.0 * cols + 1.0, 7.0), squeeze=False, sharex="col")
    for j, (set_name, source, t, meas, sim) in enumerate(sets):
        for i, dof in enumerate(DOF_NAMES):
            ax = axes[i][j]
            if np.isfinite(meas[:, i]).all():
                ax.plot(t, np.degrees(meas[:, i]), color="0.3", lw=0.8, label="measured")
                ax.plot(
                    t, np.degrees(sim[:, i]), color="tab:red", lw=1.0, ls="--", label="simulated"
                )
            else:
                ax.text(0.5, 0.5, "not measured", ha="center", va="center", transform=ax.transAxes)
            if j == 0:
                ax.set_ylabel(f"{dof} (deg)")
            if i == 0:
                ax.set_title(f"{set_name}: {Path(source).name}", fontsize=9)
            if i == 2:
                ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
    axes[0][0].legend(loc="best", fontsize=8)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.94, bottom=0.08, hspace=0.15, wspace=0.3)
    return save_png(fig, path, dpi=90, compress_level=None)
