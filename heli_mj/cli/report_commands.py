"""The reports of fixed work and the tools around a run: ``heli-mj paper``, ``lab``,
``bench`` and ``inspect`` (an MCAP log, whole or cut short)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from heli_mj.cli.errors import EXIT_USAGE, UsageError
from heli_mj.cli.progress import LazyBar, prepare_loop
from heli_mj.cli.signals import Interrupt


def cmd_paper(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.jobs.paper import write_report

    prepare_loop(interrupt)
    t0 = time.perf_counter()
    bar = LazyBar(unit="run", desc="paper runs")
    try:
        path = write_report(
            args.out,
            duration=args.duration,
            seed=args.seed,
            n_seeds=args.seeds,
            progress=bar,
            stop_requested=interrupt,
        )
    finally:
        bar.close()
    if path is None:
        print(
            f"interrupted: no report written (it needs every run; the gains are in "
            f"{Path(args.out) / 'gains'})"
        )
        return interrupt.exit_code
    print(f"report written to {path} ({time.perf_counter() - t0:.1f} s)")
    return interrupt.exit_code if interrupt() else 0


def cmd_lab(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.jobs.lab import lab_report

    prepare_loop(interrupt)
    bar = LazyBar(unit="run", desc="lab task")
    try:
        paths = lab_report(
            args.out, duration=args.duration, seed=args.seed, progress=bar, stop_requested=interrupt
        )
    finally:
        bar.close()
    if not paths:
        print(
            f"heli-mj lab: interrupted by {interrupt.signal_name or 'a signal'}: no report "
            "written (it needs every run; an earlier report stays as it was)",
            file=sys.stderr,
        )
        return interrupt.exit_code
    print(
        f"lab report: {paths['report']}"
        + (f", figure {paths['figure']}" if "figure" in paths else "")
    )
    return interrupt.exit_code if interrupt() else 0


def cmd_bench(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.bench import run_bench

    prepare_loop(interrupt)
    report = run_bench(
        quick=bool(args.quick),
        progress=lambda text: print(text, flush=True),
        stop_requested=interrupt,
    )
    print(report)
    return interrupt.exit_code if interrupt() else 0


def cmd_inspect(args: argparse.Namespace, interrupt: Interrupt) -> int:
    """Topics, counts, time span and attachments of an MCAP log; a log whose writer was
    killed (``run.mcap.partial``) is read up to its last complete chunk, and says so."""
    from heli_mj.records.mcap import read_summary

    path = Path(args.path)
    if path.is_dir():
        found = [p for p in (path / "run.mcap", path / "run.mcap.partial") if p.is_file()]
        if not found:
            raise UsageError(f"heli-mj inspect: {path}: no run.mcap or run.mcap.partial here")
        path = found[0]
    elif not path.is_file():
        raise UsageError(f"heli-mj inspect: {path}: " + _not_a_file(path))
    try:
        info = read_summary(path)
    except ValueError as exc:
        raise UsageError(f"heli-mj inspect: {exc}") from None
    from heli_mj.records.mcap import check_crcs

    damage = [] if info["recovered"] else check_crcs(path)
    span = (info["end_ns"] - info["start_ns"]) / 1e9 if info["message_count"] else 0.0
    print(
        f"{path}: {info['message_count']} messages over {span:.3f} s "
        f"(t = {info['start_ns'] / 1e9:.3f} .. {info['end_ns'] / 1e9:.3f} s)"
    )
    if info["recovered"]:
        print(
            f"  recovered: the {info['note']} -- its writer was killed or cut off before "
            "it closed the file; what is listed is whole"
        )
    for topic, (schema, encoding, count) in info["topics"].items():
        print(f"  {topic:<28} {count:>9} messages  {schema} ({encoding})")
    if info["attachments"]:
        print(f"  attachments: {', '.join(info['attachments'])}")
    if info["metadata"]:
        print(f"  metadata: {', '.join(info['metadata'])}")
    if damage:
        print(
            f"heli-mj inspect: {path}: DAMAGED: {'; '.join(damage[:3])}"
            + (f" and {len(damage) - 3} more" if len(damage) > 3 else ""),
            file=sys.stderr,
        )
        return EXIT_USAGE
    return 0


def _not_a_file(path: Path) -> str:
    """What ``path`` is when it is not a regular file (a FIFO is not "no such file")."""
    import stat

    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return "no such file"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    for test, what in (
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return f"is {what}, not an MCAP file"
    return "is not a regular file"
