r"""The LMIs of Theorems 2, 3 and 4 of the paper, built and solved
(:mod:`heli_mj_controllers.synthesis` explains the variants and re-exports them all).

* Theorem 2 (separated observer design, error system (21)): ``H`` and ``L1``.
* Theorem 3 (separated controller design, closed loop (22)): ``Kx``.
* Theorem 4 (integrated design, composite closed loop (23), LMI (24) derived in
  Appendix 10.2 from (26)-(27)): ``Kx``, ``H`` and ``L1`` in one step.

Each ``theoremN_lmi`` builds the inequality in cvxpy or numpy from the same code; each
``theoremN`` solves it (:func:`heli_mj_controllers.lmi.solve`) and re-verifies the
solution in numpy (:func:`heli_mj_controllers.lmi.verify`).

One module of about 610 lines: the three theorems share their blocks, solve and check,
and Theorem 4's LMI, its proof inequality (27) and its solve read best side by side.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import cvxpy as cp
import numpy as np

from heli_mj_controllers.gains import Gains
from heli_mj_controllers.lmi import (
    DELTA,
    SOLVER_OPTIONS,
    PoleRegion,
    SynthesisError,
    SynthesisResult,
    Variant,
    assemble,
    check_variant,
    he,
    jsonable_params,
    region_constraints,
    region_max_eig,
    resolve_y1,
    solve,
    solved_gamma2,
    solved_values,
    sym,
    verify,
)
from heli_mj_controllers.lmi_bounds import (
    gamma_bound_reason,
    gamma_lower_bound,
    paper_ce,
    structural_infeasibility,
)
from heli_mj_controllers.model import (
    DesignModel,
    design_model,
    sliding_matrix,
    theta_matrix,
    y1_paper,
)
from heli_mj_controllers.params import NOMINAL, HeliParams

# ---------------------------------------------------------------------------
# Theorem 2: observer (H, L1) for the error system (21).
# ---------------------------------------------------------------------------


def theorem2_lmi(
    Qs: Any, Ms1: Any, Ms2: Any, gamma2: Any, model: DesignModel, Cs1: np.ndarray, numeric: bool
) -> Any:
    """The Theorem 2 matrix (16x16); ``gamma2`` is gamma_s1^2."""
    Ab, Cb, Db = model.Abar, model.Cbar, model.Dbar
    omega11 = he(Qs @ Ab - Ms1 @ Cb @ Ab - Ms2 @ Cb)
    blocks = [
        [omega11, (Qs - Ms1 @ Cb) @ Db, Cs1.T],
        [((Qs - Ms1 @ Cb) @ Db).T, -gamma2 * np.eye(4), np.zeros((4, 6))],
        [Cs1, np.zeros((6, 4)), -np.eye(6)],
    ]
    return assemble(blocks, numeric)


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
    check_variant(variant)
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
    cons = [sym(lmi) << -delta * np.eye(16), Qs >> delta * np.eye(6)]
    cons += region_constraints(PM, Qs, observer_region, 6, delta)
    prob = cp.Problem(cp.Minimize(g2 if min_gamma else 0), cons)
    status, elapsed = solve(prob, "2", variant, info, structural)
    v = solved_values({"Qs": Qs, "Ms1": Ms1, "Ms2": Ms2})
    gamma2 = solved_gamma2(g2)
    lmi_num = theorem2_lmi(v["Qs"], v["Ms1"], v["Ms2"], gamma2, model, Cs1, numeric=True)
    PMn = v["Qs"] @ model.Abar - v["Ms1"] @ model.Cbar @ model.Abar - v["Ms2"] @ model.Cbar
    lmi_max = verify(
        "2",
        variant,
        info,
        lmi_num,
        {"Qs": v["Qs"]},
        {"observer": region_max_eig(PMn, v["Qs"], observer_region)},
    )
    H = np.linalg.solve(v["Qs"], v["Ms1"])
    L1 = np.linalg.solve(v["Qs"], v["Ms2"])
    gamma = math.sqrt(gamma2)
    prov = {
        "theorem": 2,
        "variant": variant,
        "parameters": jsonable_params(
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
    pi11 = he(Theta @ A @ Ps - B @ Ms3)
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
    return assemble(blocks, numeric)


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
    check_variant(variant)
    if min_gamma and controller_region is None:
        raise SynthesisError(
            f"Theorem 3 ({variant}): min_gamma without a controller region: "
            + THEOREM3_NO_GAMMA_BOUND
        )
    model = design_model(params)
    Y1 = resolve_y1(model, Y1, Lambda)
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
    cons = [sym(lmi) << -delta * np.eye(n), Ps >> delta * np.eye(4)]
    cons += region_constraints(AX, Ps, controller_region, 4, delta)
    prob = cp.Problem(cp.Minimize(g2 if min_gamma else 0), cons)
    status, elapsed = solve(prob, "3", variant, info, structural)
    v = solved_values({"Ps": Ps, "Ms3": Ms3})
    gamma2 = solved_gamma2(g2)
    lmi_num = theorem3_lmi(
        v["Ps"], v["Ms3"], gamma2, model, Theta, Cs2, variant, eps_s, numeric=True
    )
    AXn = Theta @ model.A @ v["Ps"] - model.B @ v["Ms3"]
    lmi_max = verify(
        "3",
        variant,
        info,
        lmi_num,
        {"Ps": v["Ps"]},
        {"controller": region_max_eig(AXn, v["Ps"], controller_region)},
    )
    Kx = np.linalg.solve(v["Ps"].T, v["Ms3"].T).T  # Kx = Ms3 Ps^-1
    gamma = math.sqrt(gamma2)
    prov = {
        "theorem": 3,
        "variant": variant,
        "parameters": jsonable_params(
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
    return assemble(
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
    xi11 = he(Theta @ A @ Z - B @ M1)
    if variant == "printed":
        xi11 = xi11 + Theta @ Theta.T / eps2
    xi12 = np.hstack([z((4, 4)), B])
    xi22 = he(Q @ A - M2 @ C @ A - M3 @ C) + eps1 * Lf**2 * np.eye(4)
    xi23 = Q @ B - M2 @ C @ B - A.T @ C.T @ M4.T - C.T @ M5.T
    xi33 = he(-M4 @ C @ B)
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
    return assemble(rows, numeric)


def theorem4_lmi_size(variant: str) -> int:
    return 36 if variant == "printed" else 32


def _observer_lyapunov(v: Mapping[str, np.ndarray]) -> np.ndarray:
    """Theorem 4's observer Lyapunov matrix P1 = diag(Q, R) of solved values (6x6)."""
    return np.block([[v["Q"], np.zeros((4, 2))], [np.zeros((2, 4)), v["R"]]])


