"""``heli-mj`` with a signal sent to itself at a chosen phase (used by test_run_signals.py).

    python tests/helpers/run_with_signal.py SIGNAL PHASE heli-mj-arguments...

The process signals itself (``os.kill``) when the run reaches ``PHASE``, so the test is
deterministic: the real CLI, its real handlers, a real signal, at a known point.
Phases: ``before-loop`` (the MCAP is open, the loop has not run), ``simulate`` (half
way through the loop), ``outputs`` (while metrics.json and the rest are written),
``plots``, ``overlay``, ``video`` (as each starts), ``after`` (the run is complete, the
summary not yet printed); ``paper-run`` (``heli-mj paper``, as its fifth run starts).
"""

from __future__ import annotations

import os
import signal
import sys

SIG = getattr(signal, sys.argv[1])
PHASE = sys.argv[2]
sent = False


def fire() -> None:
    global sent
    if not sent:
        sent = True
        os.kill(os.getpid(), SIG)


def hook(module, name, when=lambda *a, **k: True):
    original = getattr(module, name)

    def hooked(*args, **kwargs):
        if when(*args, **kwargs):
            fire()
        return original(*args, **kwargs)

    setattr(module, name, hooked)


from heli_mj.cli import main, progress, run_commands  # noqa: E402
from heli_mj.jobs import run  # noqa: E402

if PHASE == "before-loop":
    hook(run, "run_experiment")
elif PHASE == "outputs":
    hook(run, "_write_outputs")
elif PHASE == "after":
    hook(run_commands, "run_summary")
elif PHASE == "paper-run":
    from heli_mj.jobs import paper

    started = []
    hook(paper, "run_experiment", lambda *a, **k: started.append(1) or len(started) == 5)
else:
    hook(
        progress.PhaseBars,
        "__call__",
        lambda self, phase, done, total: (
            phase == PHASE and (phase != "simulate" or done >= total // 2)
        ),
    )

sys.exit(main(sys.argv[3:]))
