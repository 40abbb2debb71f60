"""The search box of a study: its varied quantities as bounded, normalised dimensions.

A search (falsification, boundary, sensitivity) does not sample the study's grid or
distributions; it chooses points in the box they span and runs them:

============================  ==========================================================
variable in the study file    search interval (as written: multipliers if relative)
============================  ==========================================================
grid ``values`` / ``start..``  [min, max] of the grid (log scale if ``log = true``)
``dist = "uniform"``           [low, high]
``dist = "loguniform"``        [low, high], log scale
``dist = "normal"``            [mean - 3 std, mean + 3 std]
============================  ==========================================================

Each dimension maps the unit interval onto its search interval (linearly, or
geometrically on a log scale), so optimisers and bisection work in [0, 1]^d. The
*nominal* point is the design point: every variable at its base value (the nominal
Table 2 value, the rig default or ``[base]``; a multiplier of 1 if relative). Every
search run uses the noise seed of draw 0 of the study (common random numbers: two
candidates differ only in what the search moved).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_mj import settings
from heli_mj.jobs.study import variables as study_variables
from heli_mj.jobs.study.errors import StudyError
from heli_mj.jobs.study.expansion import RunSpec, controller_label
from heli_mj.jobs.study.study import Study
from heli_mj.jobs.study.variables import Variable, value_problem

NORMAL_SPAN = 3.0  # a normal variable is searched over mean +- 3 std


@dataclass(frozen=True)
class Dimension:
    """One varied quantity as a search dimension (values as written in the file)."""

    variable: Variable
    lo: float
    hi: float
    log: bool
    nominal: float  # the design point, as written (1.0 for a relative variable)
    base: float  # the base value in the variable's unit (what a multiplier multiplies)

    @property
    def name(self) -> str:
        return self.variable.name

    @property
    def relative(self) -> bool:
        return self.variable.relative

    def value(self, u: float, clip: bool = True) -> float:
        """The value at ``u`` in [0, 1] (clipped; unclipped: extrapolated, for drawing)."""
        u = min(max(float(u), 0.0), 1.0) if clip else float(u)
        if self.log:
            return float(math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo))))
        return float(self.lo + u * (self.hi - self.lo))

    def unit(self, value: float) -> float:
        """Where ``value`` lies in the box, in [0, 1] units (not clipped)."""
        if self.hi == self.lo:
            return 0.5
        if self.log:
            return (math.log(value) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (value - self.lo) / (self.hi - self.lo)

    def physical(self, value: float) -> float:
        """A value as written (multiplier if relative) in the variable's own unit."""
        return value * self.base if self.relative else value

    def departure(self, value: float) -> tuple[float, float]:
        """``(in units, as a fraction of nominal)`` of ``value`` from the nominal value
        (the fraction is NaN where the nominal value is 0)."""
        du = self.physical(value) - self.physical(self.nominal)
        nominal = self.physical(self.nominal)
        return du, (du / abs(nominal) if nominal != 0 else math.nan)


def _interval(v: Variable) -> tuple[float, float, bool]:
    if v.dist is None:
        return float(min(v.values)), float(max(v.values)), bool(v.log)
    if v.dist == "normal":
        return v.a - NORMAL_SPAN * v.b, v.a + NORMAL_SPAN * v.b, False
    return float(v.a), float(v.b), v.dist == "loguniform"


@dataclass(frozen=True)
class Arm:
    """What a search runs at each point: one case with one design (or controller)."""

    index: int
    case: str  # as the study resolved it (built-in name or path)
    arm: tuple[str, str | None, str | None]  # Study.arms entry
    label: str  # "separated (corrected, case3)"
    design: str
    gains: str
    case_label: str


