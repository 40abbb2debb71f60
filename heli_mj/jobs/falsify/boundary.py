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
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.falsify.engine import Evaluator, Interrupted, ask_tell, rho_of
from heli_mj.jobs.falsify.space import Arm, Dimension, SearchSpace
from heli_mj.jobs.study.errors import StudyError
from heli_mj.jobs.study.study import Study
from heli_mj.records.files import atomic_write

FAR = 4.0  # unit-box distance beyond any edge (the box diagonal is sqrt(2))


# ---------------------------------------------------------------------------
# The search (plain: a classifier of unit points)
# ---------------------------------------------------------------------------


@dataclass
class Ray:
    """One direction from nominal and what is known along it (unit-box distances)."""

    angle: float  # rad, in the unit plane (1-D: 0 or pi)
    direction: np.ndarray
    t_edge: float  # distance from nominal to the box edge
    level: int = 0  # 0: initial, k: added by the k-th angular refinement
    edge_passes: bool | None = None
    lo: float = 0.0  # farthest distance known to pass
    hi: float | None = None  # nearest distance known to fail

    @property
    def fails(self) -> bool:
        return self.hi is not None

    @property
    def boundary(self) -> float | None:
        """The estimate of the crossing: the middle of the bracket (None: none in the box)."""
        return None if self.hi is None else 0.5 * (self.lo + self.hi)


def _edge_distance(nominal: np.ndarray, d: np.ndarray) -> float:
    t = math.inf
    for n, di in zip(nominal, d, strict=True):
        if di > 1e-12:
            t = min(t, (1.0 - n) / di)
        elif di < -1e-12:
            t = min(t, (0.0 - n) / di)
    return max(t, 0.0)


