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

The computation (:mod:`heli_mj.jobs.paper_checks` and the runs here) fills one
:class:`heli_mj.jobs.paper_results.PaperResults`; :mod:`heli_mj.jobs.paper_report`
renders it.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from heli_mj.jobs import claims
from heli_mj.jobs.experiment import RunConfig, run_experiment
from heli_mj.jobs.paper_checks import (
    PAPER_THETA0,
    boundary_layer_linear,
    corrected_design_record,
    gamma_floor_table,
    literal_filter_linear,
    lmi_checks,
    lmi_claims,
    printed_consistency,
)
from heli_mj.jobs.paper_report import case_figures, render
from heli_mj.jobs.paper_results import RUNS, PaperResults, PaperRun
from heli_mj.jobs.seed_samples import sample, seed_settings
from heli_mj.records.trajectory import Trajectory
from heli_mj_controllers import analysis, synthesis
from heli_mj_controllers.designs import DesignName
from heli_mj_controllers.faults import BUILTIN
from heli_mj_controllers.gains import Gains, GainsError, corrected_gains, paper_gains


def _u0_std_last10(traj: Trajectory, duration: float) -> list[float]:
    tail = traj.u0[traj.t >= duration - 10.0 - 1e-9]
    return [float(v) for v in tail.std(axis=0)] if len(tail) else [math.nan, math.nan]


class _Stopped(Exception):
    """Raised by the progress tick of :func:`write_report` when a stop is requested."""


def _run_all(
    todo: list[tuple[str, str, DesignName]],
    extra_seeds: list[tuple[str, str, DesignName, int]],
    literal: list[tuple[str, str, DesignName]],
    boundary: Sequence[tuple[str, DesignName]],
    gains: dict[str, dict[str, Gains]],
    corrected: dict[str, Gains],
    duration: float,
    seed: int,
    f_lit: float,
    tick: Callable[[], None],
) -> tuple[
    list[PaperRun],
    dict[tuple[str, str, str], list[dict[str, Any]]],
    list[dict[str, Any]],
    list[dict[str, Any]],
]:
    """The report's runs, in order: the (case, gains, design) runs at ``seed``, the
    other seeds of the claims, the runs behind the printed filter read literally
    (``f_lit`` Hz) and the paper's boundary layer;
    ``tick()`` after each (it raises :class:`_Stopped` to stop)."""
    runs: list[PaperRun] = []
    samples: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for case, source, design in todo:
        cfg = RunConfig(
            plant="analytic", case=case, design=design, gains=source, duration=duration, seed=seed
        )
        exp = run_experiment(cfg, gains=gains[source][design])
        runs.append(PaperRun(case, source, design, exp.metrics, exp.trajectory))
        samples.setdefault((source, case, design), []).append(
            sample(exp.metrics, exp.trajectory, duration, seed)
        )
        tick()
    for case, source, design, k in extra_seeds:
        varied = seed_settings(k, seed)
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
            sample(exp.metrics, exp.trajectory, duration, k, varied)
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
            above, reused; the others also vary what :func:`seed_settings` draws).
        progress: ``progress(done, total)`` after each run.
        stop_requested: Polled before each run; True stops the job (see Returns).
    """
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    results = compute(
        out / "gains",
        duration=duration,
        seed=seed,
        n_seeds=n_seeds,
        progress=progress,
        stop_requested=stop_requested,
    )
    if results is None:
        return None
    figures = case_figures(results.runs, out, fig_dir)
    results = replace(results, seconds=time.perf_counter() - t_start)
    (out / "results.json").write_text(json.dumps(results.to_json(), indent=2, default=str) + "\n")
    path = out / "report.md"
    path.write_text(render(results, figures))
    return path


def compute(
    gains_dir: Path,
    *,
    duration: float = 20.0,
    seed: int = 0,
    n_seeds: int = 20,
    progress: Callable[[int, int], None] | None = None,
    stop_requested: Callable[[], bool] | None = None,
) -> PaperResults | None:
    """Every number of the report (arguments as :func:`_write_report`'s), or None when
    ``stop_requested`` turned True between two runs. The gains of every run are saved
    into ``gains_dir`` first, as ``{source}-{design}.json``."""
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
        gains[source][design].save(gains_dir / f"{source}-{design}.json")

    todo = [(c, s, d) for c in BUILTIN for s, d in RUNS if d in gains[s]]
    seeds = list(range(seed, seed + max(1, n_seeds)))
    extra_seeds = [(c, s, d, k) for c, s, d in todo for k in seeds if k != seed]
    literal = list(todo)
    pair: tuple[DesignName, DesignName] = ("integrated", "separated")
    boundary = [(c, d) for c in BUILTIN for d in pair if d in corrected]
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

    lmi = lmi_checks()
    consistency = printed_consistency(paper_gains())
    reports = {"paper": analysis.design_report(paper_gains())}
    for design in ("integrated", "separated"):
        if design in corrected:
            reports[f"corrected-{design}"] = analysis.design_report(corrected[design])
    floor = gamma_floor_table(corrected.get("integrated"))
    sim_claims = claims.evaluate(samples)
    all_claims = lmi_claims(lmi, consistency, reports, floor) + sim_claims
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
    return PaperResults(
        duration=duration,
        seed=seed,
        seeds=seeds,
        runs=runs,
        lmi=lmi,
        printed_consistency=consistency,
        design_reports=reports,
        corrected_errors=corrected_error,
        corrected_provenance={k: v.provenance for k, v in corrected.items()},
        claims=all_claims,
        seed_samples={"/".join(k): v for k, v in samples.items()},
        seed_stats=claims.design_stats(samples),
        gamma_floor=floor,
        corrected_design=design_rec,
        boundary_linear=boundary_layer_linear(corrected),
        boundary_runs=boundary_runs,
        literal_filter_hz=f_lit,
        literal_runs=literal_runs,
        literal_linear=literal_filter_linear(lin_gains),
        seconds=time.perf_counter() - t_start,
    )
