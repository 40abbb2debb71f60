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

The code lives in three modules along its seams, and every public name of them is
importable from here: :mod:`heli_mj_controllers.lmi` (block algebra, solve and
re-verification, :class:`SynthesisError`), :mod:`heli_mj_controllers.lmi_bounds`
(structural and gamma bounds) and :mod:`heli_mj_controllers.theorems` (the three
theorems). This module combines them into designs (:func:`separated_design`,
:func:`synthesize`) and holds the corrected design that heli-mj ships.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping
from typing import Any

import numpy as np

from heli_mj_controllers.gains import Gains
from heli_mj_controllers.lmi import (
    DELTA,
    INFEASIBLE,
    NOT_VERIFIED,
    SOLVER_FAILED,
    SOLVER_OPTIONS,
    SOLVER_RETRY_OPTIONS,
    VARIANTS,
    VERDICTS,
    Design,
    PoleRegion,
    SynthesisError,
    SynthesisResult,
    Variant,
    jsonable_params,
)
from heli_mj_controllers.lmi_bounds import (
    gamma_bound_reason,
    gamma_lower_bound,
    observer_dc_gain,
    printed_structural_bound,
    printed_x_block,
    structural_infeasibility,
    theorem4_gamma_floor,
)
from heli_mj_controllers.model import (
    DesignModel,
    design_model,
)
from heli_mj_controllers.params import NOMINAL, HeliParams, initial_state
from heli_mj_controllers.theorems import (
    THEOREM3_NO_GAMMA_BOUND,
    observer_lyapunov_product,
    theorem2,
    theorem2_lmi,
    theorem3,
    theorem3_lmi,
    theorem4,
    theorem4_lmi,
    theorem4_lmi_size,
    theorem4_proof_matrix,
)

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
    return jsonable_params(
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


__all__ = [
    "Variant",
    "Design",
    "VARIANTS",
    "DELTA",
    "SOLVER_OPTIONS",
    "SOLVER_RETRY_OPTIONS",
    "INFEASIBLE",
    "SOLVER_FAILED",
    "NOT_VERIFIED",
    "VERDICTS",
    "SynthesisError",
    "PoleRegion",
    "SynthesisResult",
    "printed_structural_bound",
    "printed_x_block",
    "structural_infeasibility",
    "observer_dc_gain",
    "gamma_lower_bound",
    "theorem4_gamma_floor",
    "gamma_bound_reason",
    "theorem2_lmi",
    "theorem2",
    "theorem3_lmi",
    "THEOREM3_NO_GAMMA_BOUND",
    "theorem3",
    "observer_lyapunov_product",
    "theorem4_lmi",
    "theorem4_lmi_size",
    "theorem4_proof_matrix",
    "theorem4",
    "separated_design",
    "synthesize",
    "CORRECTED_DESIGN",
    "CORRECTED_SEPARATED_DESIGN",
    "smc_constants",
    "corrected_design",
    "design_params_record",
    "corrected_gains",
    "corrected_separated_gains",
]
