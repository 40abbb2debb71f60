"""The report of ``heli-mj boundary``: margins table, Markdown, JSON and the picture.

:func:`write_report` writes ``boundary_<x>[__<y>].md``, ``.json`` and ``.png`` into the
search folder with the scaffold that falsify and sensitivity share
(:mod:`heli_mj.jobs.falsify.report`); :func:`draw` traces each design's boundary over the
grid map when there is one; :func:`margin_rows` is the margins table that the report and
the CLI both show.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.falsify.boundary_result import BoundaryResult
from heli_mj.jobs.falsify.report import (
    BoxAxis,
    box_axes,
    box_text,
    fmt,
    panels,
    save,
    write_files,
)
from heli_mj.jobs.falsify.space import SearchSpace


def _unit(name: str) -> str:
    from heli_mj.jobs.study.figures import UNITS

    return UNITS.get(name, "")


def margin_rows(result: BoundaryResult) -> list[list[str]]:
    """The margins table: design | variable | nominal | way | last works | first fails |
    margin | margin (% of nominal). The margin lies between the departures of the last
    value that works and the first that fails (the bisection's bracket)."""
    dims = {d["name"]: d for d in result.space}
    out = []
    for a in result.arms:
        for m in a.margins:
            d = dims[m.variable]
            unit = _unit(m.variable)

            def phys(v: float, d: dict = d) -> float:
                return v * d["base"] if d["relative"] else v

            nominal = phys(d["nominal"])
            sign = "+" if m.sign > 0 else "-"
            lo_units = abs(phys(m.last_pass) - nominal)
            hi_units = abs(m.units)
            if a.search.nominal_passes is False:
                last, first, margin, frac = "-", "at nominal", "0", "0 %"
            elif m.edge:
                last, first, margin, frac = "nominal on the box edge", "-", "-", "-"
            elif m.found:
                last = _q(phys(m.last_pass), unit)
                first = _q(phys(m.value), unit)
                margin = f"{fmt(lo_units, 3, missing='-')}-{_q(hi_units, unit, 3)}"
                frac = f"{_pct(lo_units, nominal)}-{_pct(hi_units, nominal)} %" if nominal else "-"
            else:
                last = f"{_q(phys(m.value), unit)} (box edge)"
                first = "none in the box"
                margin = f"> {_q(hi_units, unit, 3)}"
                frac = f"> {_pct(hi_units, nominal)} %" if nominal else "-"
            out.append(
                [a.arm.label, f"`{m.variable}`", _q(nominal, unit), sign, last, first, margin, frac]
            )
    return out


def _q(value: float, unit: str, digits: int = 4) -> str:
    """A quantity with its unit (none for a pure number)."""
    text = fmt(value, digits, missing="-")
    return f"{text} {unit}" if unit else text


def _pct(units: float, nominal: float) -> str:
    return f"{100 * units / abs(nominal):.0f}"


def write_report(
    result: BoundaryResult,
    space: SearchSpace,
    grid_rows: Sequence[Mapping[str, Any]] | None = None,
    grid_info: Mapping[str, Any] | None = None,
) -> BoundaryResult:
    """``boundary_<x>[__<y>].md``, ``.json`` and ``.png`` in the search folder; returns
    ``result`` with ``report`` and ``figure`` set to the files written."""
    from heli_mj.jobs.study.figures import file_safe

    stem = "boundary_" + "__".join(file_safe(n) for n in result.variables)
    out = result.out
    figure = draw(result, space, out / f"{stem}.png", grid_rows, grid_info)
    L = [
        f"# Failure boundary of {result.study}: {' x '.join(result.variables)}",
        "",
        f"- pass: {result.criterion}",
        f"- method: bisection along rays from the nominal point ({result.rays} rays and up "
        f"to {result.levels} angular refinements in 2-D), at most "
        f"{result.budget} runs per design",
        f"- box: {box_text(result.space)}",
        f"- runs: {result.runs} for the boundary ({', '.join(f'{a.arm.label} {a.spent}' for a in result.arms)}; "
        f"{result.runs_text()}) against "
        f"{result.grid_runs} for the study's grid ({result.grid_per_arm} per design)",
        "",
    ]
    L += [
        "## Margins",
        "",
        "Distance from nominal to the nearest failure along each variable's own axis "
        "(the others at nominal), in the variable's unit and as a fraction of its nominal "
        "value: between the last value that works and the first that fails (the "
        "bisection's bracket); `>` where no failure lies inside the box that way (the "
        "margin is at least the distance to the box edge).",
        "",
        "| design | variable | nominal | way | last works | first fails | margin | "
        "margin (% of nominal) |",
        "|---|---|---:|:---:|---:|---:|---:|---:|",
    ]
    for row in margin_rows(result):
        L.append("| " + " | ".join(row) + " |")
    L += [
        "",
        "## Nearest failure" + (" in the plane" if len(result.variables) > 1 else ""),
        "",
        "| design | runs | nominal works | nearest failure (any direction) | departure |",
        "|---|---:|:---:|---|---|",
    ]
    for a in result.arms:
        nr = a.nearest
        ok = {True: "yes", False: "NO", None: "-"}[a.search.nominal_passes]
        if nr is None:
            where, dep = "none in the box", "-"
        elif nr["at_nominal"]:
            where, dep = "at nominal", "0"
        else:
            where = ", ".join(f"{k} = {fmt(v, missing='-')}" for k, v in nr["values"].items())
            dep = ", ".join(_dep_text(k, *nr["departures"][k]) for k in nr["values"])
        L.append(f"| {a.arm.label} | {a.spent} | {ok} | {where} | {dep} |")
    if any(a.agreement for a in result.arms):
        L += [
            "",
            f"## Against the grid map ({result.grid_source})",
            "",
            "Each grid point classified by the traced region (inside: works) against what "
            "the grid's own run gave; a disagreement at the boundary has a grid neighbour "
            "of the other verdict (the two differ only in where the boundary runs between "
            "grid points).",
            "",
            "| design | grid points | grid failures | agree | disagree | of which at the "
            "boundary | boundary runs | grid runs |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for a in result.arms:
            g = a.agreement
            if g:
                L.append(
                    f"| {a.arm.label} | {g['points']} | {g['grid_failures']} | "
                    f"{g['agree']} | {g['disagree']} | {g['disagree_at_boundary']} | "
                    f"{a.spent} | {g['points']} |"
                )
    if figure is not None:
        L += ["", f"![boundary]({figure.name})", ""]
    data = {
        "study": result.study,
        "variables": result.variables,
        "criterion": result.criterion,
        "box": result.space,
        "budget": result.budget,
        "runs": result.runs,
        "grid_runs": result.grid_runs,
        "grid_per_design": result.grid_per_arm,
        "ran": result.ran,
        "reused": result.reused,
        "designs": [
            {
                "design": a.arm.label,
                "runs": a.spent,
                "nominal_works": a.search.nominal_passes,
                "rays": [
                    {
                        "angle_deg": math.degrees(r.angle),
                        "t_edge": r.t_edge,
                        "edge_works": r.edge_passes,
                        "last_pass": r.lo,
                        "first_failure": r.hi,
                        "level": r.level,
                    }
                    for r in sorted(a.search.ray_list, key=lambda r: r.angle)
                ],
                "margins": [asdict(m) for m in a.margins],
                "nearest_failure": a.nearest,
                "agreement": a.agreement,
            }
            for a in result.arms
        ],
    }
    path, _ = write_files(out, stem, L, data)
    return replace(result, report=path, figure=figure)


def _dep_text(name: str, units: float, frac: float) -> str:
    unit = _unit(name)
    pct = "" if math.isnan(frac) else f" ({100 * frac:+.0f} %)"
    return f"{name} {units:+.4g} {unit}".rstrip() + pct


def draw(
    result: BoundaryResult,
    space: SearchSpace,
    path: Path,
    grid_rows: Sequence[Mapping[str, Any]] | None = None,
    grid_info: Mapping[str, Any] | None = None,
) -> Path | None:
    """The traced boundary of each design, over the grid map when there is one."""
    from heli_mj.jobs.study.figures import robustness_map

    by_key = {(a.arm.design, a.arm.gains, a.arm.case_label): a for a in result.arms}
    dims = space.dims

    def to_values(u: np.ndarray, clip: bool = True) -> np.ndarray:
        return np.array(
            [[d.value(x, clip) for d, x in zip(dims, p, strict=True)] for p in np.atleast_2d(u)]
        )

    def overlay(ax: Any, design: str, gains: str, case: str) -> None:
        a = by_key.get((design, gains, case))
        if a is None:
            return
        s = a.search
        if len(dims) == 1:  # runs at 1 (works) or 0 (fails), the crossings as lines
            for r in s.ray_list:
                if r.boundary is not None:  # the ray fails
                    v = to_values(s.point(r, r.boundary))[0, 0]
                    ax.axvline(v, color="k", lw=2, ls="--", label="traced boundary")
            xs = to_values(np.array([u for u, _ in s.evaluations]))[:, 0]
            ok = np.array([v for _, v in s.evaluations], dtype=bool)
            ax.scatter(
                xs[ok],
                np.ones(ok.sum()),
                s=16,
                facecolors="white",
                edgecolors="k",
                zorder=5,
                label="run: works",
            )
            ax.scatter(
                xs[~ok],
                np.zeros((~ok).sum()),
                s=22,
                c="k",
                marker="x",
                zorder=5,
                label="run: fails",
            )
            nom = to_values(s.nominal)[0, 0]
            ax.plot(
                nom,
                1.0 if s.nominal_passes else 0.0,
                marker="*",
                ms=11,
                color="gold",
                mec="k",
                zorder=6,
                label="nominal",
            )
            return
        if s.nominal_passes:  # far vertices beyond the box: the axes clip the drawing
            poly = to_values(s.region(), clip=False)
            closed = np.vstack([poly, poly[:1]])
            ax.plot(closed[:, 0], closed[:, 1], color="k", lw=2.2, label="traced boundary")
        for r in s.ray_list:
            if r.hi is not None:  # the ray fails: its bracket
                seg = to_values(np.array([s.point(r, r.lo), s.point(r, r.hi)]))
                ax.plot(seg[:, 0], seg[:, 1], color="k", lw=1, alpha=0.6)
        pts = np.array([u for u, _ in s.evaluations])
        ok = np.array([v for _, v in s.evaluations], dtype=bool)
        vals = to_values(pts)
        ax.scatter(
            vals[ok, 0],
            vals[ok, 1],
            s=16,
            facecolors="white",
            edgecolors="k",
            linewidths=0.8,
            zorder=5,
            label="run: works",
        )
        ax.scatter(
            vals[~ok, 0], vals[~ok, 1], s=22, c="k", marker="x", zorder=5, label="run: fails"
        )
        nom = to_values(s.nominal)[0]
        ax.plot(nom[0], nom[1], marker="*", ms=11, color="gold", mec="k", zorder=6, label="nominal")
        if a is result.arms[0]:
            ax.legend(fontsize=7, loc="lower right", framealpha=0.9)
        ax.text(
            0.02,
            0.02,
            f"{s.spent} run{'s' if s.spent != 1 else ''}",
            transform=ax.transAxes,
            fontsize=8,
            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0},
        )

    title = (
        f"{result.study}: traced boundary ({result.runs} runs) over the grid map "
        f"({result.grid_runs} runs)"
        if grid_rows is not None
        else f"{result.study}: traced boundary ({result.runs} runs)"
    )
    if grid_rows is not None and grid_info is not None:
        from heli_mj.jobs.study.study import ReportOptions

        opts = ReportOptions.from_dict(grid_info.get("report", {}))
        opts = ReportOptions(opts.success_deg, (), "success", opts.worst, opts.interval)
        if result.criterion.startswith("rho."):
            opts = ReportOptions(
                opts.success_deg, (), result.criterion.split()[0], opts.worst, opts.interval
            )
        y = result.variables[1] if len(result.variables) > 1 else None
        return robustness_map(
            grid_rows,
            grid_info,
            result.variables[0],
            y,
            opts,
            path.parent,
            overlay=overlay,
            path=path,
            title=title,
        )
    arms = result.arms
    fig, axes = panels(len(arms), (4.2 * len(arms) + 0.4, 3.9))
    box = result.space
    for ax, a in zip(axes[0], arms, strict=True):
        overlay(ax, a.arm.design, a.arm.gains, a.arm.case_label)
        box_axes(ax, BoxAxis.of(box[0]), BoxAxis.of(box[1]) if len(box) > 1 else None)
        if len(box) == 1:
            ax.set_ylim(-0.15, 1.15)
            ax.set_ylabel("works (1) / fails (0)")
        ax.set_title(a.arm.label, fontsize=10)
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        axes[0, 0].legend(
            dict(zip(labels, handles, strict=True)).values(),
            dict(zip(labels, handles, strict=True)).keys(),
            fontsize=7,
            loc="best",
        )
    return save(fig, path, title)
