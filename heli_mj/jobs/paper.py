"""``heli-mj paper``: reproduce Section 6 on the analytic model and write ``report.md``.

Runs nominal, separated and integrated on the three cases, with the printed
gains (where the paper prints them) and with the corrected design, draws
figures like the paper's Figs. 4-8 (noise seed ``seed``), checks every claim of
Sections 5-6 (LMI feasibility at the paper's values; stabilisation, saturation,
fault-estimation accuracy and the comparison of designs over ``n_seeds`` seeds that
vary the noise, the fault onset, the initial pose and the plant parameters, with the
criteria and practical thresholds of :mod:`heli_mj.jobs.claims`) and says, with numbers,
what reproduces and what does not. It also lists the corrected design's parameters
with their reasons, puts Theorem 4's gamma floor beside the computed minimal
gammas, runs the paper's boundary layer (theta0 = 0.001) with the corrected gains
and the printed filter read literally (tau = 2 pi f0). Every verdict is computed
from this run's numbers.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from heli_mj.jobs import claims
from heli_mj.jobs.claims import Claim
from heli_mj.jobs.experiment import RunConfig, run_experiment
from heli_mj.records.metrics import success
from heli_mj.records.plots import plot_angles, plot_efforts, plot_fault_estimates
from heli_mj.records.trajectory import Trajectory
from heli_mj_controllers import analysis, synthesis
from heli_mj_controllers.faults import BUILTIN, builtin_scenario
from heli_mj_controllers.gains import (
    Gains,
    GainsError,
    corrected_gains,
    observer_matrices,
    paper_gains,
)
from heli_mj_controllers.model import design_model
from heli_mj_controllers.params import NOMINAL, initial_state

RUNS = (
    ("paper", "nominal"),
    ("paper", "integrated"),
    ("corrected", "nominal"),
    ("corrected", "separated"),
    ("corrected", "integrated"),
)
CASE_TITLES = {
    "case1": "Case 1: fault-free",
    "case2": "Case 2: single actuator fault",
    "case3": "Case 3: multiple actuator faults",
}


@dataclass
class _Run:
    case: str
    source: str
    design: str
    metrics: dict[str, Any]
    traj: Trajectory


def _try_synth(label: str, fn, **kw) -> dict[str, Any]:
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
    out = {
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


def _fmt(v: Any, nd: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "n/a"
        return f"{v:.{nd}g}"
    return str(v)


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


def gamma_floor_table(corrected: Gains | None) -> list[dict[str, Any]]:
    """Minimal gamma of Theorem 4 (matched) against :func:`synthesis.theorem4_gamma_floor`."""
    rows = []
    points = [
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


def _u0_std_last10(traj: Trajectory, duration: float) -> list[float]:
    tail = traj.u0[traj.t >= duration - 10.0 - 1e-9]
    return [float(v) for v in tail.std(axis=0)] if len(tail) else [math.nan, math.nan]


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
            "gamma_ratio": prov.get("gamma") / prov.get("gamma_min"),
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


class _Stopped(Exception):
    """Raised by the progress tick of :func:`write_report` when a stop is requested."""


def _run_all(
    todo: list[tuple[str, str, str]],
    extra_seeds: list[tuple[str, str, str, int]],
    literal: list[tuple[str, str, str]],
    boundary: list[tuple[str, str]],
    gains: dict[str, dict[str, Gains]],
    corrected: dict[str, Gains],
    duration: float,
    seed: int,
    f_lit: float,
    tick: Callable[[], None],
) -> tuple[
    list[_Run],
    dict[tuple[str, str, str], list[dict[str, Any]]],
    list[dict[str, Any]],
    list[dict[str, Any]],
]:
    """The report's runs, in order: the (case, gains, design) runs at ``seed``, the
    other seeds of the claims, the runs behind the printed filter read literally
    (``f_lit`` Hz) and the paper's boundary layer;
    ``tick()`` after each (it raises :class:`_Stopped` to stop)."""
    runs: list[_Run] = []
    samples: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for case, source, design in todo:
        cfg = RunConfig(
            plant="analytic", case=case, design=design, gains=source, duration=duration, seed=seed
        )
        exp = run_experiment(cfg, gains=gains[source][design])
        runs.append(_Run(case, source, design, exp.metrics, exp.trajectory))
        samples.setdefault((source, case, design), []).append(
            claims.sample(exp.metrics, exp.trajectory, duration, seed)
        )
        tick()
    for case, source, design, k in extra_seeds:
        varied = claims.seed_settings(k, seed)
        cfg = RunConfig(
            plant="analytic",
            case=case,
            design=design,
            gains=source,
            duration=duration,
            seed=k,
            **varied,
        )
        exp = run_experiment(cfg, gains=gains[source][design])
        samples[(source, case, design)].append(
            claims.sample(exp.metrics, exp.trajectory, duration, k, varied)
        )
        tick()
    for runs_of in samples.values():
        runs_of.sort(key=lambda r: r["seed"])

    literal_runs = []
    for case, source, design in literal:
        cfg = RunConfig(
            plant="analytic",
            case=case,
            design=design,
            gains=source,
            duration=duration,
            seed=seed,
            filter_hz=f_lit,
        )
        exp = run_experiment(cfg, gains=gains[source][design])
        literal_runs.append(exp.metrics)
        tick()

    boundary_runs = []
    for case, design in boundary:
        cfg = RunConfig(
            plant="analytic",
            case=case,
            design=design,
            gains="corrected",
            duration=duration,
            seed=seed,
        )
        exp = run_experiment(cfg, gains=corrected[design].with_smc(theta0=PAPER_THETA0))
        base = next(r for r in runs if (r.case, r.source, r.design) == (case, "corrected", design))
        boundary_runs.append(
            {
                **exp.metrics,
                "theta0": PAPER_THETA0,
                "u0_std_last10_V": _u0_std_last10(exp.trajectory, duration),
                "design_theta0": corrected[design].theta0,
                "design_u0_std_last10_V": _u0_std_last10(base.traj, duration),
            }
        )
        tick()

    return runs, samples, literal_runs, boundary_runs


def _case_figures(
    runs: list[_Run], out: Path, fig_dir: Path
) -> dict[str, dict[str, dict[str, str]]]:
    """The angle, effort and fault figures of each case and gain source; the markers come
    from the case's scenario, as in run plots (``heli_mj.records.fault_state``)."""
    figures: dict[str, dict[str, dict[str, str]]] = {}
    for case in BUILTIN:
        figures[case] = {}
        for source in ("paper", "corrected"):
            sel = {f"{r.design}": r.traj for r in runs if r.case == case and r.source == source}
            if not sel:
                continue
            title = f"{CASE_TITLES[case]}, {source} gains"
            stem = fig_dir / f"{case}-{source}"
            fe = {k: v for k, v in sel.items() if k != "nominal"}
            # the case's scenario gives the markers (heli_mj.records.fault_state), as in run plots
            sc = builtin_scenario(case)
            figures[case][source] = {
                "angles": str(
                    plot_angles(sel, Path(f"{stem}-angles.png"), title, scenario=sc).relative_to(
                        out
                    )
                ),
                "efforts": str(
                    plot_efforts(sel, Path(f"{stem}-efforts.png"), title, scenario=sc).relative_to(
                        out
                    )
                ),
                "faults": str(
                    plot_fault_estimates(
                        fe or sel, Path(f"{stem}-faults.png"), title, scenario=sc
                    ).relative_to(out)
                ),
            }
    return figures


