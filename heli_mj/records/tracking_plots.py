"""Pictures of the tracking task: responses against the reference, and what a fault costs."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.records.figures import pyplot, save_png
from heli_mj.records.trajectory import Trajectory

COLOURS = {"integrated": "tab:blue", "separated": "tab:orange", "nominal": "tab:red"}


def lab_figure(
    trajs: Mapping[str, Trajectory], costs: Sequence[Mapping[str, Any]], path: Path, title: str
) -> Path:
    """Left: elevation and travel of each design against the reference (one case, one
    plant); right: RMS travel and elevation error per design and fault case, both plants."""
    plt = pyplot()
    fig = plt.figure(figsize=(13, 7.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.35, 1.0))
    ax_e, ax_l = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0])
    first = next(iter(trajs.values()))
    stride = max(1, first.n // 3000)
    t = first.t[::stride]
    ax_e.plot(t, np.degrees(first.r[::stride, 0]), color="k", lw=1.6, ls="--", label="reference")
    ax_l.plot(t, np.degrees(first.r[::stride, 4]), color="k", lw=1.6, ls="--", label="reference")
    for name, tr in trajs.items():
        c = COLOURS.get(name)
        ax_e.plot(tr.t[::stride], np.degrees(tr.x[::stride, 0]), color=c, lw=1.1, label=name)
        travel = np.degrees(tr.x[::stride, 4])
        ax_l.plot(tr.t[::stride], np.clip(travel, -120, 120), color=c, lw=1.1, label=name)
    ax_e.set_ylabel("elevation (deg)")
    ax_l.set_ylabel("travel (deg, clipped at +-120)")
    ax_l.set_xlabel("time (s)")
    for ax in (ax_e, ax_l):
        ax.grid(alpha=0.3)
        ax.axvspan(0, 20, color="tab:red", alpha=0.06, lw=0)
    ax_e.legend(loc="upper right", fontsize=8)
    ax_e.set_title(title + " (shaded: the faults act)", fontsize=10)

    for row, (metric, label) in enumerate(
        (
            ("rms_err_travel_deg", "RMS travel error (deg)"),
            ("rms_err_elevation_deg", "RMS elevation error (deg)"),
        )
    ):
        ax = fig.add_subplot(grid[row, 1])
        cases = sorted({c["case"] for c in costs})
        designs = [d for d in COLOURS if any(c["design"] == d for c in costs)]
        plants = sorted({c["plant"] for c in costs})
        width = 0.8 / (len(designs) * len(plants))
        for i, design in enumerate(designs):
            for j, plant in enumerate(plants):
                vals = [
                    next(
                        (
                            c[metric]
                            for c in costs
                            if c["case"] == case and c["design"] == design and c["plant"] == plant
                        ),
                        np.nan,
                    )
                    for case in cases
                ]
                x = (
                    np.arange(len(cases))
                    + (i * len(plants) + j - (len(designs) * len(plants) - 1) / 2) * width
                )
                ax.bar(
                    x,
                    vals,
                    width,
                    color=COLOURS[design],
                    alpha=1.0 if j else 0.55,
                    hatch="" if j else "//",
                    edgecolor="white",
                    label=f"{design}, {plant}",
                )
        ax.set_xticks(np.arange(len(cases)), cases)
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
        if row == 0:
            ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return save_png(fig, path, dpi=100, compress_level=None)