@dataclass(frozen=True)
class SearchSpace:
    """The study's varied quantities (or the chosen ones) as a box, and its arms."""

    study: Study
    dims: tuple[Dimension, ...]

    @classmethod
    def from_study(
        cls, study: Study, names: Sequence[str] | None = None, what: str = "a search"
    ) -> SearchSpace:
        """The box of ``names`` (default: every varied quantity of ``study``).

        Raises:
            StudyError: no varied quantity, an unknown name, an empty interval, or an
                interval end the plant cannot take (a normal variable's mean - 3 std
                below a positive parameter's zero).
        """
        variables = {v.name: v for v in study.variables}
        if not variables:
            raise StudyError(
                f"{study.source}: {what} needs varied quantities ([vary]); the study has none"
            )
        names = list(names) if names is not None else list(variables)
        base = study.base_config()
        dims = []
        for name in names:
            if name not in variables:
                raise StudyError(
                    f"{study.source}: {name!r} is not a varied quantity of the "
                    f"study; varied: {', '.join(variables)}"
                )
            v = variables[name]
            lo, hi, log = _interval(v)
            if not hi > lo:
                raise StudyError(
                    f"{study.source}: vary.{name}: a search needs an interval, "
                    f"got the single value {lo!r}"
                )
            base_value = study_variables.base_value(name, base)
            for end in (lo, hi):
                actual = end * base_value if v.relative else end
                problem = value_problem(name, actual, base, study.cases)
                if problem:
                    raise StudyError(
                        f"{study.source}: vary.{name}: the search interval "
                        f"[{lo:.6g}, {hi:.6g}] reaches {actual:.6g}: {problem}"
                    )
            nominal = 1.0 if v.relative else base_value
            dims.append(Dimension(v, lo, hi, log, nominal, base_value))
        return cls(study, tuple(dims))

    @property
    def names(self) -> list[str]:
        return [d.name for d in self.dims]

    @property
    def dim(self) -> int:
        return len(self.dims)

    def values(self, u: Sequence[float] | np.ndarray) -> dict[str, float]:
        """The values (as written) at the unit point ``u``."""
        return {d.name: d.value(x) for d, x in zip(self.dims, u, strict=True)}

    def nominal_unit(self) -> np.ndarray:
        """The nominal point in unit coordinates (may lie outside [0, 1])."""
        return np.array([d.unit(d.nominal) for d in self.dims])

    def arms(self, designs: Sequence[str] | None = None) -> list[Arm]:
        """Every case x (design, gain source) or controller, in study order; only the
        designs (or controller labels) named in ``designs`` if given.

        Raises:
            StudyError: a name in ``designs`` that the study does not run.
        """
        out: list[Arm] = []
        for case in self.study.cases:
            for arm in self.study.arms:
                label, design, gains = arm
                d = design if design is not None else controller_label(label)
                g = settings.label(gains) if gains else "-"
                c = settings.label(case)
                several = len(self.study.cases) > 1 or len(self.study.gains) > 1
                text = f"{d} ({g} gains, {c})" if several else d
                out.append(Arm(len(out), case, arm, text, d, g, c))
        if designs:
            have = list(dict.fromkeys(a.design for a in out))
            bad = [d for d in designs if d not in have]
            if bad:
                raise StudyError(
                    f"--design {bad[0]}: not a design of the study; it runs {', '.join(have)}"
                )
            out = [a for a in out if a.design in designs]
            out = [
                Arm(i, a.case, a.arm, a.label, a.design, a.gains, a.case_label)
                for i, a in enumerate(out)
            ]
        return out

    def spec(self, arm: Arm, u: Sequence[float] | np.ndarray, step: int) -> RunSpec:
        """The run of ``arm`` at the unit point ``u``; ``step`` orders it in its search."""
        return self.study.spec_for(self.values(u), arm.case, arm.arm, ordinal=step, sample=step)

    def describe(self) -> list[dict[str, Any]]:
        """Each dimension as plain data (reports)."""
        return [
            {
                "name": d.name,
                "lo": d.lo,
                "hi": d.hi,
                "log": d.log,
                "nominal": d.nominal,
                "relative": d.relative,
                "base": d.base,
            }
            for d in self.dims
        ]
