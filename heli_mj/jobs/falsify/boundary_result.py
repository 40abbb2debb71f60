"""What a traced boundary says about each design: margins, nearest failure, agreement.

:func:`~heli_mj.jobs.falsify.boundary.trace_boundary` runs one :class:`RaySearch` per
design; the functions here read a finished search in the variables' own terms
(:class:`~heli_mj.jobs.falsify.space.Dimension`): the *margin* of each variable along its
own axis (:func:`margins`), the nearest failure in any direction (:func:`nearest`) and,
against a grid map, how the traced region classifies the grid's points
(:func:`agreement`). :class:`BoundaryResult` carries them, per design
(:class:`ArmBoundary`), to the report (:mod:`heli_mj.jobs.falsify.boundary_report`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs.falsify.engine import rho_of
from heli_mj.jobs.falsify.rays import RaySearch
from heli_mj.jobs.falsify.result import SearchResult
from heli_mj.jobs.falsify.space import Arm, Dimension, SearchSpace


@dataclass(frozen=True)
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


@dataclass(frozen=True)
class ArmBoundary:
    """One design's traced boundary and what it says."""

    arm: Arm
    search: RaySearch
    margins: list[Margin]
    nearest: dict[str, Any] | None  # the nearest failure in the plane (any ray)
    agreement: dict[str, Any] | None = None  # against the grid map

    @property
    def spent(self) -> int:
        return self.search.spent


@dataclass(frozen=True, kw_only=True)
class BoundaryResult(SearchResult[ArmBoundary]):
    """What :func:`~heli_mj.jobs.falsify.boundary.trace_boundary` did (the CLI prints it;
    ``report`` is the Markdown file, ``figure`` its picture)."""

    variables: list[str]
    criterion: str  # "success (RMS < 1 deg)" or "rho.<name> >= 0"
    budget: int
    grid_runs: int  # what the study file's grid would need (its n_runs)
    grid_per_arm: int
    grid_source: str | None  # the folder compared with
    figure: Path | None = None
    rays: int = 8
    levels: int = 3


def verdict(row: Mapping[str, Any], requirement: str | None, success_deg: float) -> bool:
    """Whether a stored run works: ``requirement``'s robustness >= 0 or, without one, the
    study's success criterion (both RMS below ``success_deg``)."""
    from heli_mj.jobs.study.summary import is_success

    if requirement is None:
        return is_success(row, success_deg)
    rho = rho_of(dict(row), requirement)
    return bool(rho >= 0.0)  # NaN (no value) is not a pass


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
                t = ray.t_edge if ray.hi is None else ray.hi
                value = d.value(search.nominal[i] + sign * t)
                last = d.value(search.nominal[i] + sign * ray.lo)
                found = ray.fails
            du, frac = d.departure(value)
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
    failing = [(r.hi, r) for r in search.ray_list if r.hi is not None]
    if not failing:
        return None
    hi, r = min(failing, key=lambda hr: (hr[0], hr[1].angle))
    u = search.point(r, hi)
    values = {d.name: d.value(x) for d, x in zip(dims, u, strict=True)}
    return {
        "distance": float(hi),
        "angle_deg": math.degrees(r.angle),
        "values": values,
        "at_nominal": False,
        "departures": {d.name: d.departure(values[d.name]) for d in dims},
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
        truth[key] = verdict(r, requirement, success_deg)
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
