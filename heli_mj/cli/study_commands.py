"""``heli-mj study`` and the searches over a study's box: ``falsify``, ``boundary`` and
``sensitivity``; their common setup, interruption and summary lines."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from heli_mj.cli.errors import EXIT_FAILURE
from heli_mj.cli.progress import LazyBar, prepare_loop, start_live_view
from heli_mj.cli.signals import Interrupt, study_worker_signals
from heli_mj.records.live import newest_run_log

if TYPE_CHECKING:
    from heli_mj.jobs.study import Study


def cmd_study(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """``heli-mj study FILE.toml [--out DIR] [--jobs N] [--scheduler S] [--log-runs]``, or
    ``heli-mj study --report DIR``. An interrupted study exits 128 + the signal number
    after storing what finished; a study none of whose runs succeeded exits 1."""
    from heli_mj.jobs.study import StudyError, load_study, run_study
    from heli_mj.jobs.study import report as study_report

    if args.report is not None:
        if args.file is not None:
            raise StudyError("give a study FILE.toml or --report DIR, not both")
        paths = study_report.rebuild_report(args.report)
        print(f"report rebuilt from the stored results: {paths['summary']}")
        return 0
    if args.file is None:
        raise StudyError("a study FILE.toml is required (or --report DIR to rebuild a report)")
    study = load_study(args.file)
    out = args.out or Path("runs") / f"study-{study.name}"
    if args.jobs == 0:
        raise StudyError("--jobs must be >= 1")
    prepare_loop(interrupt)
    live = start_live_view(args.live, "study") if getattr(args, "live", None) is not None else None
    if live is not None and not args.log_runs:
        print("live view: the study's progress; add --log-runs to see its latest run too")
    bar = LazyBar(unit="run", desc=study.name)
    shown_ns = [0]

    def progress(done: int, total: int) -> None:
        bar(done, total)
        if live is not None:
            live.study_status(done, total, study=study.name)
            if args.log_runs:
                newest = newest_run_log(out / "runs", shown_ns[0])
                if newest is not None:
                    path, run_id, shown_ns[0] = newest
                    live.show_run(path, run_id)

    try:
        result = run_study(
            study,
            out,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=progress,
            log_runs=args.log_runs,
            stop_requested=interrupt,
            worker_init=study_worker_signals,
            run_time_limit_s=args.run_time_limit,
        )
    finally:
        bar.close()
        if live is not None:
            live.close()
    if result.interrupted:
        print(
            f"heli-mj study: interrupted by {interrupt.signal_name or 'SIGINT'}: "
            f"{result.stored} of {result.total} runs stored in {out}; rerun the same "
            "command to resume",
            file=sys.stderr,
        )
        return interrupt.exit_code
    paths = study_report.write_report(out)
    s = result.status
    print(
        f"heli-mj study {study.name}: {result.total} runs ({result.ran} run now, "
        f"{result.resumed} already stored) in {result.wall_s:.1f} s "
        f"({result.runs_per_s:.1f} runs/s, {result.executor}); ok {s['ok']}, diverged "
        f"{s['diverged']}, error {s['error']}"
        + (
            f", unknown status {s['unknown']} (rows not written by heli-mj)"
            if s.get("unknown")
            else ""
        )
    )
    for line in paths.get("rates", []):
        print(f"  {line}")
    print(f"  summary: {paths['summary']}")
    if result.machine_failures:
        print(
            f"heli-mj study: {result.machine_failures} runs failed for lack of disk and "
            f"were not stored (first: {result.machine_error}); free space and rerun the "
            "same command to make them",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    if s.get("ok", 0) == 0:
        print(
            f"heli-mj study: no run of {study.name} succeeded (diverged {s['diverged']}, "
            f"error {s['error']}); see {paths['summary']}",
            file=sys.stderr,
        )
        return _late_signal("study", interrupt) or EXIT_FAILURE
    return _late_signal("study", interrupt) or 0


def _late_signal(what: str, interrupt: Interrupt) -> int | None:
    """128 + the signal, with a note, if one arrived after the runs were complete (while
    the report was written, which then finished: its files are whole); else None."""
    if not interrupt():
        return None
    print(
        f"heli-mj {what}: {interrupt.signal_name} arrived after the runs were complete; "
        "the report was finished and its files are whole",
        file=sys.stderr,
    )
    return interrupt.exit_code


def _search_setup(
    args: argparse.Namespace, interrupt: Interrupt, what: str
) -> tuple[Study, Path, dict[str, Any]]:
    from heli_mj.jobs.study import load_study

    study = load_study(args.file)
    if getattr(args, "requirement", None) is not None:
        study.requirement(args.requirement)  # a bad name fails before anything starts
    from heli_mj.jobs.falsify.space import SearchSpace

    # the box and the designs are checked before the loop loads (its compile announces
    # itself: a bad name must be the only line)
    names = [n for n in (getattr(args, "x", None), getattr(args, "y", None)) if n] or None
    SearchSpace.from_study(study, names).arms(args.design)
    out = args.out or Path("runs") / f"{what}-{study.name}"
    prepare_loop(interrupt)
    return (
        study,
        out,
        {
            "jobs": args.jobs,
            "scheduler": args.scheduler,
            "designs": args.design,
            "stop_requested": interrupt,
            "worker_init": study_worker_signals,
        },
    )


def _interrupted(what: str, result: Any, interrupt: Interrupt) -> int:
    print(
        f"heli-mj {what}: interrupted by {interrupt.signal_name or 'SIGINT'}: "
        f"{result.ran + result.reused} runs stored in {result.out}; rerun the same command "
        "to resume",
        file=sys.stderr,
    )
    return interrupt.exit_code


def _runs_line(result: Any) -> str:
    return (
        f"  runs: {result.runs} ({result.ran} run now, {result.reused} already stored) in "
        f"{result.wall_s:.1f} s ({result.executor})"
    )


def cmd_falsify(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """``heli-mj falsify FILE.toml --requirement NAME [--budget N] ...``: exit 1 if a
    counterexample was found (the requirement is violated), 0 if none was."""
    from heli_mj.jobs.falsify import falsify

    study, out, kw = _search_setup(args, interrupt, "falsify")
    bar = LazyBar(unit="run", desc=f"falsify {args.requirement}")
    try:
        result = falsify(
            study,
            out,
            args.requirement,
            budget=args.budget,
            seed=args.seed,
            popsize=args.popsize,
            stop_at_first=not args.whole_budget,
            progress=bar,
            **kw,
        )
    finally:
        bar.close()
    if result.interrupted:
        return _interrupted("falsify", result, interrupt)
    req = result.requirement
    print(
        f"heli-mj falsify {result.study}: requirement {req['name']} ({req['text']}), CMA-ES, "
        f"at most {result.budget} runs per design"
    )
    for a in result.arms:
        least = a.least
        line = f"  {a.arm.label}: {a.verdict()}"
        if a.first_counterexample:
            line += f" (first at run {a.first_counterexample})"
        if least is not None:
            values = ", ".join(f"{k} = {v:.5g}" for k, v in least.values.items())
            line += f"; least robust: rho = {least.rho:.4g} at {values}"
        print(line)
        for p in a.counterexamples[:1] or ([least] if least is not None else []):
            path = result.replays.get(p.run_id)
            if path is not None:
                from heli_mj.jobs.study.summary import replay_command

                print(f"    replay: {replay_command(p.run_id, path)}")
    print(_runs_line(result))
    print(f"  report: {result.report}")
    return _late_signal("falsify", interrupt) or (EXIT_FAILURE if result.falsified else 0)


def cmd_boundary(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """``heli-mj boundary FILE.toml --x VAR [--y VAR] [--grid DIR] ...``."""
    from heli_mj.jobs.falsify.boundary import margin_rows, trace_boundary

    study, out, kw = _search_setup(args, interrupt, "boundary")
    bar = LazyBar(unit="run", desc="boundary")
    try:
        result = trace_boundary(
            study,
            out,
            args.x,
            args.y,
            budget=args.budget,
            rays=args.rays,
            requirement=args.requirement,
            grid=args.grid,
            progress=bar,
            **kw,
        )
    finally:
        bar.close()
    if result.interrupted:
        return _interrupted("boundary", result, interrupt)
    print(
        f"heli-mj boundary {result.study}: {' x '.join(result.variables)}, pass = "
        f"{result.criterion}; bisection along rays from nominal"
    )
    rows = margin_rows(result)
    for a in result.arms:
        nr = a.nearest
        if a.search.nominal_passes is False:
            where = "fails at nominal (no margin)"
        elif nr is None:
            where = "no failure found in the box"
        else:
            where = "nearest failure at " + ", ".join(
                f"{k} = {v:.4g}" for k, v in nr["values"].items()
            )
        print(f"  {a.arm.label} ({a.spent} run{'s' if a.spent != 1 else ''}): {where}")
        for r in rows:
            if r[0] == a.arm.label and a.search.nominal_passes and r[6] != "-":
                print(f"    {r[1].strip('`')} {r[3]}: margin {r[6]} ({r[7]} of nominal)")
        if a.agreement:
            g = a.agreement
            print(
                f"    against the grid: {g['agree']} of {g['points']} grid points agree; "
                f"{g['disagree']} differ, {g['disagree_at_boundary']} of them next to the "
                "boundary"
            )
    print(
        f"  runs: {result.runs} for the boundary ({result.ran} run now, {result.reused} "
        f"already stored) in {result.wall_s:.1f} s; the study's grid: {result.grid_runs} "
        f"runs ({result.grid_per_arm} per design)"
    )
    print(f"  report: {result.report}; picture: {result.figure}")
    return _late_signal("boundary", interrupt) or 0


def cmd_sensitivity(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """``heli-mj sensitivity FILE.toml --requirement NAME [--samples N] [--method M]``."""
    from heli_mj.jobs.falsify.sensitivity import (
        check_samples,
        ranking_rows,
        samples_warning,
        sensitivity,
    )

    check_samples(args.method, args.samples)  # before the study and the loop are loaded
    if (warning := samples_warning(args.method, args.samples)) is not None:
        print(f"heli-mj sensitivity: warning: {warning}", file=sys.stderr)
    study, out, kw = _search_setup(args, interrupt, "sensitivity")
    bar = LazyBar(unit="run", desc=f"sensitivity {args.requirement}")
    try:
        result = sensitivity(
            study,
            out,
            args.requirement,
            samples=args.samples,
            method=args.method,
            seed=args.seed,
            progress=bar,
            **kw,
        )
    finally:
        bar.close()
    if result.interrupted:
        return _interrupted("sensitivity", result, interrupt)
    index = "ST" if result.method == "sobol" else "mu*"
    print(
        f"heli-mj sensitivity {result.study}: requirement {result.requirement['name']}, "
        f"{result.method}, {result.samples} samples"
    )
    for a in result.arms:
        mine = [r for r in ranking_rows(result) if r[0] == a.arm.label]
        if a.indices is None:
            print(f"  {a.arm.label}: {a.note}")
            continue
        print(
            f"  {a.arm.label}: "
            + "; ".join(f"{r[1]}. {r[2].strip('`')} ({index} {r[3]})" for r in mine)
        )
    print(_runs_line(result))
    print(f"  report: {result.report}")
    return _late_signal("sensitivity", interrupt) or 0
