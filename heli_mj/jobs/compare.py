"""``heli-mj compare``: one scenario on the analytic model and on the MuJoCo rig.

Both plants get the same controller (same gains, designed on the analytic model),
the same fault, the same noise sequence and the same initial pose. The residual of
each signal, MuJoCo minus analytic, is the effect of what the analytic model leaves
out (the couplings between travel, elevation and pitch, the rig's real inertia
distribution, soft stops, and any mismatch option that is switched on).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from heli_mj.jobs.experiment import (
    RunConfig,
    resolve_run,
    run_experiment,
)
from heli_mj.records.figures import pyplot, save_png
from heli_mj.records.files import atomic_write
from heli_mj.records.trajectory import Trajectory

SIGNALS = (
    ("elevation", "deg", lambda tr: np.degrees(tr.x[:, 0])),
    ("pitch", "deg", lambda tr: np.degrees(tr.x[:, 1])),
    ("u front", "V", lambda tr: tr.u[:, 0]),
    ("u back", "V", lambda tr: tr.u[:, 1]),
    ("f_hat front", "V", lambda tr: tr.fhat[:, 0]),
    ("f_hat back", "V", lambda tr: tr.fhat[:, 1]),
    ("travel", "deg", lambda tr: np.degrees(tr.x[:, 4])),
)


class Residual(TypedDict):
    """One row of the residual table (``compare.json``'s ``residuals``); None: no signal."""

    signal: str
    unit: str
    rms: float | None
    max: float | None
    analytic_rms: float | None


def residuals(mj: Trajectory, an: Trajectory) -> list[Residual]:
    """RMS and max |MuJoCo - analytic| of each signal over the rows both runs have."""
    n = min(mj.n, an.n)
    rows: list[Residual] = []
    for name, unit, get in SIGNALS:
        a, b = get(mj)[:n], get(an)[:n]
        if not (np.isfinite(a).any() and np.isfinite(b).any()):
            # a controller without a fault estimate records NaN: there is nothing to compare
            rows.append(
                {"signal": name, "unit": unit, "rms": None, "max": None, "analytic_rms": None}
            )
            continue
        d = a - b
        rows.append(
            {
                "signal": name,
                "unit": unit,
                "rms": float(np.sqrt(np.mean(d * d))),
                "max": float(np.max(np.abs(d))),
                "analytic_rms": float(np.sqrt(np.mean(b**2))),
            }
        )
    return rows


def _cell(value: float | None, width: int) -> str:
    """A number of the residual table, or "-" where the signal does not exist."""
    return f"{'-':>{width}}" if value is None else f"{value:>{width}.4g}"


def residual_lines(rows: Sequence[Residual]) -> list[str]:
    """The residual table as printed by ``heli-mj compare``."""
    lines = [f"{'signal':<12} {'unit':<4} {'RMS resid':>10} {'max resid':>10} {'RMS analytic':>13}"]
    for r in rows:
        lines.append(
            f"{r['signal']:<12} {r['unit']:<4} {_cell(r['rms'], 10)} "
            f"{_cell(r['max'], 10)} {_cell(r['analytic_rms'], 13)}"
        )
    return lines


def overlay_plot(mj: Trajectory, an: Trajectory, path: Path, title: str) -> Path:
    plt = pyplot()
    rows = (len(SIGNALS) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(11, 2.5 * rows), sharex=True)
    n = min(mj.n, an.n)
    for ax in axes.ravel()[len(SIGNALS) :]:
        ax.set_visible(False)
    for ax, (name, unit, get) in zip(axes.ravel(), SIGNALS, strict=False):
        ax.plot(an.t[:n], get(an)[:n], color="tab:gray", ls="--", lw=1.2, label="analytic")
        ax.plot(mj.t[:n], get(mj)[:n], color="tab:blue", lw=1.1, label="MuJoCo")
        res = ax.twinx()
        res.plot(mj.t[:n], get(mj)[:n] - get(an)[:n], color="tab:red", lw=0.7, alpha=0.6)
        res.set_ylabel("residual", color="tab:red", fontsize=8)
        res.tick_params(axis="y", labelcolor="tab:red", labelsize=7)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    for ax in axes.ravel()[len(SIGNALS) - 2 : len(SIGNALS)]:
        ax.set_xlabel("time (s)")
        ax.xaxis.set_tick_params(labelbottom=True)
    fig.suptitle(title + "\n(red, right axis: MuJoCo - analytic, the model mismatch)", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path, dpi=100, compress_level=None)


def compare_plants(
    cfg: RunConfig,
    out: Path,
    stop_requested: Callable[[], bool] | None = None,
    prepare: Callable[[], None] | None = None,
) -> str | None:
    """Run ``cfg`` on both plants, write ``compare.json`` and the overlay; return the table.

    ``out`` must be new or empty (``records/folders.py``) and is held for the call. A
    stop request before both runs are complete writes nothing (a comparison of a cut
    run with a whole one would say nothing true) and returns None.
    """
    from heli_mj.records.folders import claim_folder

    mj_run = resolve_run(cfg.replace(plant="mujoco"))  # both runs share its resolution
    stop = stop_requested or (lambda: False)
    out = Path(out)
    with claim_folder(out, "compare"):
        if prepare is not None:
            prepare()
        if stop():
            return None
        mj = run_experiment(mj_run, stop_requested=stop)
        if mj.trajectory.interrupted or stop():
            return None
        an = run_experiment(mj_run.reference(), stop_requested=stop)
        if an.trajectory.interrupted or stop():
            return None
        return _write_comparison(cfg, out, mj, an)


def _write_comparison(cfg: RunConfig, out: Path, mj: Any, an: Any) -> str:
    rows = residuals(mj.trajectory, an.trajectory)
    title = (
        f"{cfg.case}, {cfg.design} design, {cfg.gains} gains"
        + ("" if cfg.rig == "paper" else f", {cfg.rig} rig")
        + (f", mismatch {cfg.mismatch}" if cfg.mismatch else "")
    )
    plot = overlay_plot(mj.trajectory, an.trajectory, out / "compare.png", title)
    atomic_write(
        out / "compare.json",
        json.dumps(
            {
                "config": cfg.to_dict(),
                "residuals": rows,
                "metrics": {"mujoco": mj.metrics, "analytic": an.metrics},
            },
            indent=2,
        )
        + "\n",
    )
    lines = [f"heli-mj compare: {title}, {cfg.duration:g} s", *residual_lines(rows)]
    if mj.trajectory.n and an.trajectory.n:
        lines.append(
            f"travel ends at {np.degrees(mj.trajectory.x_final[4]):.1f} deg on the rig, "
            f"{np.degrees(an.trajectory.x_final[4]):.1f} deg on the analytic model "
            "(its travel equation: docs/tracking.md)"
        )
    for name, exp in (("mujoco", mj), ("analytic", an)):
        m = exp.metrics
        lines.append(
            f"{name:<9} RMS last 10 s elev/pitch {m['rms_elev_last10_deg']:.3g}/"
            f"{m['rms_pitch_last10_deg']:.3g} deg, stop {m['stop_hit']}, sat "
            f"{m['sat_fraction']:.3g}"
            if m["rms_elev_last10_deg"] is not None
            else f"{name:<9} diverged: {m['diverged_reason']}"
        )
    lines.append(f"files: {out / 'compare.json'}, {plot}")
    return "\n".join(lines)
