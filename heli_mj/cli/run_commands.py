"""``heli-mj run`` (and its replay, ``run --config``) and ``heli-mj compare``: one run's
settings to the job, its bars, and its summary."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from heli_mj.cli.errors import EXIT_FAILURE
from heli_mj.cli.progress import PhaseBars, prepare_loop, start_live_view
from heli_mj.cli.replay import load_config_file
from heli_mj.cli.run_config import config_from_args, default_out, list_settings
from heli_mj.cli.signals import Interrupt, ignore_signals_in_worker

if TYPE_CHECKING:
    from heli_mj.jobs.run import RunResult


def cmd_run(args: argparse.Namespace, interrupt: Interrupt) -> int:
    if args.list_settings:
        return list_settings(args.rig)
    from heli_mj.jobs.run import record_run
    from heli_mj.resolved import ResolvedRun

    run = load_config_file(args.config) if args.config else config_from_args(args)
    cfg = run.config if isinstance(run, ResolvedRun) else run  # a --config run comes resolved
    out = args.out or default_out(cfg)
    if interrupt():
        print(
            f"heli-mj run: interrupted by {interrupt.signal_name} before the run started; "
            "nothing written",
            file=sys.stderr,
        )
        return interrupt.exit_code
    live = start_live_view(args.live, "run") if args.live is not None else None
    bars = PhaseBars(f"{cfg.plant} {cfg.case}")
    try:
        result = record_run(
            run,
            out,
            video=not args.no_video,
            mcap=not args.no_mcap,
            overlay=not args.no_overlay_run,
            plots=not args.no_plots,
            progress=bars,
            stop_requested=interrupt,
            prepare=lambda: prepare_loop(interrupt),
            worker_init=ignore_signals_in_worker,
            realtime=args.realtime,
            live=live,
        )
    finally:
        bars.close()
        if live is not None:
            live.close()
    print(run_summary(result, interrupt.signal_name))
    if result.interrupted:
        return interrupt.exit_code
    if interrupt():  # the run was complete when the signal came: its files say so
        print(
            f"heli-mj run: {interrupt.signal_name} arrived after the run was complete; "
            "its files are whole",
            file=sys.stderr,
        )
        return interrupt.exit_code
    return EXIT_FAILURE if result.failed else 0


def run_summary(result: RunResult, signal_name: str = "") -> str:
    exp = result.experiment
    if exp is None:
        return (
            f"heli-mj run: interrupted by {signal_name or 'a signal'} during "
            f"{result.interrupted_in}; nothing was simulated"
        )
    from heli_mj.records.metrics import success

    m = exp.metrics
    cfg = exp.config
    who = cfg.controller or f"{cfg.design} design, {cfg.gains} gains"
    rig = "" if cfg.rig == "paper" else f" ({cfg.rig} rig)"
    lines = [
        f"heli-mj run: {cfg.case}, {who}, {cfg.plant} plant{rig}, "
        f"{exp.trajectory.n * cfg.dt_control:.2f} s simulated in {m['wall_s']:.2f} s"
    ]
    if result.interrupted:
        lines.append(
            f"  INTERRUPTED by {signal_name or 'a signal'} during "
            f"{result.interrupted_in}: the files hold the run up to t = "
            f"{exp.trajectory.n * cfg.dt_control:.3f} s"
            + ("" if result.interrupted_in == "simulate" else "; the later outputs were not made")
        )
    if m["diverged"]:
        lines.append(f"  DIVERGED: {m['diverged_reason']}")

    def f(key: str, unit: str = "") -> str:
        v = m.get(key)
        return "n/a" if v is None else (f"{v:.3g}{unit}" if isinstance(v, float) else str(v))

    tracking = m.get("tracking")
    if tracking:  # a tracking run: the error against the reference, not the angle itself

        def g(key: str) -> str:
            v = tracking.get(key)
            return "n/a" if v is None else f"{v:.3g} deg"

        settle = ", ".join(
            f"{st['axis']} step at {st['t_s']:g} s settles in "
            + ("never" if st["settling_s"] is None else f"{st['settling_s']:.2f} s")
            for st in tracking.get("steps", [])
        )
        lines.append(
            f"  tracking RMS error: elevation {g('rms_err_elevation_deg')}, pitch "
            f"{g('rms_err_pitch_deg')}, travel {g('rms_err_travel_deg')}"
            + (f"; {settle}" if settle else "")
        )
    lines += [
        f"  RMS last 10 s: elevation {f('rms_elev_last10_deg', ' deg')}, pitch "
        f"{f('rms_pitch_last10_deg', ' deg')}  ->  "
        + (
            "(regulation criterion; this run tracks a reference)"
            if tracking
            else f"{'stabilised' if success(m) else 'NOT stabilised'}"
        ),
        f"  settling (|angles| < 1 deg): {f('settling_time_s', ' s')}; saturated "
        f"{100 * (m['sat_fraction'] or 0):.1f} % of periods; stop contact {m['stop_hit']} "
        f"({f('stop_time_s', ' s')}); fault-estimate RMS {f('fe_rms_V', ' V')}",
        f"  files in {result.out}:",
    ]
    if m.get("mean_input_last5_V") is not None:
        lines.insert(
            -1,
            f"  trim: mean applied input over the last 5 s "
            f"{m['mean_input_last5_V'][0]:.3f} / {m['mean_input_last5_V'][1]:.3f} V "
            f"(front / back); closed form {m['trim_V']:.3f} V per motor at level",
        )
    for name, path in result.files.items():
        lines.append(f"    {name:<16} {path.name}")
    return "\n".join(lines)


def cmd_compare(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.jobs.compare import compare_plants

    cfg = config_from_args(args, plant="mujoco")
    out = args.out or default_out(cfg, "compare")
    text = compare_plants(
        cfg, out, stop_requested=interrupt, prepare=lambda: prepare_loop(interrupt)
    )
    if text is None:
        print(
            f"heli-mj compare: interrupted by {interrupt.signal_name or 'a signal'} before "
            "both runs were complete; nothing written",
            file=sys.stderr,
        )
        return interrupt.exit_code
    print(text)
    return interrupt.exit_code if interrupt() else 0