def _observer_gains(v: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Theorem 4's observer gains of solved values: H = P1^-1 [M2; M4] and
    L1 = P1^-1 [M3; M5], block by block."""
    H = np.vstack([np.linalg.solve(v["Q"], v["M2"]), np.linalg.solve(v["R"], v["M4"])])
    L1 = np.vstack([np.linalg.solve(v["Q"], v["M3"]), np.linalg.solve(v["R"], v["M5"])])
    return H, L1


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
    P1 = _observer_lyapunov(v)
    Kx = v["M1"] @ np.linalg.inv(Z)
    H, L1 = _observer_gains(v)
    Xi = np.eye(6) - H @ model.Cbar
    J11 = he((Theta @ A - B @ Kx) @ Z)
    if variant == "printed":
        J11 = J11 + Theta @ Theta.T / eps2 + eps2 * Lf**2 * Z @ Z
    J22 = (
        he(P1 @ (Xi @ model.Abar - L1 @ model.Cbar))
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
    check_variant(variant)
    model = design_model(params)
    Y1 = resolve_y1(model, Y1, Lambda)
    N1 = sliding_matrix(model.B, Y1)
    Theta = theta_matrix(model.B, N1)
    Cx = np.eye(4) if Cx is None else np.asarray(Cx, dtype=float)
    Ce = paper_ce() if Ce is None else np.asarray(Ce, dtype=float)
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
    cons = [sym(lmi) << -delta * np.eye(n)]
    cons += [v[k] >> delta * np.eye(v[k].shape[0]) for k in ("Z", "Q", "R")]
    AZ = Theta @ model.A @ v["Z"] - model.B @ v["M1"]
    P1 = cp.bmat([[v["Q"], np.zeros((4, 2))], [np.zeros((2, 4)), v["R"]]])
    P1M = observer_lyapunov_product(v, model, numeric=False)
    cons += region_constraints(AZ, v["Z"], controller_region, 4, delta)
    cons += region_constraints(P1M, P1, observer_region, 6, delta)
    prob = cp.Problem(cp.Minimize(g2 if min_gamma else 0), cons)
    status, elapsed = solve(prob, "4", variant, info, structural)
    vn = solved_values(v)
    gamma2 = solved_gamma2(g2)
    lmi_num = theorem4_lmi(
        vn, gamma2, model, Theta, Cx, Ce, variant, eps1, eps2, eps3, numeric=True
    )
    P1n = _observer_lyapunov(vn)
    AZn = Theta @ model.A @ vn["Z"] - model.B @ vn["M1"]
    P1Mn = observer_lyapunov_product(vn, model, numeric=True)
    lmi_max = verify(
        "4",
        variant,
        info,
        lmi_num,
        {"Z": vn["Z"], "Q": vn["Q"], "R": vn["R"]},
        {
            "controller": region_max_eig(AZn, vn["Z"], controller_region),
            "observer": region_max_eig(P1Mn, P1n, observer_region),
        },
    )
    Kx = np.linalg.solve(vn["Z"].T, vn["M1"].T).T  # Kx = M1 Z^-1 (Z symmetric)
    H, L1 = _observer_gains(vn)
    gamma_val = math.sqrt(gamma2)
    prov = {
        "theorem": 4,
        "variant": variant,
        "parameters": jsonable_params(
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
