"""Output-error (simulation-error) minimisation: CMA-ES for a global start, then least squares.

The residual of a candidate is, for every experiment of the identification set and every
fitted degree of freedom, the simulated angle (:func:`~heli_mj.identify.rollout.simulate`)
minus the measured one, in rad, at every sample. The parameters move in the scaled unit
box of :class:`~heli_mj.identify.parameters.ParameterSet`.

1. **Global start** (``global_budget`` > 0): CMA-ES (``cma``) in the unit box from the
   start values, ``sigma0`` 0.25 of the box; each generation's candidates are rolled out
   together, on the study executors (:mod:`heli_mj.jobs.study.executors`) when
   ``jobs`` > 1 (a rollout is one plant run: the same work as a study run).
2. **Local fit**: scipy's ``least_squares`` (``trf``, the box as bounds) from the best
   point so far, with forward differences of step 1e-5 of the box whose columns are rolled
   out together (on the workers too).

Every evaluation is kept: the best point so far is what a stop returns.
``stop_requested`` is polled before every rollout batch; once it is up the fit ends
at once with the best point so far and ``interrupted`` set.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heli_mj.identify.data import ExperimentData
from heli_mj.identify.parameters import ParameterSet
from heli_mj.identify.rollout import ModelSpec, rollout_batch

DIFF_STEP = 1e-5


class FitStopped(Exception):
    """Raised inside the fit when ``stop_requested`` is up (caught by :func:`fit`)."""

    pass


@dataclass
class FitResult:
    z: np.ndarray
    values: dict[str, float]
    cost: float
    """Half the sum of squared residuals at ``z``, rad^2."""
    evaluations: int
    interrupted: bool
    stage: str
    """Where it ended: ``start``, ``cma`` or ``least_squares``."""
    wall_s: float
    history: list[tuple[int, float]] = field(default_factory=list)
    """(evaluation, best cost so far) each time the best improved."""


class Objective:
    """Residuals of candidates, with the best point so far (module docstring)."""

    def __init__(
        self,
        spec: ModelSpec,
        pset: ParameterSet,
        experiments: Sequence[ExperimentData],
        dofs: Sequence[int],
        *,
        executor: Any = None,
        stop_requested: Callable[[], bool] | None = None,
        progress: Callable[[str, int, int], None] | None = None,
    ) -> None:
        self.spec, self.pset, self.experiments = spec, pset, list(experiments)
        self.dofs = [tuple(d for d in dofs if d in e.dofs) for e in self.experiments]
        self.executor = executor
        self.stop_requested = stop_requested or (lambda: False)
        self.progress = progress
        self.evaluations = 0
        self.best_z: np.ndarray | None = None
        self.best_cost = math.inf
        self.history: list[tuple[int, float]] = []
        self.stage = "start"

    def _residual(self, sims: list[np.ndarray]) -> np.ndarray:
        parts = [
            (sim[:, list(d)] - exp.angles[:, list(d)]).ravel()
            for sim, exp, d in zip(sims, self.experiments, self.dofs, strict=True)
        ]
        return np.concatenate(parts)

    def simulate(self, zs: Sequence[np.ndarray]) -> list[list[np.ndarray]]:
        """Rollouts of every candidate on every experiment (in parallel when it pays)."""
        if self.stop_requested():
            raise FitStopped
        cands = [self.pset.settings(self.pset.values(np.clip(z, 0.0, 1.0))) for z in zs]
        ex = self.executor
        if ex is None or getattr(ex, "workers", 1) <= 1 or len(cands) < 2:
            out = rollout_batch(
                {"spec": self.spec, "candidates": cands, "experiments": self.experiments}
            )
        else:
            from heli_mj.jobs.study.executors import submit_call

            futs = [
                submit_call(
                    ex,
                    rollout_batch,
                    {"spec": self.spec, "candidates": [c], "experiments": self.experiments},
                )
                for c in cands
            ]
            out = []
            for f in futs:
                while not ex.done({f}, 0.2):
                    if self.stop_requested():
                        for g in futs:
                            ex.cancel(g)
                        raise FitStopped
                out += ex.result(f)
        return out

    def residuals(self, zs: Sequence[np.ndarray]) -> list[np.ndarray]:
        out = []
        for z, sims in zip(zs, self.simulate(zs), strict=True):
            r = self._residual(sims)
            self.evaluations += 1
            cost = 0.5 * float(r @ r)
            if cost < self.best_cost:
                self.best_cost, self.best_z = cost, np.clip(np.array(z, float), 0.0, 1.0)
                self.history.append((self.evaluations, cost))
            out.append(r)
        if self.progress is not None:
            self.progress(self.stage, self.evaluations, 0)
        return out

    def __call__(self, z: np.ndarray) -> np.ndarray:
        r = self.residuals([z])[0]
        self._last = (np.array(z, dtype=float), r)
        return r

    def jac(self, z: np.ndarray) -> np.ndarray:
        """Forward differences at ``z``, every column rolled out together (on the workers
        when there are several): :func:`heli_mj.identify.uncertainty.jacobian`."""
        from heli_mj.identify.uncertainty import jacobian

        last = getattr(self, "_last", None)
        r0 = last[1] if last is not None and np.array_equal(last[0], z) else self(z)
        return jacobian(self, np.asarray(z, dtype=float), r0, DIFF_STEP)


def run_cma(
    obj: Objective, z0: np.ndarray, budget: int, seed: int, popsize: int | None = None
) -> None:
    """CMA-ES in the unit box for at most ``budget`` evaluations (best kept by ``obj``)."""
    try:
        import cma
    except ImportError:
        from heli_mj.identify.errors import IdentifyError

        raise IdentifyError(
            "--global-budget needs CMA-ES: pip install 'heli-mj[identify]'"
        ) from None
    opts = {
        "bounds": [0.0, 1.0],
        "maxfevals": budget,
        "seed": int(seed) + 1,
        "verbose": -9,
        "tolfun": 1e-12,
        "tolx": 1e-6,
    }
    if popsize:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(list(np.clip(z0, 0.0, 1.0)), 0.25, opts)
    spent = 0
    while not es.stop() and spent < budget:
        zs = [np.asarray(z) for z in es.ask()]
        zs = zs[: max(1, budget - spent)] if budget - spent < len(zs) else zs
        rs = obj.residuals(zs)
        spent += len(zs)
        if len(zs) < es.popsize:
            break
        es.tell([list(z) for z in zs], [float(r @ r) for r in rs])


def fit(
    spec: ModelSpec,
    pset: ParameterSet,
    experiments: Sequence[ExperimentData],
    dofs: Sequence[int],
    *,
    global_budget: int = 0,
    max_evaluations: int = 200,
    seed: int = 0,
    popsize: int | None = None,
    executor: Any = None,
    stop_requested: Callable[[], bool] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> FitResult:
    """The output-error fit of ``pset`` to ``experiments`` (module docstring)."""
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    obj = Objective(
        spec,
        pset,
        experiments,
        dofs,
        executor=executor,
        stop_requested=stop_requested,
        progress=progress,
    )
    z0 = pset.start()
    interrupted = False
    try:
        obj(z0)
        if global_budget > 0:
            obj.stage = "cma"
            run_cma(obj, z0, global_budget, seed, popsize)
        obj.stage = "least_squares"
        least_squares(
            obj,
            obj.best_z,
            jac=obj.jac,
            bounds=(0.0, 1.0),
            method="trf",
            x_scale=1.0,
            max_nfev=max_evaluations,
            xtol=1e-8,
            ftol=1e-8,
            gtol=1e-8,
        )
    except FitStopped:
        interrupted = True
    if obj.best_z is None:  # stopped before the first rollout finished
        obj.best_z, obj.best_cost = np.clip(z0, 0.0, 1.0), math.nan
    return FitResult(
        obj.best_z,
        pset.values(obj.best_z),
        obj.best_cost,
        obj.evaluations,
        interrupted,
        obj.stage,
        time.perf_counter() - t0,
        obj.history,
    )
