"""The sections of the paper report on the corrected design, Theorem 4's gamma floor,
the paper's boundary layer and the printed filter read literally (markdown lines from
the records of :class:`heli_mj.jobs.paper_results.PaperResults`)."""

from __future__ import annotations

import math
from typing import Any

from heli_mj.jobs.paper_checks import FLOOR_HUG_EPS1, FLOOR_HUG_REL
from heli_mj.jobs.paper_results import PaperResults
from heli_mj.jobs.report_text import fmt_value, noise_text, solve_verdict, table_cell
from heli_mj.records.metrics import success
from heli_mj_controllers.params import NOMINAL

#: Why each parameter of the corrected designs has its value: the reasons of
#: docs/paper-notes.md ("Corrected design") and of synthesis.CORRECTED_DESIGN's comment.
DESIGN_REASONS = {
    "variant": "the printed Theorem 4 (and 3) is infeasible for every eps2 (eps_s) because "
    "L_f > 1; matched drops exactly the Lipschitz terms on Theta g(x) == 0",
    "Lambda": "the printed Y1 = 0.1 gives a sliding motion with eigenvalues 0 and +0.0725 (not "
    "asymptotically stable); Y1 = [-Bl^-1 Lambda, 0] gives -Lambda: elevation 2 1/s "
    "(it needs volts: b1 is small), pitch 4 1/s",
    "eps1": "a lower minimal gamma (the floor below falls from 8.81 at the printed 50 to 5.69)",
    "eps3": "a small Kx: eps3 weighs the Young bound on B Kx e_x, and a small Kx keeps omega, "
    "hence varphi, hence the initial voltages small",
    "eps2": "not used: the matched variant drops the eps2 terms (recorded as given)",
    "eps_s": "as printed; not used by the matched Theorem 3 (recorded as given)",
    "controller_region": "keeps the state feedback slow compared with the 44 rad/s filter",
    "observer_region": "fault estimation fast enough for the 0.25 Hz oscillating fault, below "
    "the 44 rad/s filter",
    "gamma": "1.1 x the minimal gamma of the same LMI: an interior solution, so the design is "
    "deterministic",
    "gamma_s2": "1.1 x its minimum; Theorem 3 alone has no positive lower bound (D lies in the "
    "range of B), so the minimum is set by the controller pole region, not the plant",
    "phi": "Remark 3 (phi >= norm(x(0))) with a 10 % margin",
    "varphi": "Remark 3 (varphi > omega phi) with a 20 % margin",
    "theta0": "(varphi + epsilon)/20: a linearised switching gain rho0/theta0 of 20 1/s, below "
    "the filter bandwidth",
    "epsilon": "as printed",
    "sigma": "as printed",
}


def _region(r: dict[str, Any] | None) -> str:
    if not r:
        return "none"
    rad = r.get("radius")
    return f"Re < -{r['alpha']:g}" + (f", abs(lambda) < {rad:g}" if rad is not None else "")


def _lam(values: Any) -> str:
    return "diag(" + ", ".join(f"{v:g}" for v in values) + ")" if values else "n/a"


