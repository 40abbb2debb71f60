"""``heli-mj identify``: its options and its command (docs/identify.md).

``parser.py`` and ``commands.py`` call in here; nothing here imports them back (the
architecture test forbids import circles).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from heli_mj.cli.progress import LazyBar
from heli_mj.cli.signals import Interrupt, ignore_signals_in_worker


def _int(text: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"expected an integer >= {least}, got {text!r}")
    return value


def nonneg_int(text: str) -> int:
    return _int(text, 0)


def positive_int(text: str) -> int:
    return _int(text, 1)


def counts(text: str) -> list[int]:
    values = [_int(v, 0) for v in text.split(",")]
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three integers E,P,T, got {text!r}")
    return values


def out_folder(text: str) -> Path:
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder, got an empty string")
    return Path(text)


def add_parser(sub: argparse._SubParsersAction) -> None:
    from heli_mj.plants.presets import RIGS

    p = sub.add_parser(
        "identify",
        help="calibrate a rig preset to your own hardware from "
        "recorded experiments (docs/identify.md)",
    )
    p.add_argument(
        "data",
        nargs="*",
        type=Path,
        metavar="DATA",
        help="identification experiments: CSV files (t, v_front, v_back, elevation, "
        "pitch[, travel], units declared), heli-mj run folders or MCAP logs",
    )
    p.add_argument(
        "--validate",
        action="append",
        type=Path,
        default=[],
        metavar="DATA",
        help="a held-out validation experiment (repeatable): reported, not fitted",
    )
    p.add_argument(
        "--steady",
        type=Path,
        default=None,
        metavar="FILE.csv",
        help="steady-state points (vs_V, eps_ss_rad) for the static thrust map",
    )
    p.add_argument(
        "--fit",
        default=None,
        metavar="NAME[,NAME...]",
        help="the parameters to fit, by their --set names (heli-mj run "
        "--list-settings), e.g. K_f,J_eps,elev_damping",
    )
    p.add_argument(
        "--bounds",
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="bounds of a fitted parameter (repeatable; default a factor 3 either "
        "side of its start, inside the field's declared range)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a value held fixed during the fit (as heli-mj run --set)",
    )
    p.add_argument(
        "--rig",
        choices=RIGS,
        default="paper",
        help="the preset the fit starts from (default paper)",
    )
    p.add_argument(
        "--plant",
        choices=("analytic", "mujoco"),
        default="analytic",
        help="replay through the analytic model (default, fast) or the MuJoCo rig",
    )
    p.add_argument(
        "--dofs",
        default="elevation,pitch,travel",
        metavar="DOF[,DOF...]",
        help="degrees of freedom compared (default all measured)",
    )
    p.add_argument(
        "--time-unit",
        choices=("s", "ms"),
        default=None,
        help="unit of the time column when the file does not declare it",
    )
    p.add_argument(
        "--angle-unit",
        choices=("rad", "deg"),
        default=None,
        help="unit of the angle columns when the file does not declare it",
    )
    p.add_argument(
        "--encoder-counts",
        type=counts,
        default=None,
        metavar="E,P,T",
        help="counts per revolution of the recording's encoders: readings move by "
        "half a count (a floor encoder's mean error)",
    )
    p.add_argument(
        "--global-budget",
        type=nonneg_int,
        default=0,
        metavar="N",
        help="CMA-ES rollouts for a global start before least squares (default 0)",
    )
    p.add_argument(
        "--max-evaluations",
        type=positive_int,
        default=200,
        metavar="N",
        help="least-squares evaluations at most (default 200)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of CMA-ES (default 0)")
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=1,
        help="worker processes for the CMA-ES rollouts (default 1)",
    )
    p.add_argument("--name", default="my-lab-rig", help="the rig file's name (default my-lab-rig)")
    p.add_argument("--out", type=out_folder, required=True, help="output folder, new or empty")


def cmd_identify(args: argparse.Namespace, interrupt: Interrupt) -> int:
    from heli_mj.cli.progress import prepare_loop
    from heli_mj.cli.run_config import parse_sets
    from heli_mj.identify import parameters as P
    from heli_mj.identify.job import IdentifyRequest, identify

    plant_params, mismatch = parse_sets(args.set)
    req = IdentifyRequest(
        out=args.out,
        identification=tuple(args.data),
        validation=tuple(args.validate),
        steady=args.steady,
        fit=tuple(P.parse_names(args.fit)) if args.fit else (),
        bounds=P.parse_bounds(args.bounds),
        fixed={P.PLANT: plant_params, P.MISMATCH: mismatch},
        rig=args.rig,
        plant=args.plant,
        dofs=tuple(d.strip() for d in args.dofs.split(",") if d.strip()),
        time_unit=args.time_unit,
        angle_unit=args.angle_unit,
        encoder_counts=tuple(args.encoder_counts) if args.encoder_counts else None,
        global_budget=args.global_budget,
        max_evaluations=args.max_evaluations,
        seed=args.seed,
        jobs=args.jobs,
        name=args.name,
    )
    bar = _StageBar()
    try:
        result = identify(
            req,
            stop_requested=interrupt,
            worker_init=ignore_signals_in_worker,
            progress=bar,
            prepare=lambda: prepare_loop(interrupt),
        )
    finally:
        bar.close()
    print(summary(result))
    if result.interrupted:
        print(
            f"heli-mj identify: interrupted by {interrupt.signal_name or 'SIGINT'}: "
            + (
                "the best fit so far is written, marked interrupted"
                if result.files
                else "stopped before the fit began; nothing written"
            ),
            file=sys.stderr,
        )
        return interrupt.exit_code
    return 0


class _StageBar:
    """``progress(stage, rollouts, 0)`` as one rollout counter per stage."""

    def __init__(self) -> None:
        self.stage: str | None = None
        self.bar: LazyBar | None = None
        self.offset = 0

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self.bar is None or stage != self.stage:
            self.close()
            self.stage = stage
            self.bar = LazyBar(unit="rollout", desc=f"identify: {stage}")
            self.offset = done - 1
        self.bar(done - self.offset, 0)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def summary(result: Any) -> str:
    info = result.info
    lines = [
        f"heli-mj identify {info['name']} (base {info['base']}, {info['plant']} plant)"
        + (": INTERRUPTED" if result.interrupted else "")
    ]
    for p in info.get("parameters", []):
        lo, hi = p["interval"]
        iv = f"95 % {lo:.5g} .. {hi:.5g}" if lo == lo and hi == hi else "no interval"
        lines.append(f"  {p['name']} = {p['value']:.6g} {p['unit']} ({iv}; start {p['start']:.5g})")
    for set_name, exp, r in info.get("rms_rows", []):
        lines.append(
            f"  RMS {set_name} {exp}: elevation {r[0]:.3f}, pitch {r[1]:.3f}, travel "
            + ("n/a" if r[2] != r[2] else f"{r[2]:.3f}")
            + " deg"
        )
    for w in info.get("warnings", []):
        lines.append(f"  warning: {w}")
    st = info.get("static")
    if st:
        f = st["fitted"]
        lines.append(
            f"  static thrust map: p1- {f['p1-']:.5g}, v_sn {f['v_sn']:.4g} V, p1+ "
            f"{f['p1+']:.5g}, v_sp {f['v_sp']:.4g} V; residual {st['rms_sin']:.4g} "
            f"in sin(eps) ({st['rms_deg']:.3f} deg); {st['map_at_10V']:.4g} at 10 V"
        )
    for name, path in result.files.items():
        lines.append(f"  {name:<7} {path}")
    return "\n".join(lines)
