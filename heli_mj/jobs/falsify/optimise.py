"""Falsification as minimisation: CMA-ES (pycma) over the unit box, with a hard budget.

Why CMA-ES. The robustness of a requirement over plant parameters, faults and initial
poses is a black box: no gradients, often flat on wide plateaus (every stabilised run
has nearly the same margin) and then a cliff where the controller loses the rig.
CMA-ES (Hansen's pycma, on PyPI) is the standard optimiser of falsification tools
(Breach, S-TaLiRo) for such functions: it needs only values, adapts its search
distribution to the scale and correlation of the variables (thrust and inertia fail
together, not alone), handles box bounds, and asks for a *population* of candidates at
a time, which is one batch for the study's executors (process pool, Dask). Optuna
(TPE or its own CMA-ES) would add a trial database we do not need (the study store is
one) and per-trial overhead; scipy's dual annealing evaluates one point at a time and
spends its budget on local polishing. Restarts with a doubled population (IPOP-CMA-ES)
keep it searching once a run has converged, until the budget is spent.

Exploration first. The robustness of a requirement is typically a plateau (every run
that stabilises the rig has about the same margin: 0.77-0.79 deg over the whole working
region of the thrust x inertia map) ending in a cliff (-31 deg: the rig on a stop), and
the gentle slopes of the plateau need not point at the cliff. So each search starts
with a space-filling design before CMA-ES: the nominal point, the box's corners where
there are few enough of them (2^d <= budget / 4 and <= 16; with interval uncertainty the worst
case often sits at a vertex), and a scrambled Sobol sample of about one population;
CMA-ES then starts from the least robust of those points.

Determinism. Each search draws its Gaussian samples from its own
``numpy.random.Generator`` (pycma's ``randn`` option, never the global state), seeded
from the user's seed and the arm, and the objective values it is told come from the
store. So a search asked again after ``kill -9`` asks the same candidates in the same
order, which is what makes a resumed falsification equal an uninterrupted one.

Budget. pycma's ``maxfevals`` is checked per generation only; here the budget counts
distinct candidates and is hard: the last generation is cut to what the budget allows
(and not told, since pycma needs whole generations). A candidate asked twice (a bound
can map two samples onto one corner) is evaluated once.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PENALTY = 1e6  # what a candidate without a finite value is told (n/a, vacuously true)


def _seed(*parts: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(p) & 0xFFFFFFFF for p in parts])


@dataclass
class Evaluation:
    """One evaluated candidate of a search, in the order it was asked."""

    step: int  # distinct candidates before this one
    generation: int
    restart: int
    u: np.ndarray  # unit coordinates
    value: float  # the objective (robustness); NaN if it has none


@dataclass
class CMASearch:
    """Ask/tell CMA-ES over [0, 1]^dim that stops at ``budget`` distinct candidates.

    ``ask()`` returns the next candidates (a list of arrays) or None when the search is
    over; ``tell(values)`` gives their objective values (robustness; NaN where there is
    none) in the same order. With ``stop_at_first`` the search ends after the
    generation in which a value fell below 0 (a counterexample).
    """

    dim: int
    budget: int
    seed: int = 0
    stream: int = 0  # a second seed component (the arm of a multi-arm search)
    popsize: int | None = None
    sigma0: float = 0.3
    x0: Sequence[float] | None = None  # default: the least robust point of the initial design
    stop_at_first: bool = True
    nominal: Sequence[float] | np.ndarray | None = (
        None  # the design point (unit coordinates), if known
    )
    explore: bool = True  # start with the initial design (nominal, corners, Sobol points)
    evaluations: list[Evaluation] = field(default_factory=list)
    stopped_by: str = ""  # "budget", "counterexample" (empty while running)
    _es: Any = None
    _restart: int = 0
    _generation: int = 0
    _asked: list[np.ndarray] | None = None
    _partial: bool = False
    _seen: dict[tuple[float, ...], float] = field(default_factory=dict)
    _cma: bool = False

    def __post_init__(self) -> None:
        if self.dim < 1:
            raise ValueError("a search needs at least one dimension")
        if self.budget < 1:
            raise ValueError(f"the budget must be >= 1 run, got {self.budget}")
        self._rng = np.random.default_rng(_seed(self.seed, self.stream, 0x636D61))
        self._initial = (
            initial_design(
                self.dim, self.budget, self._popsize(), self.seed, self.stream, self.nominal
            )
            if self.explore
            else []
        )

    def _popsize(self) -> int:
        return self.popsize or (4 + int(3 * math.log(self.dim)))

    @property
    def spent(self) -> int:
        """Distinct candidates evaluated."""
        return len(self._seen)

    @property
    def done(self) -> bool:
        return bool(self.stopped_by)

    def _new_es(self) -> Any:
        import cma

        rng = np.random.default_rng(_seed(self.seed, self.stream, self._restart))

        def randn(*shape: int) -> np.ndarray:
            return rng.standard_normal(shape)

        if self._restart == 0:
            x0 = (
                np.clip(self.x0, 0.0, 1.0)
                if self.x0 is not None
                else self._best_so_far()
                if self.evaluations
                else np.full(self.dim, 0.5)
            )
        else:
            x0 = self._rng.uniform(0.0, 1.0, self.dim)
        base = self._popsize()
        opts = {
            "bounds": [0.0, 1.0],
            "popsize": base * 2**self._restart,
            "seed": math.nan,
            "randn": randn,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "maxfevals": math.inf,
            "tolfun": 1e-9,
            "tolx": 1e-6,
        }
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return cma.CMAEvolutionStrategy(list(map(float, x0)), self.sigma0, opts)

    def ask(self) -> list[np.ndarray] | None:
        if self.done:
            return None
        if self.spent >= self.budget:
            self.stopped_by = "budget"
            return None
        if self._initial:
            asked, self._initial = self._initial, []
            self._cma = False
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if self._es is None or self._es.stop():
                    if self._es is not None:
                        self._restart += 1
                    self._es = self._new_es()
                asked = [np.asarray(x, dtype=np.float64) for x in self._es.ask()]
            self._cma = True
        room = self.budget - self.spent
        keep: list[np.ndarray] = []
        new: set[tuple[float, ...]] = set()
        for x in asked:
            key = tuple(x.tolist())
            if key not in self._seen and key not in new:
                if len(new) == room:
                    break
                new.add(key)
            keep.append(x)
        self._partial = len(keep) < len(asked)
        self._asked = keep
        return keep

    def _best_so_far(self) -> np.ndarray:
        ok = [e for e in self.evaluations if not math.isnan(e.value)]
        if not ok:
            return np.full(self.dim, 0.5)
        return min(ok, key=lambda e: (e.value, e.step)).u.copy()

    def tell(self, values: Sequence[float]) -> None:
        if self._asked is None or len(values) != len(self._asked):
            raise ValueError("tell() needs one value per candidate of the last ask()")
        vals = [math.nan if v is None else float(v) for v in values]
        for x, v in zip(self._asked, vals, strict=True):
            key = tuple(x.tolist())
            if key not in self._seen:
                self._seen[key] = v
                self.evaluations.append(
                    Evaluation(len(self._seen) - 1, self._generation, self._restart, x, v)
                )
        if self._cma and not self._partial:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._es.tell(self._asked, _fitness(vals))
        self._asked = None
        self._generation += 1
        if self.stop_at_first and any(v < 0 for v in vals):
            self.stopped_by = "counterexample"
        elif self._partial or self.spent >= self.budget:
            self.stopped_by = "budget"


def initial_design(
    dim: int,
    budget: int,
    popsize: int,
    seed: int = 0,
    stream: int = 0,
    nominal: Sequence[float] | np.ndarray | None = None,
) -> list[np.ndarray]:
    """The points a search tries before CMA-ES (unit coordinates, in order): the nominal
    point, the 2^dim corners if 2^dim <= min(budget / 4, 16), and 2^ceil(log2(popsize)) points of
    a scrambled Sobol sequence; at most half the budget."""
    from scipy.stats import qmc

    out: list[np.ndarray] = []
    if nominal is not None:
        out.append(np.clip(np.asarray(nominal, dtype=np.float64), 0.0, 1.0))
    if 2**dim <= min(budget // 4, 16):
        out += [np.array(c, dtype=np.float64) for c in np.ndindex(*(2,) * dim)]
    m = max(1, math.ceil(math.log2(max(popsize, 2))))
    sobol = qmc.Sobol(dim, scramble=True, seed=np.random.default_rng(_seed(seed, stream, 0x51)))
    out += [np.asarray(p, dtype=np.float64) for p in sobol.random_base2(m)]
    return out[: max(1, budget // 2)]


def _fitness(values: Sequence[float]) -> list[float]:
    """Values pycma can rank: a missing value (NaN) or a vacuous +inf is the worst of the
    generation plus a margin, -inf the best minus one."""
    finite = [v for v in values if math.isfinite(v)]
    worst = max(finite) + 1.0 if finite else PENALTY
    best = min(finite) - 1.0 if finite else -PENALTY
    return [
        v if math.isfinite(v) else (best if v == -math.inf else max(worst, PENALTY)) for v in values
    ]


@dataclass
class Minimum:
    """What :func:`minimise` found."""

    evaluations: list[Evaluation]
    stopped_by: str

    @property
    def best(self) -> Evaluation | None:
        ok = [e for e in self.evaluations if not math.isnan(e.value)]
        return min(ok, key=lambda e: (e.value, e.step)) if ok else None

    @property
    def counterexamples(self) -> list[Evaluation]:
        return sorted((e for e in self.evaluations if e.value < 0), key=lambda e: (e.value, e.step))

    @property
    def spent(self) -> int:
        return len(self.evaluations)


def minimise(
    objective: Callable[[list[np.ndarray]], Sequence[float]],
    dim: int,
    budget: int,
    *,
    seed: int = 0,
    popsize: int | None = None,
    sigma0: float = 0.3,
    x0: Sequence[float] | None = None,
    stop_at_first: bool = True,
    nominal: Sequence[float] | None = None,
    explore: bool = True,
) -> Minimum:
    """Minimise ``objective`` over [0, 1]^dim with at most ``budget`` evaluations.

    ``objective`` takes a batch (a list of points) and returns one value per point: the
    plain-Python form of what a falsification asks of its runs (a test plants a failure
    region in a cheap function and checks that this finds it within its budget).
    """
    search = CMASearch(
        dim,
        budget,
        seed=seed,
        popsize=popsize,
        sigma0=sigma0,
        x0=x0,
        stop_at_first=stop_at_first,
        nominal=nominal,
        explore=explore,
    )
    while (batch := search.ask()) is not None:
        search.tell(list(objective(batch)))
    return Minimum(search.evaluations, search.stopped_by)