@dataclass
class RaySearch:
    """Ask/tell bisection along rays from ``nominal`` in [0, 1]^dim (dim 1 or 2).

    ``ask()`` returns unit points to classify (or None when done); ``tell(passed)`` one
    verdict per point (True: works; False or None: fails).
    """

    nominal: np.ndarray
    budget: int
    rays: int = 8
    levels: int = 3
    tol: float = 0.01
    ray_list: list[Ray] = field(default_factory=list)
    evaluations: list[tuple[np.ndarray, bool]] = field(default_factory=list)
    nominal_passes: bool | None = None
    outward: list[float] = field(default_factory=list)  # angles pointing out of the box
    phase: str = "nominal"
    level: int = 0
    _pending: list[tuple[str, Ray | None, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.nominal = np.asarray(self.nominal, dtype=np.float64)
        dim = self.nominal.size
        if dim not in (1, 2):
            raise ValueError("a boundary is traced in one or two variables")
        if np.any(self.nominal < 0.0) or np.any(self.nominal > 1.0):
            raise ValueError("the nominal point lies outside the box")
        if self.budget < 1:
            raise ValueError("the budget must be >= 1 run")
        angles = (
            [0.0, math.pi] if dim == 1 else [2 * math.pi * k / self.rays for k in range(self.rays)]
        )
        for a in angles:
            self._add_ray(a, 0)

    def _add_ray(self, angle: float, level: int) -> Ray | None:
        d = (
            np.array([math.cos(angle)])
            if self.nominal.size == 1
            else np.array([math.cos(angle), math.sin(angle)])
        )
        d[np.abs(d) < 1e-12] = 0.0
        t = _edge_distance(self.nominal, d)
        if t < 1e-9:  # nominal on that edge: nothing to trace this way
            self.outward.append(angle)
            return None
        ray = Ray(angle, d, t, level)
        self.ray_list.append(ray)
        return ray

    @property
    def spent(self) -> int:
        return len(self.evaluations)

    @property
    def remaining(self) -> int:
        return self.budget - self.spent

    def point(self, ray: Ray, t: float) -> np.ndarray:
        return np.clip(self.nominal + t * ray.direction, 0.0, 1.0)

    def _open(self) -> list[Ray]:
        return [r for r in self.ray_list if r.fails and r.hi - r.lo > self.tol]

    def ask(self) -> list[np.ndarray] | None:
        self._pending = []
        if self.remaining <= 0 or self.phase == "done":
            self.phase = "done"
            return None
        if self.phase == "nominal":
            self._pending = [("nominal", None, 0.0)]
        elif self.phase == "edges":
            todo = [r for r in self.ray_list if r.edge_passes is None]
            self._pending = [("edge", r, r.t_edge) for r in todo[: self.remaining]]
        if self.phase == "refine":
            new = self._refinement()
            if new is None:
                self.phase = "bisect"
            else:
                self._pending = [("edge", r, r.t_edge) for r in new]
        if self.phase == "bisect":
            open_rays = sorted(self._open(), key=lambda r: (-(r.hi - r.lo), r.angle))
            self._pending = [
                ("bisect", r, 0.5 * (r.lo + r.hi)) for r in open_rays[: self.remaining]
            ]
        if not self._pending:
            self.phase = "done"
            return None
        return [self.nominal.copy() if r is None else self.point(r, t) for _, r, t in self._pending]

    def _refinement(self) -> list[Ray] | None:
        """New rays between neighbours whose edges disagree (None: no more refinement)."""
        if self.nominal.size == 1 or self.level >= self.levels:
            return None
        rays = sorted(self.ray_list, key=lambda r: r.angle)
        pairs = []
        for i, r in enumerate(rays):
            s = rays[(i + 1) % len(rays)]
            if r.edge_passes != s.edge_passes:
                gap = (s.angle - r.angle) % (2 * math.pi)
                pairs.append(r.angle + gap / 2)
        failing = sum(r.fails for r in self.ray_list)
        if not pairs or self.remaining - len(pairs) < 2 * (failing + len(pairs)):
            return None
        self.level += 1
        new = [self._add_ray(a % (2 * math.pi), self.level) for a in pairs]
        return [r for r in new if r is not None] or None

    def tell(self, passed: Sequence[bool | None]) -> None:
        if len(passed) != len(self._pending):
            raise ValueError("tell() needs one verdict per point of the last ask()")
        for (kind, ray, t), ok in zip(self._pending, passed, strict=True):
            ok = bool(ok)
            self.evaluations.append(
                (self.nominal.copy() if ray is None else self.point(ray, t), ok)
            )
            if kind == "nominal":
                self.nominal_passes = ok
            elif kind == "edge":
                ray.edge_passes = ok
                if ok:
                    ray.lo = ray.t_edge
                else:
                    ray.hi = ray.t_edge
            elif ok:
                ray.lo = t
            else:
                ray.hi = t
        if self.phase == "nominal":
            self.phase = "edges" if self.nominal_passes else "done"
        elif self.phase == "edges" and all(r.edge_passes is not None for r in self.ray_list):
            self.phase = "refine"
        self._pending = []

    # -- what it found --------------------------------------------------------

    def region(self) -> np.ndarray:
        """The vertices (unit coordinates) of the polygon taken to work: the boundary
        estimate of each failing ray, a point far outside the box for each passing ray and
        for each direction that leaves the box at once (nominal on an edge: the edge itself
        then lies inside the polygon) (1-D: the two ends of the interval)."""
        points = [
            (r.angle, self.nominal + (r.boundary if r.fails else FAR) * r.direction)
            for r in self.ray_list
        ]
        for a in self.outward:
            d = (
                np.array([math.cos(a)])
                if self.nominal.size == 1
                else np.array([math.cos(a), math.sin(a)])
            )
            points.append((a, self.nominal + FAR * d))
        return np.array([p for _, p in sorted(points, key=lambda ap: ap[0])])

    def predicts_pass(self, u: Sequence[float]) -> bool:
        """Whether the traced region holds the unit point ``u``."""
        u = np.asarray(u, dtype=np.float64)
        if not self.nominal_passes:
            return False
        if self.nominal.size == 1:
            v = self.region()[:, 0]
            return bool(v.min() <= u[0] <= v.max())
        from matplotlib.path import Path as Polygon

        return bool(Polygon(self.region()).contains_point(u))


def trace(
    classify: Callable[[list[np.ndarray]], Sequence[bool | None]],
    nominal: Sequence[float],
    budget: int,
    *,
    rays: int = 8,
    levels: int = 3,
    tol: float = 0.01,
) -> RaySearch:
    """Trace the boundary of ``classify`` (unit points -> works?) around ``nominal``."""
    search = RaySearch(np.asarray(nominal, dtype=np.float64), budget, rays, levels, tol)
    while (batch := search.ask()) is not None:
        search.tell(list(classify(batch)))
    return search


# ---------------------------------------------------------------------------
# On a study
# ---------------------------------------------------------------------------


@dataclass
class Margin:
    """The nearest failure of one variable along its own axis, one direction."""

    variable: str
    sign: int  # +1: increasing the variable, -1: decreasing it
    found: bool  # a failure inside the box
    value: float  # where (as written): the nearest failure, or the box edge if none
    last_pass: float  # the farthest value known to work on that side
    units: float  # departure from nominal, in the variable's unit
    fraction: float  # departure / |nominal| (NaN if nominal is 0)
    edge: bool = False  # nominal lies on this side's edge of the box: nothing to trace


@dataclass
class ArmBoundary:
    arm: Arm
    search: RaySearch
    margins: list[Margin]
    nearest: dict[str, Any] | None  # the nearest failure in the plane (any ray)
    agreement: dict[str, Any] | None = None  # against the grid map

    @property
    def spent(self) -> int:
        return self.search.spent


@dataclass
class BoundaryResult:
    out: Path
    study: str
    variables: list[str]
    criterion: str  # "success (RMS < 1 deg)" or "rho.<name> >= 0"
    space: list[dict[str, Any]]
    budget: int
    arms: list[ArmBoundary]
    grid_runs: int  # what the study file's grid would need (its n_runs)
    grid_per_arm: int
    grid_source: str | None  # the folder compared with
    ran: int
    reused: int
    wall_s: float
    executor: str
    interrupted: bool
    report: Path | None = None
    figure: Path | None = None
    rays: int = 8
    levels: int = 3

    @property
    def runs(self) -> int:
        return sum(a.spent for a in self.arms)


def _verdict(row: Mapping[str, Any], requirement: str | None, success_deg: float) -> bool:
    from heli_mj.jobs.study.summary import is_success

    if requirement is None:
        return is_success(row, success_deg)
    rho = rho_of(dict(row), requirement)
    return bool(rho >= 0.0)  # NaN (no value) is not a pass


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
                lambda k, batch, rows: [_verdict(r, requirement, opts.success_deg) for r in rows],
            )
        except Interrupted:
            interrupted = True
        results = [
            ArmBoundary(a, s, margins(s, space.dims), nearest(s, space.dims))
            for a, s in zip(arms, searches, strict=True)
        ]
        result = BoundaryResult(
            out,
            study.name,
            names,
            criterion,
            space.describe(),
            budget,
            results,
            study.n_runs,
            study.n_samples,
            str(grid) if grid is not None else None,
            ev.ran,
            ev.reused,
            ev.wall_s,
            ev.executor_name,
            interrupted,
            rays=rays,
            levels=levels,
        )
    if grid_rows is not None:
        for a in results:
            a.agreement = agreement(a, space, grid_rows, requirement, opts.success_deg)
    if not interrupted:
        write_report(result, space, grid_rows, grid_info)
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


def _departure(d: Dimension, value: float) -> tuple[float, float]:
    return d.departure(value)


def margins(search: RaySearch, dims: Sequence[Dimension]) -> list[Margin]:
    """The margin of each variable along its own axis, decreasing then increasing."""
    out = []
    for i, d in enumerate(dims):
        for sign in (-1, 1):
            axis = np.zeros(len(dims))
            axis[i] = sign
            ray = next((r for r in search.ray_list if np.allclose(r.direction, axis)), None)
            if ray is None or not search.nominal_passes:
                value = d.nominal
                found = not search.nominal_passes if search.nominal_passes is not None else False
                last = d.nominal
                if ray is None and search.nominal_passes:  # nominal on this edge of the box
                    found = False
            else:
                t = ray.hi if ray.fails else ray.t_edge
                value = d.value(search.nominal[i] + sign * t)
                last = d.value(search.nominal[i] + sign * ray.lo)
                found = ray.fails
            du, frac = _departure(d, value)
            edge = ray is None and bool(search.nominal_passes)
            out.append(Margin(d.name, sign, found, value, last, du, frac, edge))
    return out


def nearest(search: RaySearch, dims: Sequence[Dimension]) -> dict[str, Any] | None:
    """The nearest confirmed failure over all rays (unit-box distance), or None."""
    if search.nominal_passes is False:
        return {
            "distance": 0.0,
            "values": {d.name: d.nominal for d in dims},
            "at_nominal": True,
            "departures": {d.name: (0.0, 0.0) for d in dims},
        }
    failing = [r for r in search.ray_list if r.fails]
    if not failing:
        return None
    r = min(failing, key=lambda r: (r.hi, r.angle))
    u = search.point(r, r.hi)
    values = {d.name: d.value(x) for d, x in zip(dims, u, strict=True)}
    return {
        "distance": float(r.hi),
        "angle_deg": math.degrees(r.angle),
        "values": values,
        "at_nominal": False,
        "departures": {d.name: _departure(d, values[d.name]) for d in dims},
    }


def agreement(
    arm: ArmBoundary,
    space: SearchSpace,
    rows: Sequence[Mapping[str, Any]],
    requirement: str | None,
    success_deg: float,
) -> dict[str, Any] | None:
    """How the traced region classifies the grid's points against what those runs gave.

    A disagreement *at the boundary* is a grid point with a neighbour (one grid step in
    each variable, diagonals included) of the other verdict: the two methods differ
    only in where, between two grid points, the boundary runs.
    """
    a = arm.arm
    mine = [
        r
        for r in rows
        if (r["design"], r["gains"], r["case"]) == (a.design, a.gains, a.case_label)
        and r["status"] != "error"
    ]
    if not mine:
        return None
    names = [d.name for d in space.dims]
    axes = [sorted({float(r[n]) for r in mine}) for n in names]
    truth: dict[tuple[int, ...], bool] = {}
    predicted: dict[tuple[int, ...], bool] = {}
    for r in mine:
        key = tuple(ax.index(float(r[n])) for ax, n in zip(axes, names, strict=True))
        u = [d.unit(float(r[d.name])) for d in space.dims]
        if any(x < -1e-9 or x > 1 + 1e-9 for x in u):
            continue
        truth[key] = _verdict(r, requirement, success_deg)
        predicted[key] = arm.search.predicts_pass(u)
    wrong = [k for k in truth if truth[k] != predicted[k]]
    at_edge = 0
    for k in wrong:
        neighbours = [tuple(k[i] + o[i] for i in range(len(k))) for o in np.ndindex(*(3,) * len(k))]
        neighbours = [tuple(i - 1 for i in n) for n in neighbours]
        if any(truth.get(n) is not None and truth[n] != truth[k] for n in neighbours):
            at_edge += 1
    return {
        "points": len(truth),
        "agree": len(truth) - len(wrong),
        "disagree": len(wrong),
        "disagree_at_boundary": at_edge,
        "grid_failures": sum(1 for v in truth.values() if not v),
    }


# -- report ----------------------------------------------------------------------------


def _fmt(v: float, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.{digits}g}"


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
                margin = f"{_fmt(lo_units, 3)}-{_q(hi_units, unit, 3)}"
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
    return f"{_fmt(value, digits)} {unit}" if unit else _fmt(value, digits)


def _pct(units: float, nominal: float) -> str:
    return f"{100 * units / abs(nominal):.0f}"


def write_report(
    result: BoundaryResult,
    space: SearchSpace,
    grid_rows: Sequence[Mapping[str, Any]] | None = None,
    grid_info: Mapping[str, Any] | None = None,
) -> Path:
    """``boundary_<x>[__<y>].md``, ``.json`` and ``.png`` in the search folder."""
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
        "- box: "
        + "; ".join(
            f"`{d['name']}` in [{_fmt(d['lo'])}, {_fmt(d['hi'])}]"
            + (" (x base value)" if d["relative"] else "")
            for d in result.space
        ),
        f"- runs: {result.runs} for the boundary ({', '.join(f'{a.arm.label} {a.spent}' for a in result.arms)}; "
        f"{result.ran} run now, {result.reused} already stored) against "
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
            where = ", ".join(f"{k} = {_fmt(v)}" for k, v in nr["values"].items())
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
    path = out / f"{stem}.md"
    atomic_write(path, "\n".join(L) + "\n")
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
                "margins": [m.__dict__ for m in a.margins],
                "nearest_failure": a.nearest,
                "agreement": a.agreement,
            }
            for a in result.arms
        ],
    }
    atomic_write(out / f"{stem}.json", json.dumps(data, indent=1, default=_json) + "\n")
    result.report, result.figure = path, figure
    return path


def _json(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(type(v).__name__)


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
    import matplotlib

    matplotlib.use("Agg")
    from heli_mj.jobs.study.figures import robustness_map, save_figure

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
                if r.fails:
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
            if r.fails:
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
    import matplotlib.pyplot as plt

    arms = result.arms
    fig, axes = plt.subplots(
        1, len(arms), figsize=(4.2 * len(arms) + 0.4, 3.9), squeeze=False, layout="constrained"
    )
    for ax, a in zip(axes[0], arms, strict=True):
        overlay(ax, a.arm.design, a.arm.gains, a.arm.case_label)
        d0 = dims[0]
        ax.set_xlim(d0.lo, d0.hi)
        if d0.log:
            ax.set_xscale("log")
        ax.set_xlabel(d0.name + (" (x base value)" if d0.relative else ""))
        if len(dims) > 1:
            d1 = dims[1]
            ax.set_ylim(d1.lo, d1.hi)
            if d1.log:
                ax.set_yscale("log")
            ax.set_ylabel(d1.name + (" (x base value)" if d1.relative else ""))
        else:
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
    fig.suptitle(title)
    return save_figure(fig, path)
