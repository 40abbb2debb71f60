"""The command line's grammar: every command, every option, with its help text.

One concept over 600 lines: most of it is help text, which reads best beside its option
(``identify``'s options are in ``identify.py``, beside its command).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import math
from pathlib import Path
from typing import NoReturn

from heli_mj.cli.errors import UsageError
from heli_mj.plants.presets import RIGS
from heli_mj_controllers.designs import DESIGNS


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, not usage + error
        raise UsageError(f"{self.prog}: {message}")


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def counts(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three integers E,P,T, got {text!r}") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three integers E,P,T, got {text!r}")
    return values


def pose(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected E,P or E,P,dE,dP in deg, got {text!r}"
        ) from None
    if len(values) not in (2, 4) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected 2 or 4 finite numbers, got {text!r}")
    return values + [0.0] * (4 - len(values))


def positive_int(text: str) -> int:
    value = nonneg_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def out_folder(text: str) -> Path:
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder, got an empty string")
    return Path(text)


def _add_run_options(p: argparse.ArgumentParser, *, plant: bool = True) -> None:
    if plant:
        p.add_argument(
            "--plant",
            choices=("analytic", "mujoco"),
            default="mujoco",
            help="the plant: the MuJoCo rig (default) or the paper's analytic model",
        )
    p.add_argument(
        "--rig",
        default="paper",
        metavar="RIG",
        help="the rig both plants are built as: paper (Table 2, default), quanser "
        "(Quanser's compiled lab model: thrust constant, arms, inertias, 24 V "
        "amplifier; nose heavy, +7.46 V trim per motor; assets/README.md), "
        "trento (the identified Trento/LAAS benchmark rig; docs/rigs.md) or a "
        "rig FILE.toml (docs/rigs.md)",
    )
    p.add_argument(
        "--case",
        default="case3",
        help="fault scenario: case1, case2, case3 (the paper's) or a scenario "
        "FILE.toml with actuator faults, sensor faults and a reference "
        "(default case3)",
    )
    p.add_argument(
        "--design",
        choices=DESIGNS,
        default="integrated",
        help="built-in controller: the paper's nominal, separated or integrated "
        "design (default integrated)",
    )
    p.add_argument(
        "--gains",
        default="corrected",
        help="gains of the built-in design: paper (as printed), corrected (the "
        "shipped corrected design, made on Table 2), corrected-quanser (the "
        "same design made on the quanser rig's model), corrected-trento (on "
        "the trento rig's, docs/rigs.md) or a gains FILE.json "
        "(default corrected)",
    )
    p.add_argument(
        "--controller",
        default=None,
        metavar="MODULE:FACTORY",
        help="your own controller instead of --design: MODULE:FACTORY or "
        "path/to/file.py:FACTORY, called as FACTORY(params, Ts); an FMU "
        "path/to/controller.fmu (FMI 2.0/3.0 co-simulation); or a controller "
        "in another process, tcp://HOST:PORT (docs/controllers.md)",
    )
    p.add_argument(
        "--controller-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter of an FMU controller for this run (repeatable)",
    )
    p.add_argument(
        "--duration", type=positive_float, default=20.0, help="simulated seconds (default 20)"
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="noise seed (default 0)")
    p.add_argument(
        "--dt-control",
        type=positive_float,
        default=1e-3,
        help="controller sample time, s (default 0.001)",
    )
    p.add_argument(
        "--dt-plant",
        type=positive_float,
        default=None,
        help="plant step, s (default: analytic 0.001, MuJoCo 0.0005; with compare, "
        "the MuJoCo step)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a plant parameter (Table 2, e.g. J_eps=1.0) or a MuJoCo mismatch "
        "option (e.g. motor_lag_s=0.02); repeatable; --list-settings lists "
        "every name with its unit and default",
    )
    p.add_argument(
        "--x0-deg",
        type=pose,
        default=None,
        metavar="E,P[,dE,dP]",
        help="initial pose: elevation, pitch (deg) and optionally their rates "
        "(deg/s); default the paper's 30,18,0,0",
    )
    g = p.add_argument_group("the measurement chain and the command path (docs/realism.md)")
    g.add_argument(
        "--rig-chain",
        action="store_true",
        help="the rig preset's own encoders and amplifier limit (quanser: "
        "4096,4096,8192 counts and 24 V; paper: none); the options below "
        "override single settings",
    )
    g.add_argument(
        "--encoder-counts",
        type=counts,
        default=None,
        metavar="E,P,T",
        help="encoder counts per revolution of elevation, pitch, travel (0: exact; "
        "the Quanser rig: 4096,4096,8192)",
    )
    g.add_argument(
        "--rate-source",
        choices=("true", "estimated"),
        default=None,
        help="rates from a rate sensor (true, the paper) or estimated by filtered "
        "differentiation of the angle readings",
    )
    g.add_argument(
        "--rate-filter-hz",
        type=positive_float,
        default=None,
        help="corner of the rate estimator wc s/(s + wc), Hz (default 20)",
    )
    g.add_argument(
        "--sensor-delay",
        type=nonneg_int,
        default=None,
        metavar="PERIODS",
        help="measurement delay, whole control periods (default 0)",
    )
    g.add_argument(
        "--command-limit",
        type=positive_float,
        default=None,
        metavar="V",
        help="DAC/amplifier limit on the controller's command, V (default: none, the paper)",
    )
    g.add_argument(
        "--slew",
        type=positive_float,
        default=None,
        metavar="V_PER_S",
        help="slew-rate limit of the command, V/s (default: none)",
    )
    g.add_argument(
        "--command-delay",
        type=nonneg_int,
        default=None,
        metavar="PERIODS",
        help="computation delay of the command, whole control periods (default 0)",
    )
    p.add_argument(
        "--loop",
        choices=("auto", "compiled", "plain"),
        default="auto",
        help="how the closed loop runs: auto (default: compiled for the built-in "
        "designs, plain Python for other controllers), compiled or plain "
        "(the same numbers)",
    )


def installed_version() -> str:
    """The version of the installed ``heli-mj`` distribution (its metadata, not a copy)."""
    try:
        return importlib.metadata.version("heli-mj")
    except importlib.metadata.PackageNotFoundError:
        return "(not installed: no heli-mj distribution metadata)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="heli-mj",
        description="heli-mj: a testbed for fault-tolerant "
        "control of the Quanser 3-DOF helicopter (analytic model and MuJoCo rig).",
    )
    parser.add_argument(
        "--version",
        action="version",
        version=f"heli-mj {installed_version()}",
        help="the installed distribution's version, and exit",
    )
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    p = sub.add_parser("synth", help="synthesise gains (Theorems 2-4)")
    p.add_argument(
        "--design",
        choices=("integrated", "separated"),
        default="integrated",
        help="integrated (Theorem 4) or separated (Theorems 2 + 3)",
    )
    p.add_argument(
        "--variant",
        choices=("printed", "matched"),
        default="matched",
        help="matched (default) drops the zero Theta g(x) term; printed is as printed",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--gamma", type=positive_float, default=None, help="fixed H-infinity level")
    g.add_argument("--min-gamma", action="store_true", help="minimise gamma (gamma^2 a variable)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a scalar of the theorem: eps1, eps2, eps3 (Thm 4), eps_s, gamma_s1, "
        "gamma_s2 (Thms 2-3); repeatable",
    )
    p.add_argument(
        "--lambda",
        dest="lambda_",
        default=None,
        metavar="L1,L2",
        help="sliding surface Y1 = [-Bl^-1 diag(L1, L2), 0] instead of the printed Y1 = 0.1",
    )
    p.add_argument(
        "--smc",
        choices=("remark3", "paper"),
        default="remark3",
        help="SMC constants: remark3 (default) sets phi = 1.1 ||x(0)||, varphi = "
        "1.2 omega phi and theta0 for a 20 1/s boundary layer; paper keeps "
        "phi = 0.4, varphi = 7.6, theta0 = 0.001 (which violate Remark 3)",
    )
    p.add_argument(
        "--corrected",
        action="store_true",
        help="re-synthesise the corrected design of --design (what --gains "
        "corrected, with --rig quanser corrected-quanser, runs from its "
        "shipped file)",
    )
    p.add_argument(
        "--rig",
        choices=RIGS,
        default="paper",
        help="design on this rig's nominal model: paper (Table 2, default) or "
        "quanser (the gains file records the parameters)",
    )
    p.add_argument("--out", type=out_folder, default=None, help="write the gains JSON here")

    p = sub.add_parser("run", help="one closed-loop run (default: the main job, case 3 on MuJoCo)")
    _add_run_options(p)
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.json",
        help="replay a stored configuration (a run's config.json or a study's "
        "replay/<run_id>.json); the other run options are then ignored",
    )
    p.add_argument(
        "--out",
        type=out_folder,
        default=None,
        help="output folder, new or empty (default runs/<timestamp>-<case>-"
        "<controller>-<plant>); a run never writes into a folder that "
        "holds other files",
    )
    p.add_argument("--no-video", action="store_true", help="skip the video (MuJoCo plant)")
    p.add_argument("--no-mcap", action="store_true", help="skip the MCAP log")
    p.add_argument(
        "--no-plots",
        action="store_true",
        help="skip the plots (metrics, config and the MCAP log are still written)",
    )
    p.add_argument(
        "--no-overlay-run",
        action="store_true",
        help="skip the analytic run used for the MuJoCo-vs-analytic overlay",
    )
    p.add_argument(
        "--list-settings",
        action="store_true",
        help="list every --set name with its unit and default, and exit",
    )
    p.add_argument(
        "--realtime",
        type=positive_float,
        nargs="?",
        const=1.0,
        default=None,
        metavar="FACTOR",
        help="pace the run to the wall clock, FACTOR times real time (default 1 "
        "when given without a number); overruns go to metrics.json",
    )
    p.add_argument(
        "--live",
        type=int,
        nargs="?",
        const=8765,
        default=None,
        metavar="PORT",
        help="serve the run live to the Foxglove app on ws://127.0.0.1:PORT "
        "(default 8765; 0: any free port), with the MCAP's topics",
    )

    p = sub.add_parser("compare", help="one scenario on both plants, with residuals")
    _add_run_options(p, plant=False)
    p.add_argument(
        "--out",
        type=out_folder,
        default=None,
        help="output folder (default runs/<timestamp>-<case>-<controller>-compare)",
    )

    p = sub.add_parser("study", help="a model-mismatch study over many runs (resumable)")
    p.add_argument("file", nargs="?", type=Path, help="study FILE.toml")
    p.add_argument(
        "--out",
        type=out_folder,
        default=None,
        help="study folder (default runs/study-<name>); rerun to resume",
    )
    p.add_argument(
        "--jobs", type=nonneg_int, default=None, help="worker processes (default: all cores)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address tcp://HOST:PORT, or 'local' for a LocalCluster",
    )
    p.add_argument("--log-runs", action="store_true", help="write an MCAP log for every run")
    p.add_argument(
        "--live",
        type=int,
        nargs="?",
        const=8765,
        default=None,
        metavar="PORT",
        help="publish the study's progress live to the Foxglove app on "
        "ws://127.0.0.1:PORT (default 8765), topic /study/progress",
    )
    p.add_argument(
        "--run-time-limit",
        type=positive_float,
        default=None,
        metavar="S",
        help="wall-clock limit of each run of a user controller, s (default 60 + "
        "10 x the run's duration); a run past it is stored as an error",
    )
    p.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="DIR",
        help="rebuild summary.md and the maps of DIR from its stored results",
    )

    p = sub.add_parser("inspect", help="what an MCAP log holds (also one whose run was killed)")
    p.add_argument(
        "path",
        type=Path,
        help="an .mcap file, or a run folder (its run.mcap, else run.mcap.partial)",
    )
    _add_search_parsers(sub)
    _add_export_parser(sub)
    from heli_mj.cli.identify import add_parser as _add_identify_parser

    _add_identify_parser(sub)

    p = sub.add_parser("bench", help="speed of the closed loops, logging, video and studies")
    p.add_argument("--quick", action="store_true", help="shorter runs (a smoke test)")

    p = sub.add_parser(
        "lab",
        help="the lab's tracking task with the paper's fault cases, "
        "every design, both plants (lab.md, lab.png)",
    )
    p.add_argument(
        "--out", type=out_folder, default=Path("runs/lab"), help="report folder (default runs/lab)"
    )
    p.add_argument(
        "--duration",
        type=positive_float,
        default=60.0,
        help="simulated seconds per run (default 60, the profile's length)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="noise seed (default 0)")

    p = sub.add_parser("paper", help="reproduce Section 6 and write report.md")
    p.add_argument("--out", type=out_folder, required=True, help="report folder")
    p.add_argument(
        "--duration",
        type=positive_float,
        default=20.0,
        help="simulated seconds per run (default 20)",
    )
    p.add_argument(
        "--seed",
        type=nonneg_int,
        default=0,
        help="noise seed of the figures and the single-run tables (default 0)",
    )
    p.add_argument(
        "--seeds",
        type=positive_int,
        default=20,
        help="seeds per design, case and gain set behind the claims table "
        "(default 20: --seed, --seed + 1, ...; each past the first also "
        "varies the fault onset, the initial pose and the plant parameters)",
    )
    return parser


def _add_executor_options(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--design",
        action="append",
        default=None,
        metavar="NAME",
        help="only this design (or controller) of the study; repeatable (default: every one)",
    )
    p.add_argument(
        "--out",
        type=out_folder,
        default=None,
        help=f"search folder (default runs/{what}-<name>); rerun to resume, and "
        "searches of one study file may share it (their runs are reused)",
    )
    p.add_argument(
        "--jobs", type=positive_int, default=None, help="worker processes (default: all cores)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address tcp://HOST:PORT, or 'local' for a LocalCluster",
    )


def _add_search_parsers(sub: argparse._SubParsersAction) -> None:
    """falsify, boundary, sensitivity: searches over a study file's box (docs/falsify.md)."""
    p = sub.add_parser(
        "falsify",
        help="search a study's box for runs that violate a requirement (CMA-ES; resumable)",
    )
    p.add_argument(
        "file",
        type=Path,
        help="study FILE.toml: [vary] spans the box, [requirements] names the formulas",
    )
    p.add_argument(
        "--requirement",
        required=True,
        metavar="NAME",
        help="the requirement to falsify (a name of the study's [requirements])",
    )
    p.add_argument(
        "--budget",
        type=positive_int,
        default=100,
        help="runs per design, a hard limit (default 100)",
    )
    p.add_argument(
        "--seed",
        type=nonneg_int,
        default=None,
        help="seed of the search (default: the study's seed)",
    )
    p.add_argument(
        "--popsize",
        type=positive_int,
        default=None,
        help="CMA-ES candidates per generation (default 4 + 3 ln d, d the number "
        "of varied quantities)",
    )
    p.add_argument(
        "--whole-budget",
        action="store_true",
        help="keep minimising the robustness after the first counterexample, "
        "until the budget is spent (default: stop at the end of that "
        "generation)",
    )
    _add_executor_options(p, "falsify")

    p = sub.add_parser(
        "boundary",
        help="trace where each design stops working in one or "
        "two varied quantities, and its margins (resumable)",
    )
    p.add_argument("file", type=Path, help="study FILE.toml: [vary] spans the box")
    p.add_argument(
        "--x", required=True, metavar="VAR", help="the first varied quantity, e.g. params.K_f"
    )
    p.add_argument(
        "--y",
        default=None,
        metavar="VAR",
        help="the second varied quantity (default: trace --x alone)",
    )
    p.add_argument(
        "--budget",
        type=positive_int,
        default=29,
        help="runs per design (default 29: a quarter of a 13 x 9 grid)",
    )
    p.add_argument(
        "--requirement",
        default=None,
        metavar="NAME",
        help="pass = this requirement's robustness >= 0 (default: the study's "
        "success criterion, the one its maps show)",
    )
    p.add_argument(
        "--grid",
        type=Path,
        default=None,
        metavar="DIR",
        help="a 'heli-mj study' folder of the same file: draw the boundary over "
        "its map and count where the two agree",
    )
    p.add_argument(
        "--rays",
        type=positive_int,
        default=8,
        help="initial rays from nominal in two variables (default 8: both axes "
        "both ways and the diagonals)",
    )
    _add_executor_options(p, "boundary")

    p = sub.add_parser(
        "sensitivity",
        help="rank the varied quantities by their effect on "
        "a requirement's robustness (Sobol or Morris)",
    )
    p.add_argument("file", type=Path, help="study FILE.toml: [vary] spans the box")
    p.add_argument(
        "--requirement",
        required=True,
        metavar="NAME",
        help="the requirement whose robustness is analysed",
    )
    p.add_argument(
        "--samples",
        type=positive_int,
        default=32,
        help="Sobol base samples N, a power of 2 (N (d + 2) runs per design), or "
        "Morris trajectories (N (d + 1) runs) (default 32)",
    )
    p.add_argument(
        "--method",
        choices=("sobol", "morris"),
        default="sobol",
        help="sobol (first and total order indices, default) or morris (a cheaper screening)",
    )
    p.add_argument(
        "--seed",
        type=nonneg_int,
        default=None,
        help="seed of the sample and the bootstrap (default: the study's seed)",
    )
    _add_executor_options(p, "sensitivity")


def _add_export_parser(sub: argparse._SubParsersAction) -> None:
    """export-fmu: the rig as an FMU for another tool's model (docs/controllers.md)."""
    p = sub.add_parser(
        "export-fmu",
        help="the rig as an FMI 2.0 co-simulation FMU (motor voltages in, angles and rates out)",
    )
    p.add_argument(
        "--rig",
        default="paper",
        metavar="RIG",
        help="paper (default), quanser, trento or a rig FILE.toml (copied into the FMU)",
    )
    p.add_argument(
        "--plant",
        choices=("mujoco", "analytic"),
        default="mujoco",
        help="the MuJoCo rig (default) or the paper's analytic model",
    )
    p.add_argument(
        "--dt-control",
        type=positive_float,
        default=1e-3,
        metavar="S",
        help="control period, s (default 0.001); every step of the FMU is whole periods",
    )
    p.add_argument("--out", type=out_folder, required=True, help="the .fmu file to write")
    p.add_argument("--replace", action="store_true", help="replace an existing --out file")
