"""``heli-mj boundary``: where a design stops working, traced along rays from nominal.

A grid spends almost all its runs far from the boundary between pass and fail. This
traces the boundary directly, in one or two varied quantities of a study file, by
bisection along rays from the nominal point (the design point: every variable at its
base value) in the unit box of the two variables (:mod:`heli_mj.jobs.falsify.space`):

1. the nominal point (if it fails, the design has no margin: done);
2. the box edge along each of ``rays`` directions (8: the two axes both ways and the
   diagonals; 1-D: both ways): an edge that passes means no failure along that ray
   inside the box;
3. angular refinement: a new ray halfway between two neighbours whose edges disagree,
   ``levels`` times, where the boundary meets the box edge (as long as the budget
   leaves two bisections per failing ray);
4. bisection of every failing ray between its last pass and its first failure, the
   widest bracket first, until the budget is spent or every bracket is narrower than
   ``tol`` (a fraction of the box).

Why bisection and not active learning: a run's verdict is all the method needs (the
success flag of the grid map, or the sign of a requirement's robustness), and the
margin it could use instead is a cliff (RMS 0.14 deg at one grid point, 25 deg at the
next: the rig sits on a stop), on which interpolating root finders and classifier
surrogates gain nothing; bisection halves the uncertainty of every ray with every run
and needs no tuning. Its assumption: along each ray the region that works is one
interval from nominal (a star-shaped region). A failure island between nominal and a
passing edge is not seen; comparing with a grid (``--grid``) checks the assumption.

The *margin* of a design in one variable is the distance from nominal to the nearest
failure along that variable's own axis (both directions), in the variable's units and
as a fraction of its nominal value; the nearest failure in the plane (any direction)
is reported too, with its departure in each variable.

This module is the job (a study, its executors and store, the search per design); the
pieces live apart: the ray search in :mod:`heli_mj.jobs.falsify.rays`, what a traced
search says (margins, nearest failure, agreement with a grid; the result types) in
:mod:`heli_mj.jobs.falsify.boundary_result`, the report and picture in
:mod:`heli_mj.jobs.falsify.boundary_report`. Their public names are importable from here.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.falsify.boundary_report import draw, margin_rows, write_report
from heli_mj.jobs.falsify.boundary_result import (
    ArmBoundary,
    BoundaryResult,
    Margin,
    agreement,
    margins,
    nearest,
    verdict,
)
from heli_mj.jobs.falsify.engine import Evaluator, Interrupted, ask_tell
from heli_mj.jobs.falsify.rays import Ray, RaySearch, trace
from heli_mj.jobs.falsify.space import SearchSpace
from heli_mj.jobs.study.errors import StudyError
from heli_mj.jobs.study.study import Study

__all__ = [
    "ArmBoundary",
    "BoundaryResult",
    "Margin",
    "Ray",
    "RaySearch",
    "agreement",
    "draw",
    "margin_rows",
    "margins",
    "nearest",
    "trace",
    "trace_boundary",
    "write_report",
]


def trace_boundary(
    study: Study,
    out: str | Path,
    x: str,
    y: str | None = None,
    *,
    budget: int = 29,
    rays: int = 8,
    levels: int = 3,
    tol: float = 0.01,
    requirement: str | None = None,
    grid: str | Path | None = None,
    designs: Sequence[str] | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
    worker_init: Callable[[], None] | None = None,
) -> BoundaryResult:
    """Trace the pass/fail boundary of every design of ``study`` over ``x`` (and ``y``).

    Args:
        study: The study file (its ``[vary]`` box; other varied quantities are held at
            their nominal values).
        out: The search folder (created; rerun to resume).
        x, y: The varied quantities to trace over (``y`` None: one variable).
        budget: Runs per design.
        rays, levels, tol: Initial rays (2-D), angular refinements, bracket width
            (fraction of the box) below which a ray is not bisected further.
        requirement: Pass = this requirement's robustness >= 0; None: the study's
            success criterion (both RMS over the last 10 s below ``success_deg``), the
            one its maps show.
        grid: A study folder of the same file (``heli-mj study``): the boundary is drawn
            over its map and checked against its runs.
        designs: Only these designs (default: every design of the study).

    Raises:
        StudyError: unknown variables, a nominal point outside the box, a bad budget, a
            grid folder of other settings, a failed executor.
    """
    names = [x] if y is None else [x, y]
    if y is not None and x == y:
        raise StudyError(f"--x and --y must differ, got {x} twice")
    if not 1 <= budget <= 100_000:
        raise StudyError(f"--budget must be in [1, 100000] runs, got {budget}")
    if rays < 4 or rays > 64:
        raise StudyError(f"--rays must be in [4, 64], got {rays}")
    space = SearchSpace.from_study(study, names, what="a boundary")
    nominal = space.nominal_unit()
    for d, n in zip(space.dims, nominal, strict=True):
        if not -1e-12 <= n <= 1 + 1e-12:
            raise StudyError(
                f"{study.source}: {d.name}: the nominal value {d.nominal:g} lies "
                f"outside the box [{d.lo:g}, {d.hi:g}]; rays start at nominal"
            )
    nominal = np.clip(nominal, 0.0, 1.0)
    if requirement is not None:
        study.requirement(requirement)
    grid_rows, grid_info = (
        _grid_rows(grid, study, names, requirement) if grid is not None else (None, None)
    )
    opts = study.report
    criterion = (
        f"rho.{requirement} >= 0"
        if requirement is not None
        else f"success (both RMS over the last 10 s < {opts.success_deg:g} deg)"
    )
    arms = space.arms(designs)
    searches = [RaySearch(nominal, budget, rays, levels, tol) for _ in arms]
    interrupted = False
    out = Path(out)
    with Evaluator(
        study,
        out,
        jobs=jobs,
        scheduler=scheduler,
        progress=progress,
        stop_requested=stop_requested,
        worker_init=worker_init,
        planned=budget * len(arms),
    ) as ev:
        try:
            ask_tell(
                ev,
                searches,
                arms,
                space,
                lambda arm: f"boundary {' x '.join(names)}: {arm.label}",
                lambda k, batch, rows: [verdict(r, requirement, opts.success_deg) for r in rows],
            )
        except Interrupted:
            interrupted = True
        results = [
            ArmBoundary(a, s, margins(s, space.dims), nearest(s, space.dims))
            for a, s in zip(arms, searches, strict=True)
        ]
        tally = ev.tally()
    if grid_rows is not None:
        results = [
            replace(a, agreement=agreement(a, space, grid_rows, requirement, opts.success_deg))
            for a in results
        ]
    result = BoundaryResult(
        out=out,
        study=study.name,
        space=space.describe(),
        arms=results,
        **tally,
        interrupted=interrupted,
        variables=names,
        criterion=criterion,
        budget=budget,
        grid_runs=study.n_runs,
        grid_per_arm=study.n_samples,
        grid_source=str(grid) if grid is not None else None,
        rays=rays,
        levels=levels,
    )
    if not interrupted:
        result = write_report(result, space, grid_rows, grid_info)
    return result


def _grid_rows(
    grid: str | Path, study: Study, names: Sequence[str], requirement: str | None
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The rows of a study folder over ``names`` run with the same settings as ``study``."""
    from heli_mj.jobs.study.store import Store, rho_column

    with Store.open_existing(Path(grid)) as store:
        meta = store.meta()
        rows = store.rows()
    if meta.get("kind", "study") != "study":
        raise StudyError(
            f"--grid {grid}: holds a search, not a study (give the folder of 'heli-mj study')"
        )
    semantic = json.loads(meta.get("semantic") or "{}")
    mine = study.semantic()
    for key in ("plant", "gains", "cases", "controllers", "duration", "seed", "base"):
        if semantic.get(key) != mine.get(key):
            raise StudyError(
                f"--grid {grid}: a study of other settings ({key} differs); the "
                "boundary compares like with like: run the same study file"
            )
    varied = [v["name"] for v in meta["info"]["variables"]]
    if sorted(varied) != sorted(names):
        raise StudyError(
            f"--grid {grid}: varies {', '.join(varied) or 'nothing'}; a boundary "
            f"over {' x '.join(names)} compares with a map of exactly those"
        )
    if requirement is not None and rows and rho_column(requirement) not in rows[0]:
        raise StudyError(f"--grid {grid}: its runs have no robustness of {requirement!r}")
    return rows, meta["info"]