def corrected_design_lines(rec: dict[str, dict[str, Any]]) -> list[str]:
    """'The corrected design': every parameter of both designs and why it has its value."""
    if not rec:
        return []
    i, s = rec.get("integrated", {}), rec.get("separated", {})
    why = DESIGN_REASONS
    L = [
        "## The corrected design\n",
        "The printed design cannot work (unstable sliding surface, infeasible LMIs, a 7700 1/s "
        "switching gain behind the filter), so heli-mj runs a corrected one (`--gains "
        "corrected`, shipped in `controllers/data/`, solved by "
        "`controllers/synthesis.py:corrected_gains` and `corrected_separated_gains` from "
        "`CORRECTED_DESIGN` and `CORRECTED_SEPARATED_DESIGN`). Every parameter, as the "
        "shipped gains' provenance records it, and why it has that value "
        "(`docs/paper-notes.md`, 'Corrected design'):\n",
        "| parameter | integrated (Theorem 4) | separated (Theorems 2 + 3) | why |",
        "|---|---|---|---|",
    ]

    def row(name: str, a: str, b: str, reason: str) -> None:
        L.append(f"| {name} | {a} | {b} | {table_cell(reason)} |")

    row("variant", str(i.get("variant", "n/a")), str(s.get("variant", "n/a")), why["variant"])
    row(
        "sliding surface Y1 = [-Bl^-1 Lambda, 0], Lambda (1/s)",
        _lam(i.get("Lambda")),
        _lam(s.get("Lambda")),
        why["Lambda"],
    )
    row("eps1", fmt_value(i.get("eps1")), "n/a (Theorem 2 has no Lipschitz term)", why["eps1"])
    row("eps3", fmt_value(i.get("eps3")), "n/a", why["eps3"])
    row(
        "eps2 / eps_s",
        f"eps2 {fmt_value(i.get('eps2'))}",
        f"eps_s {fmt_value(s.get('eps_s'))}",
        why["eps2"] + "; " + why["eps_s"],
    )
    row(
        "controller pole region (Theta A - B Kx)",
        _region(i.get("controller_region")),
        _region(s.get("controller_region")),
        why["controller_region"],
    )
    row(
        "observer pole region (Xi Abar - L1 Cbar)",
        _region(i.get("observer_region")),
        _region(s.get("observer_region")),
        why["observer_region"],
    )
    row(
        "H-infinity level",
        f"gamma {fmt_value(i.get('gamma'), 4)} = {fmt_value(i.get('gamma_ratio'), 4)} x its minimum "
        f"{fmt_value(i.get('gamma_min'), 4)} (floor at eps1 = {fmt_value(i.get('eps1'))}: "
        f"{fmt_value(i.get('gamma_floor'), 4)}; DC bound {fmt_value(i.get('gamma_dc_bound'), 4)})",
        f"gamma_s1 {fmt_value(s.get('gamma_s1'), 4)} = "
        f"{fmt_value(_ratio(s.get('gamma_s1'), s.get('gamma_s1_min')), 4)} x its minimum "
        f"{fmt_value(s.get('gamma_s1_min'), 4)} (DC bound {fmt_value(s.get('gamma_s1_bound'), 4)}: "
        f"tight); gamma_s2 {fmt_value(s.get('gamma_s2'), 4)} = "
        f"{fmt_value(_ratio(s.get('gamma_s2'), s.get('gamma_s2_min')), 4)} x its minimum "
        f"{fmt_value(s.get('gamma_s2_min'), 4)}",
        why["gamma"] + "; gamma_s2: " + why["gamma_s2"],
    )
    row("Cx, Ce / Cs1, Cs2", "Cx = I4, Ce = [I4, 1_{4x2}]", "Cs1 = I6, Cs2 = I4", "as printed")
    row(
        "phi",
        f"{fmt_value(i.get('phi'))} = 1.1 x norm(x(0)) = 1.1 x {fmt_value(i.get('x0_norm'))}",
        f"{fmt_value(s.get('phi'))}",
        why["phi"],
    )
    row(
        "omega = norm(N1 A - Kx)",
        fmt_value(i.get("omega")),
        fmt_value(s.get("omega")),
        "follows from Kx; sets varphi",
    )
    row(
        "varphi",
        f"{fmt_value(i.get('varphi'))} = 1.2 omega phi",
        f"{fmt_value(s.get('varphi'))}",
        why["varphi"],
    )
    row("epsilon", fmt_value(i.get("epsilon")), fmt_value(s.get("epsilon")), why["epsilon"])
    row("sigma", fmt_value(i.get("sigma")), fmt_value(s.get("sigma")), why["sigma"])
    row(
        "theta0",
        f"{fmt_value(i.get('theta0'))} (rho0/theta0 = {fmt_value(i.get('linear_gain'))} 1/s)",
        f"{fmt_value(s.get('theta0'))} (rho0/theta0 = {fmt_value(s.get('linear_gain'))} 1/s)",
        why["theta0"],
    )
    row(
        "largest LMI eigenvalue at the solution",
        f"{i.get('lmi_max_eig', math.nan):.2e}",
        f"{s.get('lmi_max_eig', math.nan):.2e}",
        "re-verified in numpy (negative)",
    )
    L.append("")
    if i:
        L.append(
            f"**Two gammas.** The summary's minimal gamma {fmt_value(i.get('paper_min'), 4)} "
            f"belongs to Theorem 4 (matched) at the paper's own values (eps1 = 50, eps3 = "
            f"0.015, the printed Y1, no pole regions). The corrected design uses gamma "
            f"{fmt_value(i.get('gamma'), 4)}: 1.1 x {fmt_value(i.get('gamma_min'), 4)}, the minimum of "
            f"*its* LMI (eps1 = {fmt_value(i.get('eps1'))}, eps3 = {fmt_value(i.get('eps3'))}, "
            f"Lambda, pole regions). It is lower because eps1 = {fmt_value(i.get('eps1'))} lowers "
            f"the LMI's floor from {fmt_value(i.get('paper_floor'), 4)} to "
            f"{fmt_value(i.get('gamma_floor'), 4)} (next section; with the paper's eps3 = 0.015 "
            f"the minimum is {fmt_value(i.get('eps3_paper_min'), 4)}). What keeps it above the "
            f"floor is eps3 = {fmt_value(i.get('eps3'))}, chosen for a small Kx: it raises the "
            f"minimum to {fmt_value(i.get('no_region_min'), 4)} without pole regions; the pole "
            f"regions add almost nothing ({fmt_value(i.get('gamma_min'), 4)}). Gains: "
            f"`gains/corrected-integrated.json`, `gains/corrected-separated.json`.\n"
        )
    return L


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


