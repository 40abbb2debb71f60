r"""LMI synthesis of the observer and controller gains: Theorems 2, 3 and 4 of the paper.

* Theorem 2 (separated observer design, error system (21)): ``H`` and ``L1``.
* Theorem 3 (separated controller design, closed loop (22)): ``Kx``.
* Theorem 4 (integrated design, composite closed loop (23), LMI (24) derived in
  Appendix 10.2 from (26)-(27)): ``Kx``, ``H`` and ``L1`` in one step.

Each theorem comes in two variants:

``"printed"``
    The inequalities as printed, with the Lipschitz bound on
    :math:`\Theta g(x)` (the :math:`\varepsilon_s` terms of Theorem 3 and the
    :math:`\varepsilon_2` terms of Theorem 4). With ``Theta = I4 - B N1`` the
    third column of :math:`\Theta` is zero and :math:`g(x)` has only a third
    entry, so :math:`\Theta g(x) \equiv 0`; the bound is not only useless but makes
    the LMI infeasible for every :math:`\varepsilon` whenever :math:`L_f > 1`
    (:func:`structural_infeasibility`).
``"matched"``
    The same inequalities without exactly those terms: they bound a signal that
    is identically zero. For Theorem 2, which has no such term, both variants
    are the same LMI.

The printed Theorem 4 also has size typos (``M2``, ``M3`` are 4x4, the ``I4`` of
:math:`\Pi_2` is ``[I4; 0]``, the :math:`J_{2,7}` block is :math:`\varepsilon_1 I_6`);
the LMI built here is the one that follows from the proof (see
``docs/paper-notes.md``, which also explains every other reading choice).

Every solve is checked independently of the solver status: the LMI is rebuilt in
numpy from the returned variables and its largest eigenvalue must be negative,
and the Lyapunov matrices must be positive definite; otherwise
:class:`SynthesisError` is raised.

The optional pole regions (:class:`PoleRegion`) and the corrected design
(:func:`corrected_gains`) are heli-mj additions, not in the paper: the printed
design cannot work (see ``docs/paper-notes.md``), so the corrected one keeps the
gains compatible with the 7 Hz measurement filter.
"""

from __future__ import annotations

import copy
import functools
import math
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import cvxpy as cp
import numpy as np

from heli_mj_controllers.gains import Gains
from heli_mj_controllers.model import (
    DesignModel,
    design_model,
    sliding_matrix,
    theta_matrix,
    y1_from_lambda,
    y1_paper,
)
from heli_mj_controllers.params import NOMINAL, HeliParams, initial_state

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


def _sym(X: Any) -> Any:
    return (X + X.T) / 2


def _he(X: Any) -> Any:
    """He(X) = X + X^T (notation of the paper)."""
    return X + X.T


def _assemble(blocks: list[list[Any]], numeric: bool) -> Any:
    """np.block for numbers, cp.bmat for cvxpy expressions (same block layout)."""
    return np.block(blocks) if numeric else cp.bmat(blocks)


def _values(variables: Mapping[str, cp.Variable]) -> dict[str, np.ndarray]:
    """The values of the variables of a problem that :func:`_solve` returned from (solved)."""
    out: dict[str, np.ndarray] = {}
    for name, var in variables.items():
        value = var.value
        assert value is not None, f"{name} has no value after a successful solve"
        out[name] = value
    return out


def _gamma2(g2: cp.Variable | float) -> float:
    """gamma^2 of a solved problem: the variable's value, or the fixed number itself."""
    return float(_values({"g2": g2})["g2"]) if isinstance(g2, cp.Variable) else g2


def _resolve_y1(model: DesignModel, Y1: np.ndarray | None, Lambda: Any) -> np.ndarray:
    if Y1 is not None and Lambda is not None:
        raise ValueError("give either Y1 or Lambda, not both")
    if Lambda is not None:
        return y1_from_lambda(model.B, Lambda)
    Y1 = y1_paper() if Y1 is None else np.asarray(Y1, dtype=float)
    if Y1.shape != (2, 4):
        raise ValueError(f"Y1: expected shape (2, 4), found {Y1.shape}")
    return Y1


def _check_variant(variant: str) -> None:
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


def _jsonable_params(params: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(value, PoleRegion):
            out[key] = value.to_dict()
        elif isinstance(value, np.ndarray):
            out[key] = value.tolist()
        else:
            out[key] = value
    return out


def _region_constraints(AX: Any, X: Any, region: PoleRegion | None, n: int, delta: float) -> list:
    """LMI-region constraints for ``AX`` = (closed-loop matrix) x (Lyapunov matrix).

    ``AX`` is either ``A X`` (controller, X = Z) or ``P A`` (observer, X = P1); both
    forms place the eigenvalues of ``A`` in the region.
    """
    if region is None:
        return []
    cons = []
    if region.alpha > 0.0:
        cons.append(_sym(_he(AX) + 2.0 * region.alpha * X) << -delta * np.eye(n))
    if region.radius is not None:
        r = float(region.radius)
        disk = cp.bmat([[-r * X, AX], [AX.T, -r * X]])
        cons.append(_sym(disk) << -delta * np.eye(2 * n))
    return cons


def _region_max_eig(AX: np.ndarray, X: np.ndarray, region: PoleRegion | None) -> float:
    if region is None:
        return -math.inf
    worst = -math.inf
    if region.alpha > 0.0:
        worst = max(worst, _max_eig(_he(AX) + 2.0 * region.alpha * X))
    if region.radius is not None:
        r = float(region.radius)
        worst = max(worst, _max_eig(np.block([[-r * X, AX], [AX.T, -r * X]])))
    return worst


def _max_eig(S: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvalsh((S + S.T) / 2)))


def _min_eig(S: np.ndarray) -> float:
    return float(np.min(np.linalg.eigvalsh((S + S.T) / 2)))


def _solve_once(problem: cp.Problem, options: Mapping[str, Any]) -> str:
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