def write_report(out: Path, **options: Any) -> Path | None:
    """:func:`_write_report` into ``out`` claimed for the call: new, empty or an earlier
    ``paper`` folder, never a folder of other files, never two at once
    (``records/folders.py``)."""
    from heli_mj.records.folders import claim_folder

    with claim_folder(Path(out), "paper", resumable=True):
        return _write_report(Path(out), **options)


def _write_report(
    out: Path,
    *,
    duration: float = 20.0,
    seed: int = 0,
    n_seeds: int = 20,
    progress: Callable[[int, int], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
) -> Path | None:
    """Run everything and write ``out/report.md`` (+ figures and ``results.json``).

    Returns the report's path, or None when ``stop_requested`` turned True between two
    runs: the report, its figures and ``results.json`` need every run (a claim over 20
    seeds is not judged over fewer), so none of them is written then; the gains files
    written at the start stay.

    Args:
        out: Output folder.
        duration: Seconds per run.
        seed: Noise seed of the runs of the figures and the metrics table.
        n_seeds: Seeds ``seed .. seed + n_seeds - 1`` of the claims (the first is the run
            above, reused; the others also vary what :func:`claims.seed_settings` draws).
        progress: ``progress(done, total)`` after each run.
        stop_requested: Polled before each run; True stops the job (see Returns).
    """
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    gains = {"paper": {"nominal": paper_gains(), "integrated": paper_gains()}}
    corrected: dict[str, Gains] = {}
    corrected_error = {}
    for design in ("integrated", "separated"):
        try:
            corrected[design] = corrected_gains(design)
        except GainsError as exc:
            corrected_error[design] = str(exc)
    if "separated" in corrected:
        corrected["nominal"] = corrected["separated"]
    gains["corrected"] = corrected
    for source, design in RUNS:
        if design not in gains[source]:
            continue
        gains[source][design].save(out / "gains" / f"{source}-{design}.json")

    todo = [(c, s, d) for c in BUILTIN for s, d in RUNS if d in gains[s]]
    seeds = list(range(seed, seed + max(1, n_seeds)))
    extra_seeds = [(c, s, d, k) for c, s, d in todo for k in seeds if k != seed]
    literal = list(todo)
    boundary = [(c, d) for c in BUILTIN for d in ("integrated", "separated") if d in corrected]
    total = len(todo) + len(extra_seeds) + len(literal) + len(boundary)
    done = 0
    stop = stop_requested or (lambda: False)
    f_lit = analysis.literal_filter_hz()

    def tick() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)
        if stop():
            raise _Stopped

    try:
        if stop():
            raise _Stopped
        runs, samples, literal_runs, boundary_runs = _run_all(
            todo, extra_seeds, literal, boundary, gains, corrected, duration, seed, f_lit, tick
        )
    except _Stopped:
        return None

    figures = _case_figures(runs, out, fig_dir)

    lmi = lmi_checks()
    consistency = printed_consistency(paper_gains())
    reports = {"paper": analysis.design_report(paper_gains())}
    for design in ("integrated", "separated"):
        if design in corrected:
            reports[f"corrected-{design}"] = analysis.design_report(corrected[design])
    floor = gamma_floor_table(corrected.get("integrated"))
    sim_claims = claims.evaluate(samples)
    all_claims = _lmi_claims(lmi, consistency, reports, floor) + sim_claims
    lin_gains = {
        "paper": paper_gains(),
        **{f"corrected-{d}": corrected[d] for d in ("integrated", "separated") if d in corrected},
    }
    design_rec = corrected_design_record(corrected, reports)
    if "integrated" in design_rec:
        role = {r.get("role"): r["min_gamma"] for r in floor}
        design_rec["integrated"].update(
            paper_min=lmi["thm4_matched_min"].get("gamma"),
            paper_floor=synthesis.theorem4_gamma_floor(50.0),
            no_region_min=role.get("no_regions"),
            eps3_paper_min=role.get("eps3_paper"),
        )
    extra = {
        "seeds": seeds,
        "seed_variation": claims.SEED_VARIATION,
        "practical_threshold": {"relative": claims.PRACTICAL_REL, "absolute": claims.PRACTICAL_ABS},
        "saturation_threshold": claims.SAT_LIMIT_FRACTION,
        "interval": claims.INTERVAL,
        "claims": [c.to_dict() for c in all_claims],
        "seed_samples": {"/".join(k): v for k, v in samples.items()},
        "seed_stats": claims.design_stats(samples),
        "gamma_floor": floor,
        "corrected_design": design_rec,
        "boundary_layer": {"linear": boundary_layer_linear(corrected), "runs": boundary_runs},
        "literal_filter": {
            "filter_hz": f_lit,
            "tau_s": 1.0 / (2.0 * math.pi * f_lit),
            "runs": literal_runs,
            "linear": literal_filter_linear(lin_gains),
        },
    }
    results = {
        "runs": [r.metrics for r in runs],
        "lmi": lmi,
        "printed_consistency": consistency,
        "design_reports": reports,
        "corrected_errors": corrected_error,
        "corrected_provenance": {k: v.provenance for k, v in corrected.items()},
        **extra,
        "seconds": time.perf_counter() - t_start,
    }
    (out / "results.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    text = _render(
        runs,
        figures,
        lmi,
        consistency,
        reports,
        corrected,
        corrected_error,
        duration,
        seed,
        results["seconds"],
        all_claims,
        extra,
    )
    path = out / "report.md"
    path.write_text(text)
    return path