def floor_lines(rows: list[dict[str, Any]], lmi: dict[str, Any]) -> list[str]:
    sigma = 2.0 / NOMINAL.b1
    L = [
        "## How low gamma can go in Theorem 4: the floor gamma_min(eps1)\n",
        f"The DC bound {lmi['thm4_gamma_bound']:.4g} (sqrt(2)/b1) holds for every design; the "
        f"matched LMI (24) has a tighter floor of its own. Its principal submatrix on the rows "
        f"e_f, d, fdot, z_c and the P1 Xi column holds only M4, R and gamma, and its Schur "
        f"complement needs He(m Bl) - (gamma^-2 + eps1^-1) m m^T > Cef^T Cef (m = M4 C D); the "
        f"left side is at most Bl^T Bl / (gamma^-2 + eps1^-1), so\n",
        "    gamma > gamma_min(eps1) = sigma / sqrt(1 - sigma^2 / eps1),   "
        "sigma = norm(Cef Bl^-1) = 2/b1\n",
        f"(sigma = {sigma:.4g}; no gamma at all for eps1 <= sigma^2 = {sigma**2:.4g}). It holds "
        f"for every Y1, eps3, Cx and pole region. Derivation: `docs/paper-notes.md`; code: "
        f"`controllers/synthesis.py:theorem4_gamma_floor`.\n",
        "| LMI | eps1 | eps3 | pole regions | minimal gamma (computed) | floor gamma_min(eps1) | "
        "computed / floor |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        g = fmt_value(r["min_gamma"], 5) if r["feasible"] else solve_verdict(r)
        L.append(
            f"| {r['label']} | {r['eps1']:g} | {r['eps3']:g} | "
            f"{'yes' if r['regions'] else 'no'} | {g} | "
            f"{fmt_value(r['floor'], 5) if math.isfinite(r['floor']) else 'none (infeasible)'} | "
            f"{fmt_value(r['ratio'], 4)} |"
        )
    L.append("")
    L.append(
        f"Without pole regions and from eps1 = {FLOOR_HUG_EPS1:g} up the computed minimum "
        f"lies within {FLOOR_HUG_REL:.0%} of the floor at the paper's small eps3; near "
        f"eps1 = sigma^2, and with the corrected design's eps3 = 1 (a heavier Young "
        f"weight on the B Kx e_x coupling), the rest of the LMI binds and it does not.\n"
    )
    return L


def boundary_lines(
    linear: list[dict[str, Any]], runs: list[dict[str, Any]], reports: dict[str, Any]
) -> list[str]:
    """'The paper's boundary layer with the corrected gains': linearised, then simulated."""
    L = [
        "## The paper's boundary layer with the corrected gains\n",
        "The smooth sign u_n = -rho s/(norm(s) + theta0) is a linear feedback of gain "
        "rho0/theta0 near s = 0 (rho0 = varphi + epsilon). The paper's theta0 = 0.001 gives "
        f"{reports['paper']['smc']['linear_gain']:.4g} 1/s with its varphi = 7.6; with the "
        "corrected varphi it gives less, so both the paper's theta0 and the paper's gain are "
        "shown. Linearised loop (1 ms, 7 Hz filter; noise 0.001 per output):\n",
        "| design | theta0 | rho0/theta0 (1/s) | spectral radius (filter) | spectral radius (no "
        "filter) | noise RMS of u0 (V) |",
        "|---|---|---|---|---|---|",
    ]
    for r in linear:
        L.append(
            f"| corrected {r['design']}, {r['which']} | {r['theta0']:.4g} | "
            f"{r['linear_gain']:.4g} | {r['spectral_radius_with_filter']:.6f} | "
            f"{r['spectral_radius_without_filter']:.4g} | {noise_text(r['noise_rms_u0_V'])} |"
        )
    L.append("")
    L.append(
        "Nonlinear analytic plant with theta0 = 0.001 (seed 0); u0 std: standard "
        "deviation of the command over the last 10 s, per motor, beside the same with the "
        "design's theta0. It holds the noise and the response to the disturbances; in "
        "cases 2 and 3 also the compensation of the faults (the 2 cos(0.5 pi (t - 10)) V "
        "front fault alone has a standard deviation of 1.41 V), so case 1 shows the "
        "noise cost:\n"
    )
    L.append(
        "| case | design | RMS elev (deg) | RMS pitch (deg) | sat | stop contact (s) | "
        "FE RMS (V) | u0 std, theta0 = 0.001 (V) | u0 std, design theta0 (V) |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|")
    for m in runs:
        L.append(
            f"| {m['case']} | {m['design']} | {fmt_value(m['rms_elev_last10_deg'])} | "
            f"{fmt_value(m['rms_pitch_last10_deg'])} | {fmt_value(m['sat_fraction'])} | "
            f"{fmt_value(m['stop_time_s'])} | {fmt_value(m['fe_rms_V'])} | "
            f"{noise_text(m['u0_std_last10_V'])} | {noise_text(m['design_u0_std_last10_V'])} |"
        )
    L.append("")
    return L


def literal_lines(results: PaperResults) -> list[str]:
    """'The printed filter read literally': the runs behind it and its linearised loops."""
    L = [
        "## The printed filter read literally\n",
        f"Section 6 prints the filter as 1/(2 pi f0 s + 1), f0 = 7 Hz: read literally, a time "
        f"constant of 2 pi f0 = {results.literal_tau_s:.3g} s (corner {results.literal_filter_hz * 1e3:.3g} mHz) "
        f"instead of 1/(2 pi f0) = 22.7 ms. Every other run of this report uses the 22.7 ms "
        f"reading (`docs/paper-notes.md`); these runs use the literal one "
        f"(`RunConfig(filter_hz={results.literal_filter_hz:.4g})`, seed 0). The filter starts at the "
        f"first sample, so for a 20 s run the controller sees almost only the initial "
        f"reading.\n",
        "| case | gains | design | RMS elev (deg) | RMS pitch (deg) | sat | stop contact (s) | "
        "FE RMS (V) | stabilised |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m in results.literal_runs:
        L.append(
            f"| {m['case']} | {m['gains']} | {m['design']} | "
            f"{fmt_value(m['rms_elev_last10_deg'])} | {fmt_value(m['rms_pitch_last10_deg'])} | "
            f"{fmt_value(m['sat_fraction'])} | {fmt_value(m['stop_time_s'])} | "
            f"{fmt_value(m['fe_rms_V'])} | {fmt_value(success(m))} |"
        )
    L.append("")
    L.append("Linearised loop behind the literal filter:\n")
    L.append("| gains | spectral radius | least stable continuous eigenvalue (1/s) |")
    L.append("|---|---|---|")
    for r in results.literal_linear:
        re_, im = r["worst_continuous_eig"]
        L.append(f"| {r['gains']} | {r['spectral_radius']:.6f} | {re_:.3g} +- {im:.3g}j |")
    L.append("")
    return L
