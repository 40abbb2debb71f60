"""Command-line interface: ``heli-mj run | compare | synth | paper | lab | study | falsify |
boundary | sensitivity | inspect | bench | identify``.

The only place that parses arguments, installs signal handlers, prints, and maps
errors to exit codes (``docs/architecture.md``):

====  ==================================================================================
exit  meaning
====  ==================================================================================
0     done
1     the work itself failed: an infeasible synthesis, a diverged run, a study with no
      successful run, a falsification that found a counterexample, a full disk or
      another error while writing outputs
2     bad input: an argument, a file, a setting or an output folder that cannot be used
130+  interrupted: 128 + the signal number (SIGINT 130, SIGTERM 143); what finished is kept
====  ==================================================================================

Every error is one line on stderr, never a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from heli_mj.cli.errors import EXIT_FAILURE, EXIT_USAGE
from heli_mj.cli.signals import Interrupt

__all__ = ["EXIT_FAILURE", "EXIT_INTERRUPTED", "EXIT_USAGE", "INTERRUPT", "main"]

EXIT_INTERRUPTED = 130  # a signal's number is unknown: SIGINT's 128 + 2

#: The process-wide stop flag, installed first thing in :func:`main`.
INTERRUPT = Interrupt()


def main(argv: Sequence[str] | None = None) -> int:
    INTERRUPT.reset()
    INTERRUPT.install()
    try:
        from heli_mj.cli.commands import dispatch  # the heavy imports come after the handler

        return dispatch(argv, INTERRUPT)
    except KeyboardInterrupt as exc:
        from heli_mj.loop.usercode import SignalInterrupt

        if not INTERRUPT.requested and not isinstance(exc, SignalInterrupt):
            # no signal came: code of the user's raised it (a controller's own)
            print(
                "heli-mj: error: KeyboardInterrupt raised by code, not by a signal", file=sys.stderr
            )
            return EXIT_FAILURE
        print("heli-mj: interrupted", file=sys.stderr)
        return INTERRUPT.exit_code if INTERRUPT.requested else EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - the imports themselves failed (ulimit -v)
        from heli_mj.cli.errors import classify

        code, text = classify(exc)
        print(text, file=sys.stderr)
        return code
    finally:
        INTERRUPT.restore()


if __name__ == "__main__":
    sys.exit(main())