def _metric(runs: list[_Run], case: str, source: str, design: str) -> dict[str, Any] | None:
    for r in runs:
        if (r.case, r.source, r.design) == (case, source, design):
            return r.metrics
    return None


def _eigs(values: list[list[float]]) -> str:
    def one(re: float, im: float) -> str:
        re = 0.0 if abs(re) < 1e-12 else re
        return f"{re:.3g}" + (f"{im:+.3g}j" if abs(im) > 1e-9 else "")

    return ", ".join(one(re, im) for re, im in values)


def _cell(text: str) -> str:
    """Text for one markdown table cell: no pipes, line breaks as <br>."""
    return text.replace("|", "/").replace("\n", "<br>")


def _render(
    runs,
    figures,
    lmi,
    consistency,
    reports,
    corrected,
    corrected_error,
    duration,
    seed,
    seconds,
    all_claims: list[Claim],
    extra: dict[str, Any],
) -> str:
    seeds = extra["seeds"]
    L: list[str] = []
    L.append("# Reproduction report: Lan et al., integrated FE/FTC for a 3-DOF helicopter\n")
    L.append(
        f"Generated by `heli-mj paper` (analytic plant, {duration:g} s per run, noise seed "
        f"{seed} for the figures and the metrics table, seeds {seeds[0]}-{seeds[-1]} "
        f"({len(seeds)} seeds) for the claims, control and plant at 1 kHz, 7 Hz "
        f"measurement filter read as tau = 1/(2 pi 7) s). All numbers below are computed "
        f"by this run; the whole report took {seconds:.1f} s. See `docs/paper-notes.md` "
        f"for every reading of the printed paper used here.\n"
    )

    L.append("## Summary\n")
    L.extend(_summary_lines(runs, lmi, reports, all_claims, extra, corrected))
    L.append("")

    L.append("## Claims of Sections 5-6, checked\n")
    L.append(
        f"Each claim is stated with all of its words and checked by the criterion in its "
        f"row. Simulation claims are checked over {len(seeds)} seeds per design and "
        f"case. What varies across seeds: {claims.SEED_VARIATION}. Numbers are "
        f"`mean +- sd [lo, hi]` with [lo, hi] the {claims.INTERVAL}. Each comparison "
        f"has a practical threshold, stated in its row: {claims.PRACTICAL_REL:.0%} of the "
        f"larger mean, at least a floor per metric; means closer than it are 'no "
        f"practical difference', whatever the intervals. 'better'/'best'/'higher' need "
        f"the lower (higher) mean by at least the threshold, with disjoint intervals; "
        f"overlapping intervals give 'not distinguishable'. Saturation has one "
        f"threshold: a run with more than {claims.SAT_LIMIT_FRACTION:.0%} of its control "
        f"periods at +-12 V suffers saturation, one with at most that avoids it. "
        f"'stabilised': RMS of both "
        f"angles over the last 10 s below {claims.STABLE_DEG:g} deg. 'n/a': the claim "
        f"needs the separated design, for which the paper prints no gains. The verdicts "
        f"are computed by `heli_mj/jobs/claims.py` from the per-seed metrics stored in "
        f"`results.json` (`seed_samples`), and `tests/test_report.py` recomputes each of "
        f"them independently.\n"
    )
    L.append("| # | sec. | claim (paper) | gains | criterion | numbers | verdict |")
    L.append("|---|---|---|---|---|---|---|")
    for i, c in enumerate(all_claims, 1):
        L.append(
            f"| {i} | {c.section} | {_cell(c.claim)} | {c.source} | {_cell(c.criterion)} | "
            f"{_cell(c.numbers)} | {_cell(c.verdict)} |"
        )
    L.append("")

    L.append("## Metrics of every run\n")
    L.append(
        f"Noise seed {seed}. RMS over the last 10 s; settling: both |angles| < 1 deg from "
        "then on; sat: fraction of control periods with an input at +-12 V; FE: RMS of "
        "||f0 - f_hat|| over t in [2, 20] s.\n"
    )
    L.append(
        "| case | gains | design | RMS elev (deg) | RMS pitch (deg) | max elev after 5 s | "
        "settling (s) | sat | stop contact (s) | FE RMS (V) | stabilised |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in runs:
        m = r.metrics
        L.append(
            f"| {r.case} | {r.source} | {r.design} | {_fmt(m['rms_elev_last10_deg'])} | "
            f"{_fmt(m['rms_pitch_last10_deg'])} | {_fmt(m['max_abs_elev_after5_deg'])} | "
            f"{_fmt(m['settling_time_s'])} | {_fmt(m['sat_fraction'])} | "
            f"{_fmt(m['stop_time_s'])} | {_fmt(m['fe_rms_V'])} | {_fmt(success(m))} |"
        )
    L.append("")
    L.append(
        "The paper prints no gains for the separated design, so it appears only with the "
        "corrected gains. `nominal` is observer-based state feedback `u0 = -Kx x_hat` with no "
        "fault compensation and no switching term (see `controllers/designs.py`).\n"
    )

    L.append(f"## Every design over {len(seeds)} seeds\n")
    L.append(
        f"`mean +- sd` over seeds {seeds[0]}-{seeds[-1]} ({claims.SEED_VARIATION}; the "
        f"claims table gives the "
        f"intervals). settling: a run that never settles counts {duration:g} s; overshoot: "
        f"the largest excursion of either angle past zero; IAE: integral of |elevation| + "
        f"|pitch| over the first {claims.IAE_WINDOW_S:g} s; input: RMS of the applied "
        f"input of both motors over the run; stabilised: seeds with both RMS < 1 deg.\n"
    )
    keys = (
        "rms_elev_last10_deg",
        "rms_pitch_last10_deg",
        "settling_censored_s",
        "overshoot_deg",
        "iae5_deg_s",
        "effort_rms_V",
        "sat_fraction",
        "fe_rms_V",
    )
    L.append(
        "| case | gains | design | "
        + " | ".join(
            f"{claims.LABELS[k]}" + (f" ({claims.UNITS[k]})" if claims.UNITS[k] else "")
            for k in keys
        )
        + " | stabilised |"
    )
    L.append("|---|---|---|" + "---|" * (len(keys) + 1))
    samples = extra["seed_samples"]
    for case in BUILTIN:
        for source, design in RUNS:
            key = f"{source}/{case}/{design}"
            if key not in extra["seed_stats"]:
                continue
            st = extra["seed_stats"][key]
            ok = sum(claims.stabilised(r) for r in samples[key])
            L.append(
                f"| {case} | {source} | {design} | "
                + " | ".join(f"{_fmt(st[k]['mean'])} +- {_fmt(st[k]['sd'], 2)}" for k in keys)
                + f" | {ok}/{len(samples[key])} |"
            )
    L.append("")

    L.append("## Figures (cf. the paper's Figs. 4-8)\n")
    paper_fig = {"case1": "Fig. 4", "case2": "Figs. 5-6", "case3": "Figs. 7-8"}
    for case, by_source in figures.items():
        L.append(f"### {CASE_TITLES[case]} ({paper_fig[case]})\n")
        for source, figs in by_source.items():
            L.append(f"**{source} gains**\n")
            L.append(f"![angles]({figs['angles']})\n")
            L.append(f"![efforts]({figs['efforts']})\n")
            L.append(f"![fault estimates]({figs['faults']})\n")

    L.append("## Designs, linearised\n")
    L.append(
        "Discrete closed loop at 1 kHz linearised about the origin, with and without the "
        "measurement filter (`controllers/analysis.py`); the smooth sign is linearised as "
        "the gain rho/theta0 on s.\n"
    )
    L.append(
        "| design | sliding-motion eigenvalues | spectral radius (filter) | spectral radius "
        "(no filter) | rho/theta0 (1/s) | noise RMS of u0 (V) | phi >= norm(x0) | varphi > "
        "omega phi |"
    )
    L.append("|---|---|---|---|---|---|---|---|")
    for name, rep in reports.items():
        smc = rep["smc"]
        L.append(
            f"| {name} | {_eigs(rep['sliding_motion_eigs'])} | "
            f"{rep['spectral_radius_with_filter']:.6f} | "
            f"{rep['spectral_radius_without_filter']:.6f} | "
            f"{_fmt(smc.get('linear_gain'))} | "
            f"{_noise(rep['noise_rms_u0_V'])} | "
            f"{_fmt(smc.get('phi_covers_x0'))} | {_fmt(smc.get('varphi_ok'))} |"
        )
    L.append("")
    L.extend(_corrected_design_lines(extra["corrected_design"], corrected))
    for design, err in corrected_error.items():
        L.append(f"- corrected {design} design could not be synthesised: {err}")
    L.extend(_floor_lines(extra["gamma_floor"], lmi))
    L.extend(_boundary_lines(extra["boundary_layer"], reports))
    L.extend(_literal_lines(extra["literal_filter"]))
    return "\n".join(L) + "\n"


def _noise(values: list[float]) -> str:
    if not all(math.isfinite(v) for v in values):
        return "unbounded (the loop is unstable)"
    return ", ".join(f"{v:.3g}" for v in values)


def _lmi_text(entry: dict[str, Any]) -> str:
    if entry["feasible"]:
        return f"feasible, gamma {entry['gamma']:.4g}, largest LMI eigenvalue {entry['lmi_max_eig']:.2e}"
    return f"{_verdict(entry)}: " + entry["reason"].replace("|", "/")


def _verdict(entry: dict[str, Any]) -> str:
    """'feasible', or the failed solve's verdict ('infeasible', 'solver failed', 'not verified')."""
    return "feasible" if entry["feasible"] else entry.get("verdict") or synthesis.INFEASIBLE


def _region(r: dict[str, Any] | None) -> str:
    if not r:
        return "none"
    rad = r.get("radius")
    return f"Re < -{r['alpha']:g}" + (f", abs(lambda) < {rad:g}" if rad is not None else "")


def _lam(values: Any) -> str:
    return "diag(" + ", ".join(f"{v:g}" for v in values) + ")" if values else "n/a"


def _corrected_design_lines(
    rec: dict[str, dict[str, Any]], corrected: dict[str, Gains]
) -> list[str]:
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
        L.append(f"| {name} | {a} | {b} | {_cell(reason)} |")

    row("variant", str(i.get("variant", "n/a")), str(s.get("variant", "n/a")), why["variant"])
    row(
        "sliding surface Y1 = [-Bl^-1 Lambda, 0], Lambda (1/s)",
        _lam(i.get("Lambda")),
        _lam(s.get("Lambda")),
        why["Lambda"],
    )
    row("eps1", _fmt(i.get("eps1")), "n/a (Theorem 2 has no Lipschitz term)", why["eps1"])
    row("eps3", _fmt(i.get("eps3")), "n/a", why["eps3"])
    row(
        "eps2 / eps_s",
        f"eps2 {_fmt(i.get('eps2'))}",
        f"eps_s {_fmt(s.get('eps_s'))}",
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
        f"gamma {_fmt(i.get('gamma'), 4)} = {_fmt(i.get('gamma_ratio'), 4)} x its minimum "
        f"{_fmt(i.get('gamma_min'), 4)} (floor at eps1 = {_fmt(i.get('eps1'))}: "
        f"{_fmt(i.get('gamma_floor'), 4)}; DC bound {_fmt(i.get('gamma_dc_bound'), 4)})",
        f"gamma_s1 {_fmt(s.get('gamma_s1'), 4)} = "
        f"{_fmt(_ratio(s.get('gamma_s1'), s.get('gamma_s1_min')), 4)} x its minimum "
        f"{_fmt(s.get('gamma_s1_min'), 4)} (DC bound {_fmt(s.get('gamma_s1_bound'), 4)}: "
        f"tight); gamma_s2 {_fmt(s.get('gamma_s2'), 4)} = "
        f"{_fmt(_ratio(s.get('gamma_s2'), s.get('gamma_s2_min')), 4)} x its minimum "
        f"{_fmt(s.get('gamma_s2_min'), 4)}",
        why["gamma"] + "; gamma_s2: " + why["gamma_s2"],
    )
    row("Cx, Ce / Cs1, Cs2", "Cx = I4, Ce = [I4, 1_{4x2}]", "Cs1 = I6, Cs2 = I4", "as printed")
    row(
        "phi",
        f"{_fmt(i.get('phi'))} = 1.1 x norm(x(0)) = 1.1 x {_fmt(i.get('x0_norm'))}",
        f"{_fmt(s.get('phi'))}",
        why["phi"],
    )
    row(
        "omega = norm(N1 A - Kx)",
        _fmt(i.get("omega")),
        _fmt(s.get("omega")),
        "follows from Kx; sets varphi",
    )
    row(
        "varphi",
        f"{_fmt(i.get('varphi'))} = 1.2 omega phi",
        f"{_fmt(s.get('varphi'))}",
        why["varphi"],
    )
    row("epsilon", _fmt(i.get("epsilon")), _fmt(s.get("epsilon")), why["epsilon"])
    row("sigma", _fmt(i.get("sigma")), _fmt(s.get("sigma")), why["sigma"])
    row(
        "theta0",
        f"{_fmt(i.get('theta0'))} (rho0/theta0 = {_fmt(i.get('linear_gain'))} 1/s)",
        f"{_fmt(s.get('theta0'))} (rho0/theta0 = {_fmt(s.get('linear_gain'))} 1/s)",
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
            f"**Two gammas.** The summary's minimal gamma {_fmt(i.get('paper_min'), 4)} "
            f"belongs to Theorem 4 (matched) at the paper's own values (eps1 = 50, eps3 = "
            f"0.015, the printed Y1, no pole regions). The corrected design uses gamma "
            f"{_fmt(i.get('gamma'), 4)}: 1.1 x {_fmt(i.get('gamma_min'), 4)}, the minimum of "
            f"*its* LMI (eps1 = {_fmt(i.get('eps1'))}, eps3 = {_fmt(i.get('eps3'))}, "
            f"Lambda, pole regions). It is lower because eps1 = {_fmt(i.get('eps1'))} lowers "
            f"the LMI's floor from {_fmt(i.get('paper_floor'), 4)} to "
            f"{_fmt(i.get('gamma_floor'), 4)} (next section; with the paper's eps3 = 0.015 "
            f"the minimum is {_fmt(i.get('eps3_paper_min'), 4)}). What keeps it above the "
            f"floor is eps3 = {_fmt(i.get('eps3'))}, chosen for a small Kx: it raises the "
            f"minimum to {_fmt(i.get('no_region_min'), 4)} without pole regions; the pole "
            f"regions add almost nothing ({_fmt(i.get('gamma_min'), 4)}). Gains: "
            f"`gains/corrected-integrated.json`, `gains/corrected-separated.json`.\n"
        )
    del corrected
    return L


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


def _floor_lines(rows: list[dict[str, Any]], lmi: dict[str, Any]) -> list[str]:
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
        g = _fmt(r["min_gamma"], 5) if r["feasible"] else _verdict(r)
        L.append(
            f"| {r['label']} | {r['eps1']:g} | {r['eps3']:g} | "
            f"{'yes' if r['regions'] else 'no'} | {g} | "
            f"{_fmt(r['floor'], 5) if math.isfinite(r['floor']) else 'none (infeasible)'} | "
            f"{_fmt(r['ratio'], 4)} |"
        )
    L.append("")
    L.append(
        f"Without pole regions and from eps1 = {FLOOR_HUG_EPS1:g} up the computed minimum "
        f"lies within {FLOOR_HUG_REL:.0%} of the floor at the paper's small eps3; near "
        f"eps1 = sigma^2, and with the corrected design's eps3 = 1 (a heavier Young "
        f"weight on the B Kx e_x coupling), the rest of the LMI binds and it does not.\n"
    )
    return L


def _boundary_lines(bl: dict[str, Any], reports: dict[str, Any]) -> list[str]:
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
    for r in bl["linear"]:
        L.append(
            f"| corrected {r['design']}, {r['which']} | {r['theta0']:.4g} | "
            f"{r['linear_gain']:.4g} | {r['spectral_radius_with_filter']:.6f} | "
            f"{r['spectral_radius_without_filter']:.4g} | {_noise(r['noise_rms_u0_V'])} |"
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
    for m in bl["runs"]:
        L.append(
            f"| {m['case']} | {m['design']} | {_fmt(m['rms_elev_last10_deg'])} | "
            f"{_fmt(m['rms_pitch_last10_deg'])} | {_fmt(m['sat_fraction'])} | "
            f"{_fmt(m['stop_time_s'])} | {_fmt(m['fe_rms_V'])} | "
            f"{_noise(m['u0_std_last10_V'])} | {_noise(m['design_u0_std_last10_V'])} |"
        )
    L.append("")
    return L


def _literal_lines(lit: dict[str, Any]) -> list[str]:
    L = [
        "## The printed filter read literally\n",
        f"Section 6 prints the filter as 1/(2 pi f0 s + 1), f0 = 7 Hz: read literally, a time "
        f"constant of 2 pi f0 = {lit['tau_s']:.3g} s (corner {lit['filter_hz'] * 1e3:.3g} mHz) "
        f"instead of 1/(2 pi f0) = 22.7 ms. Every other run of this report uses the 22.7 ms "
        f"reading (`docs/paper-notes.md`); these runs use the literal one "
        f"(`RunConfig(filter_hz={lit['filter_hz']:.4g})`, seed 0). The filter starts at the "
        f"first sample, so for a 20 s run the controller sees almost only the initial "
        f"reading.\n",
        "| case | gains | design | RMS elev (deg) | RMS pitch (deg) | sat | stop contact (s) | "
        "FE RMS (V) | stabilised |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m in lit["runs"]:
        L.append(
            f"| {m['case']} | {m['gains']} | {m['design']} | "
            f"{_fmt(m['rms_elev_last10_deg'])} | {_fmt(m['rms_pitch_last10_deg'])} | "
            f"{_fmt(m['sat_fraction'])} | {_fmt(m['stop_time_s'])} | "
            f"{_fmt(m['fe_rms_V'])} | {_fmt(success(m))} |"
        )
    L.append("")
    L.append("Linearised loop behind the literal filter:\n")
    L.append("| gains | spectral radius | least stable continuous eigenvalue (1/s) |")
    L.append("|---|---|---|")
    for r in lit["linear"]:
        re_, im = r["worst_continuous_eig"]
        L.append(f"| {r['gains']} | {r['spectral_radius']:.6f} | {re_:.3g} +- {im:.3g}j |")
    L.append("")
    return L


def _outcome_counts(cs: list[Claim], source: str) -> dict[str, list[str]]:
    """outcome -> ["#row id", ...] of the claims checked on ``source``."""
    out: dict[str, list[str]] = {}
    for row, c in enumerate(cs, 1):
        if c.source == source:
            out.setdefault(c.outcome, []).append(f"#{row} {c.id}")
    return out


def _summary_lines(runs, lmi, reports, all_claims, extra, corrected) -> list[str]:
    lines = []
    paper_int = [_metric(runs, c, "paper", "integrated") for c in BUILTIN]
    corr_int = [_metric(runs, c, "corrected", "integrated") for c in BUILTIN]
    n_paper = sum(success(m) for m in paper_int if m)
    floor50 = synthesis.theorem4_gamma_floor(50.0)
    lines.append(
        f"- **The printed design does not reproduce.** With the printed gains the "
        f"integrated design stabilises both angles in {n_paper} of 3 cases "
        f"(RMS over the last 10 s below 1 deg). Its sliding surface Y1 = 0.1 gives a "
        f"sliding motion with eigenvalues {_eigs(reports['paper']['sliding_motion_eigs'])}"
        f" (not asymptotically stable), so the angles cannot converge once s = 0."
    )
    lines.append(
        f"- **The printed LMIs are infeasible at the paper's values.** Theorem 4: "
        f"{_verdict(lmi['thm4_printed'])} (printed), "
        f"{_verdict(lmi['thm4_matched'])} (matched, "
        f"gamma = 1); at the paper's eps1 = 50, eps3 = 0.015 the matched LMI's minimal "
        f"gamma is {_fmt(lmi['thm4_matched_min'].get('gamma'), 4)}, just above its floor "
        f"{floor50:.4g} (gamma_min(eps1) below) and far above the DC bound "
        f"{lmi['thm4_gamma_bound']:.4g}. Theorem 2 at gamma_s1 = 0.55: "
        f"{_verdict(lmi['thm2'])} (bound "
        f"{lmi['thm2_gamma_bound']:.4g})."
    )
    rec = extra["corrected_design"].get("integrated")
    if all(corr_int):
        ok = [success(m) and not m["stop_hit"] and m["sat_fraction"] == 0 for m in corr_int]
        gam = (
            f" It uses gamma {rec['gamma']:.4g} = 1.1 x {rec['gamma_min']:.4g}, the minimum "
            f"of its own LMI (eps1 = {rec['eps1']:g}, eps3 = {rec['eps3']:g}, pole regions), "
            f"not of the paper's; every parameter and its reason: 'The corrected design'."
            if rec
            else ""
        )
        lines.append(
            f"- **The corrected integrated design** (matched LMI, Hurwitz sliding "
            f"surface, gains bounded in the LMI, Remark 3 honoured) stabilises both angles "
            f"without stop contact or saturation in {sum(ok)} of 3 cases (seed 0).{gam}"
        )
    n = len(extra["seeds"])
    for source in ("corrected", "paper"):
        counts = _outcome_counts(all_claims, source)
        parts = [f"{len(v)} {k}" for k, v in sorted(counts.items())]
        named = "; ".join(
            f"{k}: {', '.join(v)}" for k, v in sorted(counts.items()) if k != claims.NOT_APPLICABLE
        )
        lines.append(
            f"- **The paper's claims over {n} seeds, {source} gains:** "
            f"{', '.join(parts)} (of {sum(map(len, counts.values()))} simulation "
            f"claims). {named}."
        )
    bl = extra["boundary_layer"]
    lin = {(r["design"], r["which"]): r for r in bl["linear"]}
    d, p7 = lin.get(("integrated", "design")), lin.get(("integrated", "paper theta0 = 0.001"))
    g77 = lin.get(("integrated", "paper gain 7700 1/s"))
    sim = [m for m in bl["runs"] if m["design"] == "integrated" and m["case"] == "case1"]
    if d and p7 and g77:
        sim_text = ""
        if sim:
            s0 = sim[0]
            sim_text = (
                f"; in the nonlinear case 1 run the command's standard deviation over the "
                f"last 10 s is {_noise(s0['u0_std_last10_V'])} V, against "
                f"{_noise(s0['design_u0_std_last10_V'])} V with theta0 = "
                f"{d['theta0']:.3g} (the smooth sign saturates at rho, and the simulated "
                f"figures include the disturbance response)"
            )
        lines.append(
            f"- **What the correction gives up, and what the paper's boundary layer costs.** The "
            f"corrected boundary layer is wide: near s = 0 the smooth sign is a linear feedback "
            f"of gain rho/theta0 = {d['linear_gain']:.3g} 1/s, so the 'sliding mode' acts as a "
            f"continuous loop; robustness to matched uncertainty comes from the fault estimate, "
            f"not from switching. The paper's boundary layer would run behind the 7 Hz filter: "
            f"with the corrected gains and the paper's theta0 = 0.001 (rho0/theta0 = "
            f"{p7['linear_gain']:.3g} 1/s) the linearised loop has spectral radius "
            f"{p7['spectral_radius_with_filter']:.5f} (stable with these gains, not with "
            f"every Hurwitz design: rho0 grows with Kx through Remark 3, and the separated "
            f"design's Kx scaled to max |Kx| = 66 is unstable there, docs/paper-notes.md; "
            f"{p7['spectral_radius_without_filter']:.3g} without the filter), and at the "
            f"paper's {g77['linear_gain']:.3g} 1/s {g77['spectral_radius_with_filter']:.5f}. "
            f"Its cost is noise in u0: {_noise(p7['noise_rms_u0_V'])} V RMS linearised at "
            f"theta0 = 0.001 ({_noise(g77['noise_rms_u0_V'])} V at "
            f"{g77['linear_gain']:.3g} 1/s), against {_noise(d['noise_rms_u0_V'])} V at the "
            f"chosen theta0 = {d['theta0']:.3g}{sim_text}."
        )
    lit = extra["literal_filter"]
    n_lit = sum(success(m) for m in lit["runs"])
    lines.append(
        f"- **The printed filter read literally** (tau = {lit['tau_s']:.3g} s) "
        f"stabilises {n_lit} of {len(lit['runs'])} runs: every linearised loop behind it "
        f"is unstable (spectral radius "
        f"{min(r['spectral_radius'] for r in lit['linear']):.5f}-"
        f"{max(r['spectral_radius'] for r in lit['linear']):.5f}); see the last "
        f"section."
    )
    del corrected
    return lines


def _lmi_claims(lmi, consistency, reports, floor) -> list[Claim]:
    """The claims about the LMIs, the printed gains and Remark 3 (no simulation)."""
    C: list[Claim] = []

    def add(cid: str, section: str, claim: str, criterion: str, numbers: str, ok: bool) -> None:
        outcome = claims.REPRODUCED if ok else claims.NOT_REPRODUCED
        C.append(
            Claim(
                cid,
                section,
                "printed values",
                claim,
                criterion,
                numbers,
                outcome,
                "reproduced" if ok else "**not reproduced**",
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
        _lmi_text(lmi["thm4_printed"]),
        lmi["thm4_printed"]["feasible"],
    )
    add(
        "lmi-thm4-matched",
        "6",
        "Thm 4 without the zero Theta g term (matched) at gamma=1",
        feas,
        _lmi_text(lmi["thm4_matched"]) + f"; DC lower bound (any design) "
        f"{lmi['thm4_gamma_bound']:.4g}{floor_text}; minimal gamma: "
        f"{_fmt(lmi['thm4_matched_min'].get('gamma'), 4)}",
        lmi["thm4_matched"]["feasible"],
    )
    add(
        "lmi-thm2",
        "6",
        "Thm 2 (separated observer) solved with gamma_s1=0.55",
        feas,
        _lmi_text(lmi["thm2"]) + f"; lower bound {lmi['thm2_gamma_bound']:.4g}; minimal "
        f"{_fmt(lmi['thm2_min'].get('gamma'), 4)}",
        lmi["thm2"]["feasible"],
    )
    add(
        "lmi-thm3",
        "6",
        "Thm 3 (separated controller) solved with gamma_s2=0.7, eps_s=0.01",
        "the printed LMI is feasible",
        _lmi_text(lmi["thm3_printed"]) + "; matched: " + _lmi_text(lmi["thm3_matched"]),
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
        f"eigenvalues of the sliding motion with Y1 = 0.1: {_eigs(sm)}",
        all(re < 0 for re, _ in sm),
    )
    smc = reports["paper"]["smc"]
    add(
        "remark3",
        "4, 6",
        "phi = 0.4 with phi >= norm(x(0)) (Remark 3) and varphi > omega phi",
        "both inequalities hold with the printed constants",
        f"norm(x(0)) = {np.linalg.norm(initial_state()):.3f}; omega = "
        f"{_fmt(smc.get('omega'))}; omega phi = {_fmt(smc.get('omega_phi'))}",
        bool(smc.get("phi_covers_x0")) and bool(smc.get("varphi_ok")),
    )
    return C
