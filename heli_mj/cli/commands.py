"""The commands by name, and :func:`dispatch`: parse, call the command, map an error to
its exit code and one line.

Each family lives in its own module and calls its job with typed arguments and
callbacks, then prints the job's summary: ``run_commands`` (run, its replay with
``--config``, compare), ``study_commands`` (study, falsify, boundary, sensitivity),
``report_commands`` (paper, lab, bench, inspect), ``synth``, ``identify`` and
``export_commands`` (export-fmu); the bars are in ``progress``, a run's settings from
the command line in ``run_config``, the replay's path rewriting in ``replay``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from heli_mj.cli.errors import UsageError, classify
from heli_mj.cli.export_commands import cmd_export_fmu
from heli_mj.cli.identify import cmd_identify
from heli_mj.cli.parser import build_parser
from heli_mj.cli.report_commands import cmd_bench, cmd_inspect, cmd_lab, cmd_paper
from heli_mj.cli.run_commands import cmd_compare, cmd_run
from heli_mj.cli.signals import Interrupt
from heli_mj.cli.study_commands import cmd_boundary, cmd_falsify, cmd_sensitivity, cmd_study
from heli_mj.cli.synth import cmd_synth


def dispatch(argv: Sequence[str] | None, interrupt: Interrupt) -> int:
    try:
        args = build_parser().parse_args(argv)
        if args.command is None:
            raise UsageError(
                "heli-mj: a command is required ("
                + ", ".join(COMMANDS)
                + "); try 'heli-mj run' or 'heli-mj --help'"
            )
        return COMMANDS[args.command](args, interrupt)
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, exit code
        code, text = classify(exc)
        print(text, file=sys.stderr)
        return code


COMMANDS: dict[str, Callable[[argparse.Namespace, Interrupt], int]] = {
    "synth": cmd_synth,
    "run": cmd_run,
    "compare": cmd_compare,
    "paper": cmd_paper,
    "lab": cmd_lab,
    "study": cmd_study,
    "falsify": cmd_falsify,
    "boundary": cmd_boundary,
    "sensitivity": cmd_sensitivity,
    "bench": cmd_bench,
    "inspect": cmd_inspect,
    "identify": cmd_identify,
    "export-fmu": cmd_export_fmu,
}