def _solve(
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
        status = _solve_once(problem, options)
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


def _verify(
    theorem: str,
    variant: str,
    params: Mapping[str, Any],
    lmi: np.ndarray,
    positive: Mapping[str, np.ndarray],
    region_eigs: Mapping[str, float],
) -> float:
    """Raise unless the rebuilt LMI is negative definite and the Lyapunov matrices positive."""
    lmi_max = _max_eig(lmi)
    if not lmi_max < 0.0:
        raise _fail(
            theorem,
            variant,
            params,
            f"re-verified largest eigenvalue {lmi_max:+.1e} >= 0",
            NOT_VERIFIED,
        )
    for name, X in positive.items():
        lo = _min_eig(X)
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


# ---------------------------------------------------------------------------
# Structural facts (docs/paper-notes.md derives them).
# ---------------------------------------------------------------------------


def printed_structural_bound(eps: float, lipschitz: float) -> float:
    r"""Lower bound on the top-left 2x2 block of the printed x-block, for every Z > 0.

    The x-block of the printed Theorems 3 and 4 after the Schur complement is
    :math:`\mathrm{He}(\Theta A Z - B M_1) + \varepsilon^{-1}\Theta\Theta^\top
    + \varepsilon L_f^2 Z Z`. Its top-left 2x2 principal block is
    :math:`W + W^\top + \varepsilon^{-1} I_2 + \varepsilon L_f^2 (Z_{11}^2 + W^\top W)`
    with :math:`W = Z_{21}`; for a unit vector v and t = |W v|,
    :math:`v^\top(\cdot)v \ge -2t + \varepsilon^{-1} + \varepsilon L_f^2 t^2
    \ge \varepsilon^{-1}(1 - L_f^{-2})`.

    Returns:
        :math:`\varepsilon^{-1}(1 - L_f^{-2})`: positive (so the LMI is infeasible)
        whenever :math:`L_f > 1`.
    """
    return (1.0 - 1.0 / lipschitz**2) / eps


def printed_x_block(
    Z: np.ndarray, M1: np.ndarray, model: DesignModel, Theta: np.ndarray, eps: float
) -> np.ndarray:
    """The x-block of the printed Theorem 3/4 after the Schur complement (numpy)."""
    Lf = model.lipschitz
    return _he(Theta @ model.A @ Z - model.B @ M1) + Theta @ Theta.T / eps + eps * Lf**2 * Z @ Z


def structural_infeasibility(
    theorem: int, variant: str, eps: float, lipschitz: float
) -> str | None:
    """The structural reason why the printed Theorem 3 or 4 cannot be feasible, if any.

    Args:
        theorem: 3 or 4 (Theorem 2 has no Lipschitz term on the plant).
        variant: ``"printed"`` or ``"matched"`` (the matched variant has no such reason).
        eps: eps_s (Theorem 3) or eps2 (Theorem 4).
        lipschitz: L_f.

    Returns:
        A one-line reason, or ``None``.
    """
    if variant != "printed" or theorem not in (3, 4) or lipschitz <= 1.0:
        return None
    name = "eps_s" if theorem == 3 else "eps2"
    bound = printed_structural_bound(eps, lipschitz)
    return (
        f"the top-left 2x2 block of the x-block is >= {name}^-1 (1 - 1/L_f^2) I2 = {bound:.3g} I2 > 0 "
        f"for every Z > 0 because L_f = {lipschitz:.3g} > 1 (the Lipschitz bound on Theta g(x) == 0)"
    )


def observer_dc_gain(model: DesignModel) -> np.ndarray:
    r"""DC gain from the lumped disturbance :math:`\tilde d` to the observer error e (6x2).

    For constant :math:`\tilde d` the error (12)/(21) settles at
    ``e = [0; -Bl^{-1} d]`` for ANY H, L1, because ``B = D Bl``: a matched
    disturbance is indistinguishable from an actuator fault.
    """
    return np.vstack([np.zeros((4, 2)), -np.linalg.inv(model.Bl)])


def gamma_lower_bound(
    theorem: int,
    params: HeliParams = NOMINAL,
    *,
    Cs1: np.ndarray | None = None,
    Cx: np.ndarray | None = None,
    Ce: np.ndarray | None = None,
) -> float:
    r"""Lower bound on the H-infinity level of Theorem 2 or 4 from the DC gains.

    Theorem 2: :math:`\gamma_{s1} > \sigma_{\max}(C_{s1}\, e_{dc})` with
    ``e_dc`` from :func:`observer_dc_gain` (``1/(sqrt(2) b1)`` for ``Cs1 = I6``).

    Theorem 4: at DC the plant settles at ``x = [-(Bl Kx1)^{-1} d; 0]`` whatever
    Kx is; only the angle columns of ``Cx`` see it. Projecting out their range,
    :math:`\gamma > \sigma_{\max}((I - P_a) C_e e_{dc})` for every Kx, where
    :math:`P_a` is the orthogonal projector onto the range of ``Cx[:, :2]``
    (``sqrt(2)/b1`` for the paper's ``Cx = I4``, ``Ce = [I4, 1_{4x2}]``).
    """
    model = design_model(params)
    e_dc = observer_dc_gain(model)
    if theorem == 2:
        Cs1 = np.eye(6) if Cs1 is None else np.asarray(Cs1, dtype=float)
        return float(np.linalg.norm(Cs1 @ e_dc, 2))
    if theorem == 4:
        Cx = np.eye(4) if Cx is None else np.asarray(Cx, dtype=float)
        Ce = _paper_ce() if Ce is None else np.asarray(Ce, dtype=float)
        Ca = Cx[:, :2]
        proj = np.eye(Cx.shape[0]) - Ca @ np.linalg.pinv(Ca)
        return float(np.linalg.norm(proj @ Ce @ e_dc, 2))
    raise ValueError(f"gamma_lower_bound: theorem must be 2 or 4, got {theorem}")


def theorem4_gamma_floor(
    eps1: float, params: HeliParams = NOMINAL, *, Ce: np.ndarray | None = None
) -> float:
    r"""Smallest gamma for which the matched LMI (24) can be feasible at this ``eps1``.

    The principal submatrix of (24) on the rows ``e_f`` (2), ``d`` (2), ``fdot`` (2),
    ``z_c`` (4) and the ``P1 Xi`` column (6) holds only ``M4``, ``R`` and gamma:

    .. math::

        \begin{bmatrix}
          -\mathrm{He}(m B_l) & -m & R & C_{ef}^\top & [-M_4 C,\ R] \\
          \star & -\gamma^2 I_2 & 0 & 0 & 0 \\
          \star & \star & -\gamma^2 I_2 & 0 & 0 \\
          \star & \star & \star & -I_4 & 0 \\
          \star & \star & \star & \star & -\varepsilon_1 I_6
        \end{bmatrix} < 0,
        \qquad m = M_4 C D,\ M_4 C B = m B_l .

    Its Schur complement needs ``He(m Bl) - c m m^T > Cef^T Cef`` with
    ``c = gamma^-2 + eps1^-1`` (the ``R`` and ``M4 C (I - D D^T)`` terms only add to the
    left side's burden). The left side is at most ``Bl^T Bl / c`` (at ``m = Bl^T / c``),
    so the LMI needs :math:`c\,\sigma^2 < 1` with :math:`\sigma = \|C_{ef} B_l^{-1}\|_2`:

    .. math::

        \gamma > \gamma_{\min}(\varepsilon_1) = \frac{\sigma}{\sqrt{1 - \sigma^2/\varepsilon_1}},

    and no gamma at all when ``eps1 <= sigma^2``. For the paper's ``Ce = [I4, 1_{4x2}]``,
    ``sigma = 2/b1`` (5.515; ``sigma^2`` = 30.4). The floor holds for every Y1, eps3, Cx
    and pole region (none of them enters the submatrix); docs/paper-notes.md compares it
    with the computed minimal gammas.

    Returns:
        The floor, or ``inf`` when ``eps1 <= sigma^2``.
    """
    model = design_model(params)
    Ce = _paper_ce() if Ce is None else np.asarray(Ce, dtype=float)
    sigma = float(np.linalg.norm(Ce[:, 4:] @ np.linalg.inv(model.Bl), 2))
    if eps1 <= sigma**2:
        return math.inf
    return sigma / math.sqrt(1.0 - sigma**2 / eps1)


def gamma_bound_reason(name: str, gamma: float, bound: float) -> str:
    """One-line reason for an H-infinity level at or below :func:`gamma_lower_bound`."""
    return (
        f"{name} = {gamma:g} <= {bound:.4g}, the DC-gain lower bound (B = D Bl: the observer "
        f"cannot tell a constant matched disturbance from a fault)"
    )


def _paper_ce() -> np.ndarray:
    """Ce = [Cex, Cef] = [I4, 1_{4x2}] (Section 6)."""
    return np.hstack([np.eye(4), np.ones((4, 2))])


# ---------------------------------------------------------------------------
# Theorem 2: observer (H, L1) for the error system (21).
# ---------------------------------------------------------------------------


def theorem2_lmi(
    Qs: Any, Ms1: Any, Ms2: Any, gamma2: Any, model: DesignModel, Cs1: np.ndarray, numeric: bool
) -> Any:
    """The Theorem 2 matrix (16x16); ``gamma2`` is gamma_s1^2."""
    Ab, Cb, Db = model.Abar, model.Cbar, model.Dbar
    omega11 = _he(Qs @ Ab - Ms1 @ Cb @ Ab - Ms2 @ Cb)
    blocks = [
        [omega11, (Qs - Ms1 @ Cb) @ Db, Cs1.T],
        [((Qs - Ms1 @ Cb) @ Db).T, -gamma2 * np.eye(4), np.zeros((4, 6))],
        [Cs1, np.zeros((6, 4)), -np.eye(6)],
    ]
    return _assemble(blocks, numeric)


def theorem2(
    params: HeliParams = NOMINAL,
    *,
    variant: Variant = "matched",
    gamma_s1: float = 0.55,
    Cs1: np.ndarray | None = None,
    min_gamma: bool = False,
    observer_region: PoleRegion | None = None,
    delta: float = DELTA,
) -> SynthesisResult:
    """Theorem 2: H and L1 of the separated observer design.

    Args:
        params: Plant parameters.
        variant: ``"printed"`` or ``"matched"`` (identical LMIs for Theorem 2).
        gamma_s1: H-infinity level (ignored when ``min_gamma``).
        Cs1: Performance output matrix (6x6); default ``I6``.
        min_gamma: Make gamma_s1^2 a decision variable and minimise it.
        observer_region: Optional pole region for ``Xi Abar - L1 Cbar``.
        delta: Margin of the strict inequalities.

    Returns:
        The result; ``gains.Kx`` is zero (Theorem 3 designs it).

    Raises:
        SynthesisError: infeasible, or the solution fails re-verification.
    """
    _check_variant(variant)
    model = design_model(params)
    Cs1 = np.eye(6) if Cs1 is None else np.asarray(Cs1, dtype=float)
    info = {
        "gamma_s1": None if min_gamma else float(gamma_s1),
        "min_gamma": min_gamma,
        "observer_region": observer_region,
    }
    structural = None
    bound = gamma_lower_bound(2, params, Cs1=Cs1)
    if not min_gamma and gamma_s1 <= bound:
        structural = gamma_bound_reason("gamma_s1", gamma_s1, bound)
    Qs = cp.Variable((6, 6), symmetric=True)
    Ms1 = cp.Variable((6, 4))
    Ms2 = cp.Variable((6, 4))
    g2: cp.Variable | float = cp.Variable(nonneg=True) if min_gamma else float(gamma_s1) ** 2
    lmi = theorem2_lmi(Qs, Ms1, Ms2, g2, model, Cs1, numeric=False)
    PM = Qs @ model.Abar - Ms1 @ model.Cbar @ model.Abar - Ms2 @ model.Cbar
    cons = [_sym(lmi) << -delta * np.eye(16), Qs >> delta * np.eye(6)]
    cons += _region_constraints(PM, Qs, observer_region, 6, delta)
    prob = cp.Problem(cp.Minimize(g2 if min_gamma else 0), cons)
    status, elapsed = _solve(prob, "2", variant, info, structural)
    v = _values({"Qs": Qs, "Ms1": Ms1, "Ms2": Ms2})
    gamma2 = _gamma2(g2)
    lmi_num = theorem2_lmi(v["Qs"], v["Ms1"], v["Ms2"], gamma2, model, Cs1, numeric=True)
    PMn = v["Qs"] @ model.Abar - v["Ms1"] @ model.Cbar @ model.Abar - v["Ms2"] @ model.Cbar
    lmi_max = _verify(
        "2",
        variant,
        info,
        lmi_num,
        {"Qs": v["Qs"]},
        {"observer": _region_max_eig(PMn, v["Qs"], observer_region)},
    )
    H = np.linalg.solve(v["Qs"], v["Ms1"])
    L1 = np.linalg.solve(v["Qs"], v["Ms2"])
    gamma = math.sqrt(gamma2)
    prov = {
        "theorem": 2,
        "variant": variant,
        "parameters": _jsonable_params(
            {
                "gamma_s1": gamma_s1,
                "Cs1": Cs1,
                "min_gamma": min_gamma,
                "observer_region": observer_region,
                "delta": delta,
            }
        ),
        "solver": "CLARABEL",
        "solver_options": dict(SOLVER_OPTIONS),
        "status": status,
        "lmi_max_eig": lmi_max,
        "solve_time_s": elapsed,
        "gamma": gamma,
        "gamma_lower_bound": bound,
    }
    N1 = sliding_matrix(model.B, y1_paper())
    gains = Gains.from_design(np.zeros((2, 4)), H, L1, N1, model, provenance=prov)
    return SynthesisResult(gains, v, lmi_num, lmi_max, gamma, prov)


# ---------------------------------------------------------------------------
# Theorem 3: controller Kx for the closed loop (22).
# ---------------------------------------------------------------------------


def theorem3_lmi(
    Ps: Any,
    Ms3: Any,
    gamma2: Any,
    model: DesignModel,
    Theta: np.ndarray,
    Cs2: np.ndarray,
    variant: str,
    eps_s: float,
    numeric: bool,
) -> Any:
    r"""The Theorem 3 matrix: 14x14 printed, 10x10 matched.

    ``Ps`` is the Lyapunov matrix :math:`Z_s^{-1}` of Appendix 10.1. The (1,2)
    block is ``D`` as printed (not the :math:`\Theta D = 0` of (22), which would
    make the H-infinity condition vacuous).
    """
    A, B, D = model.A, model.B, model.D
    Lf = model.lipschitz
    pi11 = _he(Theta @ A @ Ps - B @ Ms3)
    if variant == "printed":
        pi11 = pi11 + Theta @ Theta.T / eps_s
        blocks = [
            [pi11, D, Ps @ Cs2.T, Ps],
            [D.T, -gamma2 * np.eye(2), np.zeros((2, 4)), np.zeros((2, 4))],
            [Cs2 @ Ps, np.zeros((4, 2)), -np.eye(4), np.zeros((4, 4))],
            [Ps, np.zeros((4, 2)), np.zeros((4, 4)), -np.eye(4) / (eps_s * Lf**2)],
        ]
    else:
        blocks = [
            [pi11, D, Ps @ Cs2.T],
            [D.T, -gamma2 * np.eye(2), np.zeros((2, 4))],
            [Cs2 @ Ps, np.zeros((4, 2)), -np.eye(4)],
        ]
    return _assemble(blocks, numeric)


#: Why Theorem 3 alone has no minimal gamma_s2 worth reporting.
THEOREM3_NO_GAMMA_BOUND = (
    "gamma_s2 has no positive lower bound: D lies in the range of B (a matched disturbance), "
    "so a high-gain Kx drives the D -> x gain to 0 and the 'minimum' is only the solver's "
    "margin with ||Kx|| ~ 1e5; fix gamma_s2 or bound the gains with a controller region"
)


def theorem3(
    params: HeliParams = NOMINAL,
    *,
    variant: Variant = "matched",
    gamma_s2: float = 0.7,
    eps_s: float = 0.01,
    Cs2: np.ndarray | None = None,
    Y1: np.ndarray | None = None,
    Lambda: Any = None,
    min_gamma: bool = False,
    controller_region: PoleRegion | None = None,
    delta: float = DELTA,
) -> SynthesisResult:
    """Theorem 3: Kx of the separated controller design.

    Args:
        params: Plant parameters.
        variant: ``"printed"`` (with the eps_s terms) or ``"matched"`` (without).
        gamma_s2: H-infinity level (ignored when ``min_gamma``).
        eps_s: Young-inequality weight of the printed variant (recorded for matched).
        Cs2: Performance output matrix (4x4); default ``I4``.
        Y1: Sliding-surface design matrix (default the printed ``0.1_{2x4}``).
        Lambda: Alternatively, the sliding-motion matrix (``Y1 = [-Bl^-1 Lambda, 0]``).
        min_gamma: Make gamma_s2^2 a decision variable and minimise it.
        controller_region: Optional pole region for ``Theta A - B Kx``.
        delta: Margin of the strict inequalities.

    Returns:
        The result; ``gains.H`` and ``gains.L1`` are zero (Theorem 2 designs them).

    Raises:
        SynthesisError: infeasible (structurally so for ``printed``), the solution
        fails re-verification, or ``min_gamma`` without a ``controller_region`` (see
        :data:`THEOREM3_NO_GAMMA_BOUND`).
    """
    _check_variant(variant)
    if min_gamma and controller_region is None:
        raise SynthesisError(
            f"Theorem 3 ({variant}): min_gamma without a controller region: "
            + THEOREM3_NO_GAMMA_BOUND
        )
    model = design_model(params)
    Y1 = _resolve_y1(model, Y1, Lambda)
    N1 = sliding_matrix(model.B, Y1)
    Theta = theta_matrix(model.B, N1)
    Cs2 = np.eye(4) if Cs2 is None else np.asarray(Cs2, dtype=float)
    info = {
        "gamma_s2": None if min_gamma else float(gamma_s2),
        "eps_s": float(eps_s),
        "min_gamma": min_gamma,
        "controller_region": controller_region,
    }
    structural = structural_infeasibility(3, variant, eps_s, model.lipschitz)
    n = 14 if variant == "printed" else 10
    Ps = cp.Variable((4, 4), symmetric=True)
    Ms3 = cp.Variable((2, 4))
    g2: cp.Variable | float = cp.Variable(nonneg=True) if min_gamma else float(gamma_s2) ** 2
    lmi = theorem3_lmi(Ps, Ms3, g2, model, Theta, Cs2, variant, eps_s, numeric=False)
    AX = Theta @ model.A @ Ps - model.B @ Ms3
    cons = [_sym(lmi) << -delta * np.eye(n), Ps >> delta * np.eye(4)]
    cons += _region_constraints(AX, Ps, controller_region, 4, delta)
    prob = cp.Problem(cp.Minimize(g2 if min_gamma else 0), cons)
    status, elapsed = _solve(prob, "3", variant, info, structural)
    v = _values({"Ps": Ps, "Ms3": Ms3})
    gamma2 = _gamma2(g2)
    lmi_num = theorem3_lmi(
        v["Ps"], v["Ms3"], gamma2, model, Theta, Cs2, variant, eps_s, numeric=True
    )
    AXn = Theta @ model.A @ v["Ps"] - model.B @ v["Ms3"]
    lmi_max = _verify(
        "3",
        variant,
        info,
        lmi_num,
        {"Ps": v["Ps"]},
        {"controller": _region_max_eig(AXn, v["Ps"], controller_region)},
    )
    Kx = np.linalg.solve(v["Ps"].T, v["Ms3"].T).T  # Kx = Ms3 Ps^-1
    gamma = math.sqrt(gamma2)
    prov = {
        "theorem": 3,
        "variant": variant,
        "parameters": _jsonable_params(
            {
                "gamma_s2": gamma_s2,
                "eps_s": eps_s,
                "Cs2": Cs2,
                "Y1": Y1,
                "Lambda": None if Lambda is None else np.asarray(Lambda, dtype=float),
                "min_gamma": min_gamma,
                "controller_region": controller_region,
                "delta": delta,
            }
        ),
        "solver": "CLARABEL",
        "solver_options": dict(SOLVER_OPTIONS),
        "status": status,
        "lmi_max_eig": lmi_max,
        "solve_time_s": elapsed,
        "gamma": gamma,
    }
    gains = Gains.from_design(Kx, np.zeros((6, 4)), np.zeros((6, 4)), N1, model, provenance=prov)
    return SynthesisResult(gains, v, lmi_num, lmi_max, gamma, prov)


# ---------------------------------------------------------------------------
# Theorem 4: integrated design for the composite closed loop (23).
# ---------------------------------------------------------------------------


def observer_lyapunov_product(v: Mapping[str, Any], model: DesignModel, numeric: bool) -> Any:
    r""":math:`P_1(\Xi\bar A - L_1\bar C)` with :math:`P_1 = \mathrm{diag}(Q, R)`, linear in the variables.

    With ``M2 = Q H1``, ``M3 = Q L11``, ``M4 = R H2``, ``M5 = R L12`` (Theorem 4).
    """
    A, B, C = model.A, model.B, model.C
    Q, M2, M3, M4, M5 = (v[k] for k in ("Q", "M2", "M3", "M4", "M5"))
    return _assemble(
        [[Q @ A - M2 @ C @ A - M3 @ C, Q @ B - M2 @ C @ B], [-M4 @ C @ A - M5 @ C, -M4 @ C @ B]],
        numeric,
    )


def theorem4_lmi(
    v: Mapping[str, Any],
    gamma2: Any,
    model: DesignModel,
    Theta: np.ndarray,
    Cx: np.ndarray,
    Ce: np.ndarray,
    variant: str,
    eps1: float,
    eps2: float,
    eps3: float,
    numeric: bool,
) -> Any:
    r"""The Theorem 4 matrix (24) as it follows from the proof: 36x36 printed, 32x32 matched.

    Block rows: x (4), e (6), dbar (4), z_c (4), Young column
    :math:`B M_1` (4, :math:`-\varepsilon_3^{-1} Z`), Young column
    :math:`[I_4; 0]` (4, :math:`-\varepsilon_3 Z`), observer Lipschitz column
    :math:`P_1\Xi` (6, :math:`-\varepsilon_1 I_6`) and, printed only, the plant
    Lipschitz column ``Z`` (4, :math:`-(\varepsilon_2 L_f^2)^{-1} I_4`).

    Args:
        v: Decision variables Z, Q, R, M1, ..., M5 (cvxpy or numpy).
        gamma2: gamma^2 (number or cvxpy variable).
        model: Design model.
        Theta: I4 - B N1.
        Cx, Ce: Performance output matrices of (23).
        variant: ``"printed"`` or ``"matched"``.
        eps1, eps2, eps3: Young-inequality weights (eps2 unused in matched).
        numeric: Build with numpy (True) or cvxpy (False).
    """
    A, B, C, D = model.A, model.B, model.C, model.D
    Lf = model.lipschitz
    Z, Q, R, M1, M2, M3, M4, M5 = (v[k] for k in ("Z", "Q", "R", "M1", "M2", "M3", "M4", "M5"))
    # numpy arrays (numeric) or cvxpy expressions: one layout for both
    hs: Callable[[list[Any]], Any] = np.hstack if numeric else cp.hstack
    vs: Callable[[list[Any]], Any] = np.vstack if numeric else cp.vstack
    z = np.zeros
    # Pi_1: x-block, coupling [0, B] (the B K_f e_f term), observer block J_{2,2}.
    xi11 = _he(Theta @ A @ Z - B @ M1)
    if variant == "printed":
        xi11 = xi11 + Theta @ Theta.T / eps2
    xi12 = np.hstack([z((4, 4)), B])
    xi22 = _he(Q @ A - M2 @ C @ A - M3 @ C) + eps1 * Lf**2 * np.eye(4)
    xi23 = Q @ B - M2 @ C @ B - A.T @ C.T @ M4.T - C.T @ M5.T
    xi33 = _he(-M4 @ C @ B)
    J22 = vs([hs([xi22, xi23]), hs([xi23.T, xi33])])
    # Pi_2 columns.
    J23 = vs([hs([Q @ D - M2 @ C @ D, z((4, 2))]), hs([-M4 @ C @ D, R])])  # P1 Xi Dbar (6x4)
    J24 = Ce.T  # (6x4)
    J27 = vs([hs([Q - M2 @ C, z((4, 2))]), hs([-M4 @ C, R])])  # P1 Xi (6x6)
    I64 = np.vstack([np.eye(4), z((2, 4))])  # [I4; 0]: Young column of the e_x block
    xi13 = np.hstack([Theta @ D, z((4, 2))])  # D_1 = [Theta D, 0] (= 0 here)
    cols_x = [xi13, Z @ Cx.T, B @ M1, z((4, 4)), z((4, 6))]
    cols_e = [J23, J24, z((6, 4)), I64, J27]
    diag = [-gamma2 * np.eye(4), -np.eye(4), -Z / eps3, -eps3 * Z, -eps1 * np.eye(6)]
    sizes = [4, 4, 4, 4, 6]
    if variant == "printed":
        cols_x.append(Z)
        cols_e.append(z((6, 4)))
        diag.append(-np.eye(4) / (eps2 * Lf**2))
        sizes.append(4)
    rows = [[xi11, xi12, *cols_x], [xi12.T, J22, *cols_e]]
    for i, (d, si) in enumerate(zip(diag, sizes, strict=True)):
        row = [cols_x[i].T, cols_e[i].T]
        for j, sj in enumerate(sizes):
            row.append(d if i == j else z((si, sj)))
        rows.append(row)
    return _assemble(rows, numeric)


def theorem4_lmi_size(variant: str) -> int:
    return 36 if variant == "printed" else 32


def theorem4_proof_matrix(
    v: Mapping[str, np.ndarray],
    gamma2: float,
    model: DesignModel,
    Theta: np.ndarray,
    Cx: np.ndarray,
    Ce: np.ndarray,
    variant: str,
    eps1: float,
    eps2: float,
) -> np.ndarray:
    r"""Inequality (27) before the Young relation and the Schur complements (numpy, 18x18).

    (24) < 0 implies (27) < 0, so this is an independent check of the
    reformulation: x-block :math:`\mathrm{He}((\Theta A - B K_x) Z) (+ \varepsilon_2^{-1}
    \Theta\Theta^\top + \varepsilon_2 L_f^2 Z Z)`, coupling :math:`B K = [B K_x, B]`,
    observer block :math:`J_{2,2}` with :math:`P_1 = \mathrm{diag}(Q, R)`.
    """
    A, B, D = model.A, model.B, model.D
    Lf = model.lipschitz
    Z = v["Z"]
    P1 = np.zeros((6, 6))
    P1[:4, :4] = v["Q"]
    P1[4:, 4:] = v["R"]
    Kx = v["M1"] @ np.linalg.inv(Z)
    H = np.vstack([np.linalg.solve(v["Q"], v["M2"]), np.linalg.solve(v["R"], v["M4"])])
    L1 = np.vstack([np.linalg.solve(v["Q"], v["M3"]), np.linalg.solve(v["R"], v["M5"])])
    Xi = np.eye(6) - H @ model.Cbar
    J11 = _he((Theta @ A - B @ Kx) @ Z)
    if variant == "printed":
        J11 = J11 + Theta @ Theta.T / eps2 + eps2 * Lf**2 * Z @ Z
    J22 = (
        _he(P1 @ (Xi @ model.Abar - L1 @ model.Cbar))
        + P1 @ Xi @ Xi.T @ P1 / eps1
        + eps1 * Lf**2 * model.A0.T @ model.A0
    )
    BK = B @ np.hstack([Kx, np.eye(2)])
    D1 = np.hstack([Theta @ D, np.zeros((4, 2))])
    z = np.zeros
    return np.block(
        [
            [J11, BK, D1, Z @ Cx.T],
            [BK.T, J22, P1 @ Xi @ model.Dbar, Ce.T],
            [D1.T, (P1 @ Xi @ model.Dbar).T, -gamma2 * np.eye(4), z((4, 4))],
            [Cx @ Z, Ce, z((4, 4)), -np.eye(4)],
        ]
    )


def theorem4(
    params: HeliParams = NOMINAL,
    *,
    variant: Variant = "matched",
    gamma: float = 1.0,
    eps1: float = 50.0,
    eps2: float = 5.0,
    eps3: float = 0.015,
    Cx: np.ndarray | None = None,
    Ce: np.ndarray | None = None,
    Y1: np.ndarray | None = None,
    Lambda: Any = None,
    min_gamma: bool = False,
    controller_region: PoleRegion | None = None,
    observer_region: PoleRegion | None = None,
    smc: Mapping[str, float] | None = None,
    delta: float = DELTA,
) -> SynthesisResult:
    """Theorem 4: Kx, H and L1 of the integrated design in one LMI.

    Args:
        params: Plant parameters.
        variant: ``"printed"`` (with the eps2 terms) or ``"matched"`` (without).
        gamma: H-infinity level (ignored when ``min_gamma``).
        eps1, eps2, eps3: Young-inequality weights (eps2 only in ``printed``).
        Cx: Performance matrix of the state (4x4), default ``I4``.
        Ce: Performance matrix of the estimation error (4x6), default ``[I4, 1_{4x2}]``.
        Y1: Sliding-surface design matrix (default the printed ``0.1_{2x4}``).
        Lambda: Alternatively, the sliding-motion matrix (``Y1 = [-Bl^-1 Lambda, 0]``).
        min_gamma: Make gamma^2 a decision variable and minimise it.
        controller_region: Optional pole region for ``Theta A - B Kx`` (Lyapunov Z).
        observer_region: Optional pole region for ``Xi Abar - L1 Cbar`` (Lyapunov P1).
        smc: SMC constants for the returned :class:`Gains` (default: the paper's).
        delta: Margin of the strict inequalities.

    Raises:
        SynthesisError: infeasible (structurally so for ``printed``), or the
        solution fails re-verification.
    """
    _check_variant(variant)
    model = design_model(params)
    Y1 = _resolve_y1(model, Y1, Lambda)
    N1 = sliding_matrix(model.B, Y1)
    Theta = theta_matrix(model.B, N1)
    Cx = np.eye(4) if Cx is None else np.asarray(Cx, dtype=float)
    Ce = _paper_ce() if Ce is None else np.asarray(Ce, dtype=float)
    info: dict[str, Any] = {
        "gamma": None if min_gamma else float(gamma),
        "eps1": float(eps1),
        "eps2": float(eps2),
        "eps3": float(eps3),
        "min_gamma": min_gamma,
        "controller_region": controller_region,
        "observer_region": observer_region,
    }
    if variant == "matched":
        info.pop("eps2")
    structural = structural_infeasibility(4, variant, eps2, model.lipschitz)
    bound = gamma_lower_bound(4, params, Cx=Cx, Ce=Ce)
    if structural is None and not min_gamma and gamma <= bound:
        structural = gamma_bound_reason("gamma", gamma, bound)
    v = {
        "Z": cp.Variable((4, 4), symmetric=True),
        "Q": cp.Variable((4, 4), symmetric=True),
        "R": cp.Variable((2, 2), symmetric=True),
        "M1": cp.Variable((2, 4)),
        "M2": cp.Variable((4, 4)),
        "M3": cp.Variable((4, 4)),
        "M4": cp.Variable((2, 4)),
        "M5": cp.Variable((2, 4)),
    }
    g2: cp.Variable | float = cp.Variable(nonneg=True) if min_gamma else float(gamma) ** 2
    n = theorem4_lmi_size(variant)
    lmi = theorem4_lmi(v, g2, model, Theta, Cx, Ce, variant, eps1, eps2, eps3, numeric=False)
    cons = [_sym(lmi) << -delta * np.eye(n)]
    cons += [v[k] >> delta * np.eye(v[k].shape[0]) for k in ("Z", "Q", "R")]
    AZ = Theta @ model.A @ v["Z"] - model.B @ v["M1"]
    P1 = cp.bmat([[v["Q"], np.zeros((4, 2))], [np.zeros((2, 4)), v["R"]]])
    P1M = observer_lyapunov_product(v, model, numeric=False)
    cons += _region_constraints(AZ, v["Z"], controller_region, 4, delta)
    cons += _region_constraints(P1M, P1, observer_region, 6, delta)
    prob = cp.Problem(cp.Minimize(g2 if min_gamma else 0), cons)
    status, elapsed = _solve(prob, "4", variant, info, structural)
    vn = {k: np.asarray(x.value, dtype=float) for k, x in v.items()}
    gamma2 = _gamma2(g2)
    lmi_num = theorem4_lmi(
        vn, gamma2, model, Theta, Cx, Ce, variant, eps1, eps2, eps3, numeric=True
    )
    P1n = np.zeros((6, 6))
    P1n[:4, :4], P1n[4:, 4:] = vn["Q"], vn["R"]
    AZn = Theta @ model.A @ vn["Z"] - model.B @ vn["M1"]
    P1Mn = observer_lyapunov_product(vn, model, numeric=True)
    lmi_max = _verify(
        "4",
        variant,
        info,
        lmi_num,
        {"Z": vn["Z"], "Q": vn["Q"], "R": vn["R"]},
        {
            "controller": _region_max_eig(AZn, vn["Z"], controller_region),
            "observer": _region_max_eig(P1Mn, P1n, observer_region),
        },
    )
    Kx = np.linalg.solve(vn["Z"].T, vn["M1"].T).T  # Kx = M1 Z^-1 (Z symmetric)
    H = np.vstack([np.linalg.solve(vn["Q"], vn["M2"]), np.linalg.solve(vn["R"], vn["M4"])])
    L1 = np.vstack([np.linalg.solve(vn["Q"], vn["M3"]), np.linalg.solve(vn["R"], vn["M5"])])
    gamma_val = math.sqrt(gamma2)
    prov = {
        "theorem": 4,
        "variant": variant,
        "parameters": _jsonable_params(
            {
                "gamma": gamma,
                "eps1": eps1,
                "eps2": eps2,
                "eps3": eps3,
                "Cx": Cx,
                "Ce": Ce,
                "Y1": Y1,
                "Lambda": None if Lambda is None else np.asarray(Lambda, dtype=float),
                "min_gamma": min_gamma,
                "controller_region": controller_region,
                "observer_region": observer_region,
                "delta": delta,
            }
        ),
        "solver": "CLARABEL",
        "solver_options": dict(SOLVER_OPTIONS),
        "status": status,
        "lmi_max_eig": lmi_max,
        "solve_time_s": elapsed,
        "gamma": gamma_val,
        "gamma_lower_bound": bound,
    }
    gains = Gains.from_design(Kx, H, L1, N1, model, **dict(smc or {}), provenance=prov)
    return SynthesisResult(gains, vn, lmi_num, lmi_max, gamma_val, prov)


# ---------------------------------------------------------------------------
# Separated design (Theorems 2 + 3) and the entry point.
# ---------------------------------------------------------------------------


def separated_design(
    params: HeliParams = NOMINAL,
    *,
    variant: Variant = "matched",
    gamma_s1: float = 0.55,
    gamma_s2: float = 0.7,
    eps_s: float = 0.01,
    Cs1: np.ndarray | None = None,
    Cs2: np.ndarray | None = None,
    Y1: np.ndarray | None = None,
    Lambda: Any = None,
    min_gamma: bool = False,
    controller_region: PoleRegion | None = None,
    observer_region: PoleRegion | None = None,
    smc: Mapping[str, float] | None = None,
    delta: float = DELTA,
) -> tuple[Gains, SynthesisResult, SynthesisResult]:
    """Theorem 2 (H, L1) and Theorem 3 (Kx) combined into one set of gains.

    Returns:
        ``(gains, observer_result, controller_result)``.
    """
    obs = theorem2(
        params,
        variant=variant,
        gamma_s1=gamma_s1,
        Cs1=Cs1,
        min_gamma=min_gamma,
        observer_region=observer_region,
        delta=delta,
    )
    # gamma_s2 is minimised only where a pole region bounds the gains (THEOREM3_NO_GAMMA_BOUND);
    # otherwise min_gamma minimises gamma_s1 and keeps gamma_s2 as given.
    ctl = theorem3(
        params,
        variant=variant,
        gamma_s2=gamma_s2,
        eps_s=eps_s,
        Cs2=Cs2,
        Y1=Y1,
        Lambda=Lambda,
        min_gamma=min_gamma and controller_region is not None,
        controller_region=controller_region,
        delta=delta,
    )
    model = design_model(params)
    prov = {
        "theorem": "2+3",
        "variant": variant,
        "parameters": {**obs.provenance["parameters"], **ctl.provenance["parameters"]},
        "solver": "CLARABEL",
        "status": f"{obs.provenance['status']}/{ctl.provenance['status']}",
        "lmi_max_eig": max(obs.lmi_max_eig, ctl.lmi_max_eig),
        "solve_time_s": obs.provenance["solve_time_s"] + ctl.provenance["solve_time_s"],
        "gamma": {"gamma_s1": obs.gamma, "gamma_s2": ctl.gamma},
        "observer": obs.provenance,
        "controller": ctl.provenance,
    }
    gains = Gains.from_design(
        ctl.gains.Kx,
        obs.gains.H,
        obs.gains.L1,
        ctl.gains.N1,
        model,
        **dict(smc or {}),
        provenance=prov,
    )
    return gains, obs, ctl


def synthesize(
    design: Design = "integrated",
    variant: Variant = "matched",
    gamma: float | None = None,
    min_gamma: bool = False,
    **params: Any,
) -> Gains:
    """Entry point of the CLI: gains of the integrated (Theorem 4) or separated (2 + 3) design.

    Args:
        design: ``"integrated"`` or ``"separated"``.
        variant: ``"printed"`` or ``"matched"``.
        gamma: H-infinity level; for ``separated`` it sets both gamma_s1 and
            gamma_s2 unless those are given in ``params``. ``None``: the paper's.
        min_gamma: Minimise the H-infinity level(s) instead.
        **params: Any other keyword of :func:`theorem4` or :func:`separated_design`
            (``heli``: a :class:`HeliParams`).

    Raises:
        SynthesisError: no verified solution.
    """
    heli = params.pop("heli", NOMINAL)
    if design == "integrated":
        if gamma is not None:
            params["gamma"] = gamma
        return theorem4(heli, variant=variant, min_gamma=min_gamma, **params).gains
    if design == "separated":
        if gamma is not None:
            params.setdefault("gamma_s1", gamma)
            params.setdefault("gamma_s2", gamma)
        return separated_design(heli, variant=variant, min_gamma=min_gamma, **params)[0]
    raise ValueError(f"design must be 'integrated' or 'separated', got {design!r}")


# ---------------------------------------------------------------------------
# Corrected design (heli-mj): see docs/paper-notes.md, "Corrected design".
# ---------------------------------------------------------------------------

#: Parameters of the corrected integrated design (:func:`corrected_gains`); the
#: reasons are in docs/paper-notes.md, "Corrected design". ``Lambda``: sliding
#: motion -diag(2, 4) (elevation, pitch) instead of the unstable printed Y1;
#: ``eps1``, ``eps3``: larger than printed, for a lower minimal gamma and a small Kx
#: (eps3 weighs the Young bound on B Kx e_x); pole regions keep the observer
#: (fault channel at >= 20 rad/s) and the controller below the 44 rad/s filter;
#: ``gamma_factor``: gamma = 1.1 x the minimal gamma, so the solution is interior;
#: ``smc``: the rule of :func:`smc_constants` (Remark 3 with margins, and a
#: linearised switching gain rho0/theta0 = 20 1/s).
CORRECTED_DESIGN: dict[str, Any] = {
    "variant": "matched",
    "Lambda": (2.0, 4.0),
    "eps1": 500.0,
    "eps3": 1.0,
    "controller_region": PoleRegion(alpha=0.5, radius=10.0),
    "observer_region": PoleRegion(alpha=20.0, radius=40.0),
    "gamma_factor": 1.1,
    "smc": {
        "phi_margin": 1.1,
        "varphi_margin": 1.2,
        "epsilon": 0.1,
        "sigma": 0.01,
        "smc_gain": 20.0,
    },
}

#: Parameters of the corrected separated design (:func:`corrected_separated_gains`):
#: the same corrections applied to Theorems 2 and 3 (each gamma 1.1 x its minimum).
CORRECTED_SEPARATED_DESIGN: dict[str, Any] = {
    "variant": "matched",
    "Lambda": (2.0, 4.0),
    "eps_s": 0.01,
    "controller_region": PoleRegion(alpha=0.5, radius=10.0),
    "observer_region": PoleRegion(alpha=20.0, radius=40.0),
    "gamma_factor": 1.1,
    "smc": {
        "phi_margin": 1.1,
        "varphi_margin": 1.2,
        "epsilon": 0.1,
        "sigma": 0.01,
        "smc_gain": 20.0,
    },
}


def smc_constants(
    Kx: np.ndarray,
    N1: np.ndarray,
    model: DesignModel,
    *,
    x0: np.ndarray | None = None,
    phi_margin: float = 1.1,
    varphi_margin: float = 1.2,
    epsilon: float = 0.1,
    sigma: float = 0.01,
    smc_gain: float = 20.0,
) -> dict[str, float]:
    r"""SMC constants that satisfy Remark 3, with a bounded linearised SMC gain.

    ``phi = phi_margin ||x(0)||`` (Remark 3: :math:`\phi \ge \|x(0)\|`),
    ``varphi = varphi_margin * omega * phi`` with :math:`\omega = \|N_1 A - K_x\|`
    (:math:`\varphi > \omega\phi`), and ``theta0 = (varphi + epsilon) / smc_gain`` so
    that near ``s = 0`` the smooth sign is linear feedback of gain ``smc_gain`` (1/s),
    well below the measurement filter bandwidth (44 rad/s).
    """
    x0 = np.asarray(initial_state() if x0 is None else x0, dtype=float)
    omega = float(np.linalg.norm(N1 @ model.A - Kx, 2))
    phi = phi_margin * float(np.linalg.norm(x0))
    varphi = varphi_margin * omega * phi
    return {
        "phi": phi,
        "varphi": varphi,
        "epsilon": epsilon,
        "sigma": sigma,
        "theta0": (varphi + epsilon) / smc_gain,
    }


def _design_record(design: Mapping[str, Any]) -> dict[str, Any]:
    return _jsonable_params(
        {k: (np.asarray(v, dtype=float) if k == "Lambda" else v) for k, v in design.items()}
    )


def corrected_design(params: HeliParams = NOMINAL) -> dict[str, Any]:
    """:data:`CORRECTED_DESIGN` for the nominal model ``params``.

    Everything stays but the Young weight ``eps1`` of the observer's Lipschitz column,
    which scales with the inverse square of the elevation input gain: the design is the
    same in units of thrust (the fault states are volts, so ``P1 Xi Xi^T P1 / eps1``
    grows as ``1/b1^2`` when the same thrust takes more volts). For Table 2 it is 500;
    for the quanser preset (``b1`` 0.0858 against 0.3626) 8931: with 500 its LMI is
    infeasible for every gamma.
    """
    design = dict(CORRECTED_DESIGN)
    design["eps1"] = CORRECTED_DESIGN["eps1"] * (NOMINAL.b1 / params.b1) ** 2
    return design


def design_params_record(params: HeliParams) -> dict[str, Any]:
    """``{"design_params": ...}`` for a design not made on Table 2 (none for Table 2, so that
    the shipped Table 2 designs keep their files; :meth:`Gains.design_params` reads it)."""
    return {} if params == NOMINAL else {"design_params": params.to_dict()}


def _corrected_integrated(design: Mapping[str, Any], params: HeliParams = NOMINAL) -> Gains:
    model = design_model(params)
    kw = {k: v for k, v in design.items() if k not in ("gamma_factor", "smc")}
    r0 = theorem4(params, min_gamma=True, **kw)
    r = theorem4(params, gamma=design["gamma_factor"] * r0.gamma, **kw)
    smc = smc_constants(r.gains.Kx, r.gains.N1, model, **design["smc"])
    prov = {
        **r.provenance,
        "design": "corrected integrated (heli-mj)",
        "gamma_min": r0.gamma,
        "corrected_design": _design_record(design),
        "solve_time_s": r0.provenance["solve_time_s"] + r.provenance["solve_time_s"],
        **design_params_record(params),
    }
    return Gains.from_design(
        r.gains.Kx, r.gains.H, r.gains.L1, r.gains.N1, model, **smc, provenance=prov
    )


def _corrected_separated(design: Mapping[str, Any], params: HeliParams = NOMINAL) -> Gains:
    model = design_model(params)
    kw = {k: v for k, v in design.items() if k not in ("gamma_factor", "smc")}
    _, o0, c0 = separated_design(params, min_gamma=True, **kw)
    fac = design["gamma_factor"]
    g, _, _ = separated_design(params, gamma_s1=fac * o0.gamma, gamma_s2=fac * c0.gamma, **kw)
    smc = smc_constants(g.Kx, g.N1, model, **design["smc"])
    prov = {
        **g.provenance,
        "design": "corrected separated (heli-mj)",
        "gamma_min": {"gamma_s1": o0.gamma, "gamma_s2": c0.gamma},
        "corrected_design": _design_record(design),
        **design_params_record(params),
    }
    return Gains.from_design(g.Kx, g.H, g.L1, g.N1, model, **smc, provenance=prov)


@functools.lru_cache(maxsize=4)
def _corrected_cached(which: str, params: HeliParams) -> Gains:
    # Solved once per process and parameter set: the solves are deterministic (fixed
    # SOLVER_OPTIONS).
    if which == "integrated":
        return _corrected_integrated(corrected_design(params), params)
    return _corrected_separated(CORRECTED_SEPARATED_DESIGN, params)


def corrected_gains(params: HeliParams = NOMINAL) -> Gains:
    """The corrected integrated design (``--gains corrected``); see :data:`CORRECTED_DESIGN`.

    Args:
        params: The nominal model to design on (Table 2; a rig preset's, e.g. the
            quanser one, for ``heli-mj synth --rig quanser --corrected``).

    Raises:
        SynthesisError: if the corrected LMI has no verified solution.
    """
    return copy.deepcopy(_corrected_cached("integrated", params))


def corrected_separated_gains(params: HeliParams = NOMINAL) -> Gains:
    """The corrected separated design (Theorems 2 + 3); see :data:`CORRECTED_SEPARATED_DESIGN`."""
    return copy.deepcopy(_corrected_cached("separated", params))
