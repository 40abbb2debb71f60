"""User controllers' study runs in a child process of their own: a crash, an exit, a
hang or a fork costs that run only.

A study runs user code (``controller = "file.py:make"``) many times, on whatever
worker; that code may ``os._exit``, segfault, hang in ``step()``, or fork. So a
worker (or the study process, with ``--jobs 1``) never runs it itself: it starts a
child (:func:`supervised_rows`) that runs the batch's runs one after the other and
sends each row back as it finishes, and watches it:

- the child ends before a run's row came (``os._exit``, a segfault, the OOM killer):
  that run is an ``error`` row saying how the child ended, and a fresh child goes on
  with the runs after it;
- a run takes longer than its wall-clock limit (:func:`default_limit_s`, or the
  study's ``--run-time-limit``): the child is killed, the run is an ``error`` row
  saying so, a fresh child goes on;
- the child is its own process group, killed whole after the batch: whatever the
  controller forked ends with it (it cannot hold the study at exit);
- a stop request (the study process's ``stop_requested``) kills the child at once:
  the run in progress is not stored, and a rerun makes it.

Results are those of an unsupervised run (the child runs :func:`run_one`, the same
code). The child dies with its parent (``die_with_parent``); it takes its runs'
configurations and gains from the parent, so it never synthesises.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from heli_mj.errors import one_line
from heli_mj.processes import die_with_parent

#: s; how often the supervisor looks at its child
_POLL_S = 0.05
_warm = False  # this process has loaded the plain loop's stages (its forks inherit them)


def default_limit_s(duration: float) -> float:
    """The wall-clock limit (s) of one supervised run of ``duration`` simulated seconds:
    a minute, plus ten times the duration (a Python controller at 1 kHz runs at about
    real time on one loaded core at worst: generous, and still ends a hang)."""
    return 60.0 + 10.0 * float(duration)


def _context(start_method: str, preload: Sequence[str]) -> Any:
    """A worker of the pool (no threads, the run stack imported) forks its child; the
    study process (threads: progress bars, BLAS) starts it with ``start_method`` (the
    pool's forkserver, which imports ``preload``)."""
    import multiprocessing as mp

    if mp.parent_process() is not None and "fork" in mp.get_all_start_methods():
        return mp.get_context("fork")
    if start_method in mp.get_all_start_methods():
        ctx = mp.get_context(start_method)
        if start_method == "forkserver":
            ctx.set_forkserver_preload(list(preload))
        return ctx
    return mp.get_context("spawn")  # pragma: no cover - no forkserver


def _child(
    conn: Any,
    runs: Sequence[tuple[str, Mapping[str, Any], Any, str | None]],
    requirements: Sequence[Any],
    run: Callable[..., dict[str, Any]],
) -> None:
    """The child: each run with ``run`` (the study's ``run_one``), its row sent as it
    finishes."""
    with contextlib.suppress(OSError):
        # a group of its own: the supervisor ends it with all it forked, and Ctrl-C at
        # a terminal (the foreground group) never reaches it: stops come from the supervisor
        os.setpgid(0, 0)
    from heli_mj.loop.usercode import no_terminal

    no_terminal()
    die_with_parent()
    try:
        for rid, config, gains, log_dir in runs:
            conn.send(("start", rid))
            try:
                row = run(config, gains, log_dir, requirements)
            except BaseException as exc:  # noqa: BLE001 - sys.exit() of user code too
                row = {"status": "error", "error": one_line(exc)}
            conn.send(("row", rid, row))
        conn.close()
    finally:
        os._exit(0)  # not wait for threads the controller started, nor run its atexit


def _how_it_ended(code: int | None) -> str:
    if code is None:
        return "ended"
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


class _Child:
    def __init__(
        self,
        ctx: Any,
        runs: Sequence[Any],
        requirements: Sequence[Any],
        run: Callable[..., dict[str, Any]],
    ) -> None:
        self.recv, send = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(
            target=_child, args=(send, list(runs), requirements, run), daemon=False
        )
        self.proc.start()
        send.close()

    def end(self) -> None:
        """Kill the child and its process group (what the controller forked), reap it."""
        pid = self.proc.pid
        for kill in (lambda: os.killpg(pid, signal.SIGKILL), lambda: os.kill(pid, signal.SIGKILL)):
            with contextlib.suppress(OSError):
                kill()
        self.proc.join(5.0)
        with contextlib.suppress(OSError):
            self.recv.close()
        with contextlib.suppress(Exception):
            self.proc.close()


def supervised_rows(
    runs: Sequence[tuple[str, Mapping[str, Any], Any, str | None]],
    requirements: Sequence[Any],
    limit_s: Callable[[Mapping[str, Any]], float],
    stop: Callable[[], bool],
    *,
    run: Callable[..., dict[str, Any]],
    start_method: str = "forkserver",
    preload: Sequence[str] = (),
) -> list[tuple[str, dict[str, Any]]]:
    """``(run_id, row)`` of each of ``runs`` (``(run_id, config, gains, log_dir)``), in
    order, each made by ``run(config, gains, log_dir, requirements)`` (a module-level
    function) in a supervised child (module docstring); ``limit_s(config)`` is a run's
    wall-clock limit (s); ``start_method`` and ``preload`` those of the study's pool. A
    stop request returns the rows finished so far."""
    ctx = _context(start_method, preload)
    global _warm
    if ctx.get_start_method() == "fork" and not _warm:  # children inherit the loaded stages
        from heli_mj.loop import prepare

        prepare._warm_plain_stages()
        _warm = True
    out: list[tuple[str, dict[str, Any]]] = []
    left = list(runs)
    while left:
        child = _Child(ctx, left, requirements, run)
        started = time.monotonic()
        try:
            while left:
                rid, config = left[0][0], left[0][1]
                failure = None
                try:
                    ready = child.recv.poll(_POLL_S)
                    msg = child.recv.recv() if ready else None
                except (EOFError, OSError):
                    ready, msg = False, None
                    child.proc.join(1.0)
                    failure = (
                        f"the run's process {_how_it_ended(child.proc.exitcode)} "
                        "(the controller ended it: os._exit, a crash, out of memory?)"
                    )
                except Exception as exc:  # noqa: BLE001 - a garbled message: a forked writer?
                    failure = (
                        f"the run's process sent garbage ({type(exc).__name__}; did "
                        "the controller fork?)"
                    )
                if msg is not None and msg[0] == "start" and msg[1] == rid:
                    started = time.monotonic()
                    continue
                if msg is not None and msg[0] == "row" and msg[1] == rid:
                    out.append((rid, msg[2]))
                    left.pop(0)
                    started = time.monotonic()
                    continue
                if failure is None and stop():
                    return out
                if failure is None and not ready and not child.proc.is_alive():
                    if child.recv.poll(0):  # its last words came while we looked
                        continue
                    failure = (
                        f"the run's process {_how_it_ended(child.proc.exitcode)} "
                        "(the controller ended it: os._exit, a crash, out of memory?)"
                    )
                limit = limit_s(config)
                if failure is None and time.monotonic() - started > limit:
                    failure = (
                        f"no result within the run's wall-clock limit of {limit:g} s "
                        "(a hung controller?); the run was stopped"
                    )
                if failure is not None:
                    out.append((rid, {"status": "error", "error": failure}))
                    left.pop(0)
                    break  # a fresh child for the runs after it
        finally:
            child.end()
    return out
