r"""The building blocks of the LMI syntheses (:mod:`heli_mj_controllers.synthesis`).

What Theorems 2, 3 and 4 share: the variants and solver settings, the error a failed
design raises (:class:`SynthesisError`, with its verdict), pole regions, the result of
one theorem, the block algebra that builds an LMI in cvxpy or in numpy from the same
code (:func:`sym`, :func:`he`, :func:`assemble`), the solve with its retries
(:func:`solve`) and the independent re-verification in numpy (:func:`verify`).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import cvxpy as cp
import numpy as np

from heli_mj_controllers.gains import Gains
from heli_mj_controllers.model import (
    DesignModel,
    y1_from_lambda,
    y1_paper,
)

Variant = Literal["printed", "matched"]
Design = Literal["integrated", "separated"]
VARIANTS: tuple[str, ...] = ("printed", "matched")

#: Strict inequalities ``X < 0`` are imposed as ``X <= -DELTA I`` (and ``P >= DELTA I``).
DELTA = 1e-6

#: Fixed CLARABEL settings, so that a design is the same on every call.
SOLVER_OPTIONS: dict[str, Any] = {
    "max_iter": 500,
    "tol_gap_abs": 1e-9,
    "tol_gap_rel": 1e-9,
    "tol_feas": 1e-9,
}


#: Settings tried, in order, when CLARABEL fails (raises or ends on a status that is
#: neither a solution nor a certificate of infeasibility): clarabel 0.11 ends on
#: ``NumericalError`` for Theorem 4 at eps1 = 25 with :data:`SOLVER_OPTIONS`, where a
#: stronger static regularisation finds the certificate of infeasibility that 0.10 finds.
#: A solve that succeeds on the first try never reaches them (so no design changes).
SOLVER_RETRY_OPTIONS: tuple[dict[str, Any], ...] = (
    {**SOLVER_OPTIONS, "static_regularization_constant": 1e-7},
    {**SOLVER_OPTIONS, "static_regularization_constant": 1e-6},
)

#: The verdicts a :class:`SynthesisError` carries.
INFEASIBLE = "infeasible"  #: a certificate of infeasibility, a structural or a DC-gain reason
SOLVER_FAILED = "solver failed"  #: no solution and no certificate: feasibility is unknown
NOT_VERIFIED = "not verified"  #: the solver's solution fails the re-verification in numpy
VERDICTS = (INFEASIBLE, SOLVER_FAILED, NOT_VERIFIED)


class SynthesisError(RuntimeError):
    """An LMI has no (verified) solution.

    The message is one line: theorem, variant, parameters and the reason (the
    solver status, the structural reason when it is known, or the re-verified
    largest eigenvalue).

    Attributes:
        verdict: One of :data:`VERDICTS`: ``"infeasible"`` only where infeasibility is
            known (the solver's certificate, a structural or DC-gain reason);
            ``"solver failed"`` where the solver gave neither a solution nor a
            certificate (after :data:`SOLVER_RETRY_OPTIONS`); ``"not verified"`` where
            its solution fails the re-verification.
    """

    def __init__(self, message: str, verdict: str = INFEASIBLE) -> None:
        if verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {verdict!r}")
        super().__init__(message)
        self.verdict = verdict

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.verdict))


@dataclass(frozen=True)
class PoleRegion:
    r"""An LMI region for the eigenvalues of a closed-loop matrix (heli-mj addition).

    Eigenvalues ``lam`` are kept in ``Re(lam) < -alpha`` and ``|lam| < radius``
    (Chilali & Gahinet regions, imposed with the same Lyapunov matrix as the
    H-infinity inequality, which is conservative but keeps the problem one LMI).

    Attributes:
        alpha: Minimum decay rate, 1/s (``0`` only asks for stability).
        radius: Maximum eigenvalue magnitude, rad/s (``None``: no bound).
    """

    alpha: float = 0.0
    radius: float | None = None

    def to_dict(self) -> dict[str, float | None]:
        return {"alpha": self.alpha, "radius": self.radius}


@dataclass
class SynthesisResult:
    """One solved (and re-verified) theorem.

    Attributes:
        gains: The gains (only the blocks the theorem designs are meaningful for
            Theorems 2 and 3 alone; see :func:`separated_design`).
        variables: The LMI decision variables at the solution (numpy arrays).
        lmi: The full LMI matrix rebuilt in numpy from ``variables``.
        lmi_max_eig: Largest eigenvalue of ``lmi`` (negative).
        gamma: The H-infinity level used, or the minimal one when minimised.
        provenance: What is stored in ``gains.provenance``.
    """

    gains: Gains
    variables: dict[str, np.ndarray]
    lmi: np.ndarray
    lmi_max_eig: float
    gamma: float
    provenance: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------
# Helpers shared by the three theorems.
# ---------------------------------------------------------------------------


def sym(X: Any) -> Any:
    return (X + X.T) / 2


def he(X: Any) -> Any:
    """He(X) = X + X^T (notation of the paper)."""
    return X + X.T


def assemble(blocks: list[list[Any]], numeric: bool) -> Any:
    """np.block for numbers, cp.bmat for cvxpy expressions (same block layout)."""
    return np.block(blocks) if numeric else cp.bmat(blocks)


def solved_values(variables: Mapping[str, cp.Variable]) -> dict[str, np.ndarray]:
    """The values of the variables of a problem that :func:`solve` returned from (solved)."""
    out: dict[str, np.ndarray] = {}
    for name, var in variables.items():
        value = var.value
        assert value is not None, f"{name} has no value after a successful solve"
        out[name] = value
    return out


def solved_gamma2(g2: cp.Variable | float) -> float:
    """gamma^2 of a solved problem: the variable's value, or the fixed number itself."""
    return float(solved_values({"g2": g2})["g2"]) if isinstance(g2, cp.Variable) else g2


def resolve_y1(model: DesignModel, Y1: np.ndarray | None, Lambda: Any) -> np.ndarray:
    if Y1 is not None and Lambda is not None:
        raise ValueError("give either Y1 or Lambda, not both")
    if Lambda is not None:
        return y1_from_lambda(model.B, Lambda)
    Y1 = y1_paper() if Y1 is None else np.asarray(Y1, dtype=float)
    if Y1.shape != (2, 4):
        raise ValueError(f"Y1: expected shape (2, 4), found {Y1.shape}")
    return Y1


def check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")


def _fmt_params(params: Mapping[str, Any]) -> str:
    """Scalars of a parameter dict as ``k=v`` (matrices are left out of one-line messages)."""
    parts = []
    for key, value in params.items():
        if isinstance(value, bool) or value is None:
            parts.append(f"{key}={value}")
        elif isinstance(value, (int, float)):
            parts.append(f"{key}={value:g}")
        elif isinstance(value, PoleRegion):
            parts.append(f"{key}=(alpha={value.alpha:g}, radius={value.radius})")
        elif isinstance(value, dict) and set(value) == {"alpha", "radius"}:
            parts.append(f"{key}=(alpha={value['alpha']:g}, radius={value['radius']})")
    return ", ".join(parts)


def _fail(
    theorem: str, variant: str, params: Mapping[str, Any], reason: str, verdict: str = INFEASIBLE
) -> SynthesisError:
    return SynthesisError(
        f"Theorem {theorem} ({variant}): {_fmt_params(params)}: {reason}", verdict
    )


def jsonable_params(params: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(value, PoleRegion):
            out[key] = value.to_dict()
        elif isinstance(value, np.ndarray):
            out[key] = value.tolist()
        else:
            out[key] = value
    return out


def region_constraints(AX: Any, X: Any, region: PoleRegion | None, n: int, delta: float) -> list:
    """LMI-region constraints for ``AX`` = (closed-loop matrix) x (Lyapunov matrix).

    ``AX`` is either ``A X`` (controller, X = Z) or ``P A`` (observer, X = P1); both
    forms place the eigenvalues of ``A`` in the region.
    """
    if region is None:
        return []
    cons = []
    if region.alpha > 0.0:
        cons.append(sym(he(AX) + 2.0 * region.alpha * X) << -delta * np.eye(n))
    if region.radius is not None:
        r = float(region.radius)
        disk = cp.bmat([[-r * X, AX], [AX.T, -r * X]])
        cons.append(sym(disk) << -delta * np.eye(2 * n))
    return cons


def region_max_eig(AX: np.ndarray, X: np.ndarray, region: PoleRegion | None) -> float:
    if region is None:
        return -math.inf
    worst = -math.inf
    if region.alpha > 0.0:
        worst = max(worst, max_eig(he(AX) + 2.0 * region.alpha * X))
    if region.radius is not None:
        r = float(region.radius)
        worst = max(worst, max_eig(np.block([[-r * X, AX], [AX.T, -r * X]])))
    return worst


def max_eig(S: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvalsh((S + S.T) / 2)))


def min_eig(S: np.ndarray) -> float:
    return float(np.min(np.linalg.eigvalsh((S + S.T) / 2)))


def solve_once(problem: cp.Problem, options: Mapping[str, Any]) -> str:
    """One CLARABEL solve: its status, or ``"error: ..."`` where cvxpy raises."""
    try:
        with warnings.catch_warnings():
            # cvxpy warns on inaccurate solutions; the status is reported (and re-verified) below
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **options)
    except cp.error.SolverError as exc:
        return "error: " + str(exc).replace("\n", " ")
    return str(problem.status)


