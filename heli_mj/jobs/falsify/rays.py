"""The ray search of ``heli-mj boundary``: bisection along rays from nominal in a unit box.

A plain ask/tell classifier search, free of studies and runs: :class:`RaySearch` asks for
unit points in [0, 1]^dim (dim 1 or 2) and is told whether each works; :func:`trace`
drives it with a Python callable. The method (nominal point, box edges, angular
refinement, bisection) and why it is bisection are described in
:mod:`heli_mj.jobs.falsify.boundary`, which runs it on a study.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

FAR = 4.0  # unit-box distance beyond any edge (the box diagonal is sqrt(2))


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

    @property
    def width(self) -> float:
        """The width of the bracket (inf: no failure known along the ray)."""
        return math.inf if self.hi is None else self.hi - self.lo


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
        return [r for r in self.ray_list if r.fails and r.width > self.tol]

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
            open_rays = sorted(self._open(), key=lambda r: (-r.width, r.angle))
            self._pending = [
                ("bisect", r, mid)
                for r in open_rays[: self.remaining]
                if (mid := r.boundary) is not None  # every open ray has a bracket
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
            if ray is None:  # the nominal point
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
        p = np.asarray(u, dtype=np.float64)
        if not self.nominal_passes:
            return False
        if self.nominal.size == 1:
            v = self.region()[:, 0]
            return bool(v.min() <= p[0] <= v.max())
        from matplotlib.path import Path as Polygon

        return bool(Polygon(self.region()).contains_point((float(p[0]), float(p[1]))))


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
