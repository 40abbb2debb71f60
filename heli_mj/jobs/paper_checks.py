"""The checks of ``heli-mj paper`` that need no simulation: LMI feasibility of
Theorems 2-4 at the paper's values, the printed gains against eq. (11), Theorem 4's
gamma floor beside the computed minimal gammas, the linearised loops of the corrected
designs with the paper's boundary layer and behind the printed filter read literally,
the corrected designs' parameters, and the claims about the printed values.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from heli_mj.jobs.claim_criteria import NOT_REPRODUCED, REPRODUCED, verdict_text
from heli_mj.jobs.claims import Claim
from heli_mj.jobs.report_text import eigs_text, fmt_value, lmi_text
from heli_mj_controllers import analysis, synthesis
from heli_mj_controllers.gains import Gains, GainsError, observer_matrices
from heli_mj_controllers.model import design_model
from heli_mj_controllers.params import NOMINAL, initial_state

#: Theorem 4 (matched) solved for its minimal gamma at these (eps1, eps3), printed Y1 and
#: no pole regions, for the table of minimal gamma against the floor.
FLOOR_POINTS = (
    (25.0, 0.015),
    (31.0, 0.015),
    (50.0, 0.015),
    (100.0, 0.015),
    (500.0, 0.015),
    (5000.0, 0.015),
    (5e4, 0.0015),
)


#: The floor "hugs" the minimal gamma within this relative gap from eps1 = 50 up, without
#: pole regions (tests/test_report.py holds the report to it).
FLOOR_HUG_EPS1 = 50.0
FLOOR_HUG_REL = 0.01
PAPER_THETA0 = 0.001  #: Section 6
PAPER_SMC_GAIN = 7700.0  #: (7.6 + 0.1)/0.001 1/s, the printed boundary layer


def _try_synth(
    label: str, fn: Callable[..., synthesis.SynthesisResult], **kw: Any
) -> dict[str, Any]:
    """``fn(NOMINAL, **kw)`` as a record: its gamma and largest LMI eigenvalue, or why it
    failed (:data:`synthesis.INFEASIBLE` or the solver's verdict), with the seconds it took."""
    t0 = time.perf_counter()
    try:
        res = fn(NOMINAL, **kw)
    except (synthesis.SynthesisError, GainsError) as exc:
        # the verdict says whether infeasibility is known or the solver failed
        verdict = getattr(exc, "verdict", synthesis.INFEASIBLE)
        return {
            "label": label,
            "feasible": False,
            "verdict": verdict,
            "reason": str(exc),
            "seconds": time.perf_counter() - t0,
        }
    return {
        "label": label,
        "feasible": True,
        "gamma": res.gamma,
        "lmi_max_eig": res.lmi_max_eig,
        "seconds": time.perf_counter() - t0,
    }


def lmi_checks() -> dict[str, Any]:
    """Feasibility of Theorems 2-4 at the paper's values, minimal gammas and their bounds."""
    out: dict[str, Any] = {
        "thm4_printed": _try_synth(
            "Theorem 4, printed, paper values (gamma=1, eps1=50, eps2=5, eps3=0.015, Y1=0.1)",
            synthesis.theorem4,
            variant="printed",
        ),
        "thm4_matched": _try_synth(
            "Theorem 4, matched, gamma=1", synthesis.theorem4, variant="matched"
        ),
        "thm4_matched_min": _try_synth(
            "Theorem 4, matched, minimal gamma",
            synthesis.theorem4,
            variant="matched",
            min_gamma=True,
        ),
        "thm2": _try_synth("Theorem 2, gamma_s1=0.55, Cs1=I6", synthesis.theorem2),
        "thm2_min": _try_synth("Theorem 2, minimal gamma_s1", synthesis.theorem2, min_gamma=True),
        "thm3_printed": _try_synth(
            "Theorem 3, printed, gamma_s2=0.7, eps_s=0.01", synthesis.theorem3, variant="printed"
        ),
        "thm3_matched": _try_synth(
            "Theorem 3, matched, gamma_s2=0.7", synthesis.theorem3, variant="matched"
        ),
    }
    out["thm4_gamma_bound"] = synthesis.gamma_lower_bound(4)
    out["thm2_gamma_bound"] = synthesis.gamma_lower_bound(2)
    out["structural_bound_eps2_5"] = synthesis.printed_structural_bound(5.0, NOMINAL.lipschitz)
    return out


def printed_consistency(g: Gains) -> dict[str, float]:
    """Largest deviation of the printed M, N, G, L from eq. (11) with the printed H, L1."""
    rebuilt = observer_matrices(g.H, g.L1, design_model())
    return {k: float(np.abs(rebuilt[k] - getattr(g, k)).max()) for k in ("M", "N", "G", "L")}


def gamma_floor_table(corrected: Gains | None) -> list[dict[str, Any]]:
    """Minimal gamma of Theorem 4 (matched) against :func:`synthesis.theorem4_gamma_floor`."""
    rows: list[dict[str, Any]] = []
    points: list[dict[str, Any]] = [
        dict(eps1=e1, eps3=e3, label=f"eps1 = {e1:g}, eps3 = {e3:g}, printed Y1", regions=False)
        for e1, e3 in FLOOR_POINTS
    ]
    design = synthesis.CORRECTED_DESIGN
    points.append(
        dict(
            eps1=design["eps1"],
            eps3=FLOOR_POINTS[0][1],
            Lambda=design["Lambda"],
            label="corrected design's Lambda and eps1, the paper's eps3, no pole regions",
            regions=False,
            role="eps3_paper",
        )
    )
    points.append(
        dict(
            eps1=design["eps1"],
            eps3=design["eps3"],
            Lambda=design["Lambda"],
            label="corrected design without its pole regions",
            regions=False,
            role="no_regions",
        )
    )
    for pt in points:
        kw = {k: pt[k] for k in ("eps1", "eps3", "Lambda") if k in pt}
        entry = _try_synth(pt["label"], synthesis.theorem4, variant="matched", min_gamma=True, **kw)
        rows.append(
            {
                **pt,
                "min_gamma": entry.get("gamma"),
                "feasible": entry["feasible"],
                "verdict": entry.get("verdict"),
                "reason": entry.get("reason"),
                "floor": synthesis.theorem4_gamma_floor(pt["eps1"]),
            }
        )
    if corrected is not None:
        prov = corrected.provenance
        rows.append(
            {
                "label": "corrected design (pole regions, Lambda; its provenance)",
                "eps1": design["eps1"],
                "eps3": design["eps3"],
                "regions": True,
                "role": "corrected",
                "min_gamma": prov.get("gamma_min"),
                "feasible": True,
                "verdict": None,
                "reason": None,
                "floor": synthesis.theorem4_gamma_floor(design["eps1"]),
            }
        )
    for r in rows:
        r["Lambda"] = list(r["Lambda"]) if "Lambda" in r else None
        g, f = r["min_gamma"], r["floor"]
        r["ratio"] = g / f if g is not None and math.isfinite(f) else None
    return rows


def boundary_layer_linear(corrected: dict[str, Gains]) -> list[dict[str, Any]]:
    """The corrected designs' linearised loop with their theta0, the paper's theta0 and the
    paper's 7700 1/s gain (``controllers/analysis.py``, 1 ms, 7 Hz filter)."""
    rows = []
    for design in ("integrated", "separated"):
        if design not in corrected:
            continue
        g = corrected[design]
        rho0 = g.varphi + g.epsilon
        for label, theta0 in (
            ("design", g.theta0),
            ("paper theta0 = 0.001", PAPER_THETA0),
            ("paper gain 7700 1/s", rho0 / PAPER_SMC_GAIN),
        ):
            gg = g.with_smc(theta0=theta0)
            rows.append(
                {
                    "design": design,
                    "which": label,
                    "theta0": theta0,
                    "linear_gain": analysis.smc_linear_gain(gg),
                    "spectral_radius_with_filter": analysis.spectral_radius(
                        analysis.closed_loop_matrix(gg)
                    ),
                    "spectral_radius_without_filter": analysis.spectral_radius(
                        analysis.closed_loop_matrix(gg, with_filter=False)
                    ),
                    "noise_rms_u0_V": [float(v) for v in analysis.noise_gain(gg)],
                }
            )
    return rows


def literal_filter_linear(gains: dict[str, Gains]) -> list[dict[str, Any]]:
    """The linearised loop of each design behind the literal filter (tau = 2 pi f0 = 44 s)."""
    f_lit = analysis.literal_filter_hz()
    rows = []
    for name, g in gains.items():
        Acl = analysis.closed_loop_matrix(g, f0=f_lit)
        lam = analysis.continuous_eigs(Acl)
        worst = lam[int(np.argmax(lam.real))]
        rows.append(
            {
                "gains": name,
                "spectral_radius": analysis.spectral_radius(Acl),
                "worst_continuous_eig": [float(worst.real), float(abs(worst.imag))],
            }
        )
    return rows


def corrected_design_record(
    corrected: dict[str, Gains], reports: dict[str, Any]
) -> dict[str, dict[str, Any]]:
    """Every parameter of the corrected designs, readable (values, not dicts)."""
    out: dict[str, dict[str, Any]] = {}
    if "integrated" in corrected:
        g = corrected["integrated"]
        prov = g.provenance
        par = prov.get("parameters", {})
        des = prov.get("corrected_design", {})
        smc = reports.get("corrected-integrated", {}).get("smc", {})
        out["integrated"] = {
            "theorem": prov.get("theorem"),
            "variant": prov.get("variant"),
            "Lambda": des.get("Lambda"),
            "eps1": par.get("eps1"),
            "eps3": par.get("eps3"),
            "eps2": par.get("eps2"),
            "controller_region": des.get("controller_region"),
            "observer_region": des.get("observer_region"),
            "gamma_min": prov.get("gamma_min"),
            "gamma": prov.get("gamma"),
            "gamma_ratio": prov["gamma"] / prov["gamma_min"],
            "gamma_floor": synthesis.theorem4_gamma_floor(par.get("eps1")),
            "gamma_dc_bound": prov.get("gamma_lower_bound"),
            "phi": g.phi,
            "x0_norm": smc.get("x0_norm"),
            "omega": smc.get("omega"),
            "varphi": g.varphi,
            "epsilon": g.epsilon,
            "sigma": g.sigma,
            "theta0": g.theta0,
            "linear_gain": analysis.smc_linear_gain(g),
            "lmi_max_eig": prov.get("lmi_max_eig"),
        }
    if "separated" in corrected:
        g = corrected["separated"]
        prov = g.provenance
        des = prov.get("corrected_design", {})
        gam, gmin = prov.get("gamma", {}), prov.get("gamma_min", {})
        smc = reports.get("corrected-separated", {}).get("smc", {})
        out["separated"] = {
            "theorem": prov.get("theorem"),
            "variant": prov.get("variant"),
            "Lambda": des.get("Lambda"),
            "eps_s": des.get("eps_s"),
            "controller_region": des.get("controller_region"),
            "observer_region": des.get("observer_region"),
            "gamma_s1_min": gmin.get("gamma_s1"),
            "gamma_s1": gam.get("gamma_s1"),
            "gamma_s1_bound": synthesis.gamma_lower_bound(2),
            "gamma_s2_min": gmin.get("gamma_s2"),
            "gamma_s2": gam.get("gamma_s2"),
            "phi": g.phi,
            "x0_norm": smc.get("x0_norm"),
            "omega": smc.get("omega"),
            "varphi": g.varphi,
            "epsilon": g.epsilon,
            "sigma": g.sigma,
            "theta0": g.theta0,
            "linear_gain": analysis.smc_linear_gain(g),
            "lmi_max_eig": prov.get("lmi_max_eig"),
        }
    return out


def lmi_claims(lmi, consistency, reports, floor) -> list[Claim]:
    """The claims about the LMIs, the printed gains and Remark 3 (no simulation)."""
    C: list[Claim] = []

    def add(cid: str, section: str, claim: str, criterion: str, numbers: str, ok: bool) -> None:
        outcome = REPRODUCED if ok else NOT_REPRODUCED
        C.append(
            Claim(
                cid,
                section,
                "printed values",
                claim,
                criterion,
                numbers,
                outcome,
                verdict_text(outcome, ""),
            )
        )

    feas = "the LMI is feasible (CLARABEL, and the rebuilt LMI negative definite)"
    f50 = next((r for r in floor if r["eps1"] == 50.0 and not r["regions"]), None)
    floor_text = f"; floor gamma_min(eps1 = 50) = {f50['floor']:.4g}" if f50 else ""
    add(
        "lmi-thm4-printed",
        "6",
        "Thm 4 solved at gamma=1, eps1=50, eps2=5, eps3=0.015, Y1=0.1 gives the printed gains",
        feas,
        lmi_text(lmi["thm4_printed"]),
        lmi["thm4_printed"]["feasible"],
    )
    add(
        "lmi-thm4-matched",
        "6",
        "Thm 4 without the zero Theta g term (matched) at gamma=1",
        feas,
        lmi_text(lmi["thm4_matched"]) + f"; DC lower bound (any design) "
        f"{lmi['thm4_gamma_bound']:.4g}{floor_text}; minimal gamma: "
        f"{fmt_value(lmi['thm4_matched_min'].get('gamma'), 4)}",
        lmi["thm4_matched"]["feasible"],
    )
    add(
        "lmi-thm2",
        "6",
        "Thm 2 (separated observer) solved with gamma_s1=0.55",
        feas,
        lmi_text(lmi["thm2"]) + f"; lower bound {lmi['thm2_gamma_bound']:.4g}; minimal "
        f"{fmt_value(lmi['thm2_min'].get('gamma'), 4)}",
        lmi["thm2"]["feasible"],
    )
    add(
        "lmi-thm3",
        "6",
        "Thm 3 (separated controller) solved with gamma_s2=0.7, eps_s=0.01",
        "the printed LMI is feasible",
        lmi_text(lmi["thm3_printed"]) + "; matched: " + lmi_text(lmi["thm3_matched"]),
        lmi["thm3_printed"]["feasible"],
    )
    worst = max(consistency.values())
    add(
        "eq11-printed-gains",
        "6",
        "Printed M, N, G, L follow from H, L1 by eq. (11)",
        "largest deviation < 5e-3 (the printed precision propagated through eq. (11))",
        "max deviations "
        + ", ".join(f"{k} {v:.1e}" for k, v in consistency.items())
        + " (after reading the garbled M and recovering L1)",
        worst < 5e-3,
    )
    sm = reports["paper"]["sliding_motion_eigs"]
    add(
        "sliding-motion",
        "4-5",
        "Sliding motion converges to the origin after t_r (Remark 3, Thms 2-4)",
        "every eigenvalue of the sliding motion Bl Y1[:, :2] has Re < 0",
        f"eigenvalues of the sliding motion with Y1 = 0.1: {eigs_text(sm)}",
        all(re < 0 for re, _ in sm),
    )
    smc = reports["paper"]["smc"]
    add(
        "remark3",
        "4, 6",
        "phi = 0.4 with phi >= norm(x(0)) (Remark 3) and varphi > omega phi",
        "both inequalities hold with the printed constants",
        f"norm(x(0)) = {np.linalg.norm(initial_state()):.3f}; omega = "
        f"{fmt_value(smc.get('omega'))}; omega phi = {fmt_value(smc.get('omega_phi'))}",
        bool(smc.get("phi_covers_x0")) and bool(smc.get("varphi_ok")),
    )
    return C