_SOLVED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
_CERTIFIED_INFEASIBLE = (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)


def solve(
    problem: cp.Problem,
    theorem: str,
    variant: str,
    params: Mapping[str, Any],
    structural: str | None,
) -> tuple[str, float]:
    """Solve with :data:`SOLVER_OPTIONS`, then :data:`SOLVER_RETRY_OPTIONS` while the
    solver ends with neither a solution nor a certificate of infeasibility.

    Raises:
        SynthesisError: verdict ``"infeasible"`` on a certificate of infeasibility (or a
            structural reason), ``"solver failed"`` when every attempt failed.
    """
    t0 = time.perf_counter()
    failures: list[str] = []
    for options in (SOLVER_OPTIONS, *SOLVER_RETRY_OPTIONS):
        status = solve_once(problem, options)
        if status in _SOLVED:
            return status, time.perf_counter() - t0
        if status in _CERTIFIED_INFEASIBLE:
            reason = f"solver status {status}"
            if failures:
                reason += f" (after: {'; '.join(failures)})"
            if structural:
                reason += f"; structural: {structural}"
            raise _fail(theorem, variant, params, reason)
        extra = {k: v for k, v in options.items() if SOLVER_OPTIONS.get(k) != v}
        failures.append(f"{status} with {extra or 'the fixed settings'}")
    if structural:
        # the structural reason proves infeasibility whatever the solver did
        raise _fail(
            theorem,
            variant,
            params,
            f"solver failed ({'; '.join(failures)}); structural: {structural}",
        )
    raise _fail(theorem, variant, params, f"solver failed ({'; '.join(failures)})", SOLVER_FAILED)


def verify(
    theorem: str,
    variant: str,
    params: Mapping[str, Any],
    lmi: np.ndarray,
    positive: Mapping[str, np.ndarray],
    region_eigs: Mapping[str, float],
) -> float:
    """Raise unless the rebuilt LMI is negative definite and the Lyapunov matrices positive."""
    lmi_max = max_eig(lmi)
    if not lmi_max < 0.0:
        raise _fail(
            theorem,
            variant,
            params,
            f"re-verified largest eigenvalue {lmi_max:+.1e} >= 0",
            NOT_VERIFIED,
        )
    for name, X in positive.items():
        lo = min_eig(X)
        if not lo > 0.0:
            raise _fail(
                theorem,
                variant,
                params,
                f"re-verified {name} smallest eigenvalue {lo:+.1e} <= 0",
                NOT_VERIFIED,
            )
    for name, worst in region_eigs.items():
        if not worst < 0.0:
            raise _fail(
                theorem,
                variant,
                params,
                f"re-verified {name} pole-region LMI largest eigenvalue {worst:+.1e} >= 0",
                NOT_VERIFIED,
            )
    return lmi_max
