"""The helper processes heli-mj starts: each ends with its parent, and how many cores
they may use.

Study workers, the process pool's forkserver, the supervised child of a user
controller's runs (``jobs/study``) and video render workers (``records/video``) call
:func:`die_with_parent` first thing, so that none outlives the process that started it,
``kill -9`` included. It lives below both rooms so that a render worker imports nothing
of the jobs.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys


def die_with_parent() -> None:
    """End this process when its parent dies, whatever kills it (``kill -9`` too).

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, then a check that the parent had not
    already gone before the call (an orphan is re-parented, to init or a subreaper). A
    pool worker's parent is the forkserver, which does the same with the study process
    (:mod:`heli_mj.jobs.study.forkserver_guard`), so a killed study takes both down.
    Elsewhere this does nothing (the pool's own broken-pipe detection remains).
    """
    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - no prctl: best effort only
        return
    if os.getppid() != parent or parent == 1:
        os._exit(1)


def available_cores() -> int:
    """The cores this process may run on (its affinity; all of the machine's elsewhere):
    a study's default workers and the video's render processes count them."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
