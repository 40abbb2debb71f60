"""Where study runs execute: in this process, a local process pool, or Dask.

Workers run batches of runs (:func:`run_batch`) with the gains the parent resolved once
and return rows; only the parent writes the store.
"""
from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from heli_mj.jobs.study.spec import STORED_METRICS, StudyError
from heli_mj.settings import RunConfig

# ---------------------------------------------------------------------------
# Workers
# ---------------------------------------------------------------------------


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "(no message)"
    text = f"{type(exc).__name__}: {text}"
    return text if len(text) <= 300 else text[:297] + "..."


def run_one(config: Mapping[str, Any], gains: Any, log_dir: str | None = None,
            requirements: Sequence[Any] = ()) -> dict[str, Any]:
    """One run of a study: ``{status, error, <metrics>, rho.<requirement>...}``; never
    raises for a bad run. ``requirements`` (parsed,
    :class:`heli_mj.records.requirements.Requirement`) are evaluated on the trajectory."""
    from heli_mj.jobs.experiment import run_experiment

    try:
        cfg = RunConfig.from_dict(dict(config))
        if log_dir is not None:
            from heli_mj.jobs.run import record_run

            # replace: a run that a kill left half written in its folder is redone whole
            result = record_run(cfg, Path(log_dir), video=False, mcap=True, overlay=False,
                                plots=False, gains=gains, replace=True)
            exp = result.experiment
        else:
            exp = run_experiment(cfg, gains=gains)
        metrics = exp.metrics
        rho = {}
        if requirements:
            from heli_mj.records.requirements import evaluate, experiment_signals

            rho = evaluate(requirements, experiment_signals(exp))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a failed study
        row: dict[str, Any] = {"status": "error", "error": _one_line(exc)}
        if machine_failure(exc):
            row[MACHINE_FAILURE] = True  # not the run's fault: never stored, redone on resume
        return row
    out = {k: metrics.get(k) for k in STORED_METRICS}
    out.update((f"rho.{name}", float(v)) for name, v in rho.items())
    out["status"] = "diverged" if metrics.get("diverged") else "ok"
    out["error"] = None
    return out


#: The key of a row that failed for lack of disk (not stored: a resume redoes it).
MACHINE_FAILURE = "machine_failure"


def machine_failure(exc: BaseException) -> bool:
    """True for a run that failed for lack of disk (the disk full, or refused as too big
    for what was left of it), not for anything in the run itself."""
    import errno

    from heli_mj.jobs.resources import ResourceError

    if isinstance(exc, ResourceError):
        return True
    return isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)


def run_batch(task: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Worker entry point: run ``task["runs"]`` (``[(run_id, config)]``) with the shipped gains.

    ``task["gains"]`` maps ``"<source>|<design>"`` to the resolved
    :class:`~heli_mj_controllers.gains.Gains`, so a worker never synthesises.
    """
    gains = task["gains"]
    log_root = task.get("log_dir")
    requirements = task.get("requirements", ())
    out = []
    for rid, config in task["runs"]:
        key = gains_key_of(config)
        g = None if key is None else gains[key]  # a user controller takes no design gains
        log_dir = str(Path(log_root) / rid) if log_root else None
        row = run_one(config, g, log_dir, requirements)
        row["run_id"] = rid
        row["finished_at"] = time.time()
        out.append(row)
    return out


def _gains_key(source: str, design: str) -> str:
    return f"{source}|{design}"


def gains_key_of(config: Mapping[str, Any]) -> str | None:
    """The key of a run's gains in a task, None for a user controller's run."""
    if config.get("controller"):
        return None
    return _gains_key(config["gains"], config["design"])


def _pool_init(worker_init: Callable[[], None] | None) -> None:
    die_with_parent()
    if worker_init is not None:
        worker_init()


def die_with_parent() -> None:
    """End this process when its parent dies, whatever kills it (``kill -9`` too).

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, then a check that the parent had not
    already gone before the call (an orphan is re-parented to init, pid 1). A pool
    worker's parent is the forkserver, which does the same with the study process
    (:mod:`heli_mj.jobs.study.forkserver_guard`), so a killed study takes both down.
    Elsewhere this does nothing (the pool's own broken-pipe detection remains).
    """
    import ctypes
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - no prctl: best effort only
        return
    if os.getppid() == 1:
        os._exit(1)



# ---------------------------------------------------------------------------
# Executors
# ---------------------------------------------------------------------------


class _InProcess:
    name = "in-process"
    workers = 1

    def submit(self, task: Mapping[str, Any]) -> Any:
        return run_batch(task)  # done at once: the "future" is the result

    def done(self, pending: set[Any], timeout: float) -> set[Any]:
        return set(pending)

    def result(self, fut: Any) -> list[dict[str, Any]]:
        return fut

    def cancel(self, fut: Any) -> bool:
        return True

    def close(self, abort: bool = False) -> None:
        pass


START_METHOD = "forkserver"  # of the process pool; "spawn" where there is no forkserver
_PRELOAD = ("heli_mj.jobs.study.forkserver_guard", "heli_mj.jobs.study",
            "heli_mj.jobs.experiment", "heli_mj.loop.simulate")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


class _Pool:
    def __init__(self, jobs: int, worker_init: Callable[[], None] | None = None) -> None:
        import concurrent.futures as cf
        import multiprocessing as mp

        self._cf = cf
        self.workers = jobs
        self.name = f"process pool ({jobs} workers)"
        # One BLAS thread per worker: jobs processes, not jobs x cores threads. Workers
        # never fork this process (its BLAS threads, numba and MuJoCo state; a plain fork
        # measured 2x slower): they fork from a clean forkserver that has imported the run
        # stack once, else they are spawned. (Either way a script needs its main guard.)
        self._saved = {k: os.environ.get(k) for k in _THREAD_VARS}
        for k in _THREAD_VARS:
            os.environ.setdefault(k, "1")
        method = START_METHOD if START_METHOD in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(method)
        if method == "forkserver":
            ctx.set_forkserver_preload(list(_PRELOAD))
        self.ex = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                                         initializer=_pool_init,
                                         initargs=(worker_init,))

    def submit(self, task: Mapping[str, Any]) -> Any:
        return self.ex.submit(run_batch, task)

    def done(self, pending: set[Any], timeout: float) -> set[Any]:
        done, _ = self._cf.wait(pending, timeout=timeout,
                                return_when=self._cf.FIRST_COMPLETED)
        return done

    def result(self, fut: Any) -> list[dict[str, Any]]:
        return fut.result()

    def cancel(self, fut: Any) -> bool:
        return fut.cancel()

    def close(self, abort: bool = False) -> None:
        if abort:
            for p in list(getattr(self.ex, "_processes", {}).values()):
                with contextlib.suppress(Exception):
                    p.terminate()
        self.ex.shutdown(wait=not abort, cancel_futures=True)
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Dask:
    def __init__(self, scheduler: str, jobs: int) -> None:
        try:
            import distributed
        except ImportError:
            raise StudyError("--scheduler needs Dask: pip install 'heli-mj[dask]'") from None
        import logging

        self.cluster = None
        if scheduler == "local":
            self.cluster = distributed.LocalCluster(
                n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR)
            self.client = distributed.Client(self.cluster)
            self.workers = jobs
            self.name = f"Dask LocalCluster ({jobs} workers)"
        else:
            try:
                self.client = distributed.Client(scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError) as exc:
                raise StudyError(f"--scheduler {scheduler}: cannot connect ({_one_line(exc)})"
                                 ) from None
            n = len(self.client.scheduler_info().get("workers", {}))
            self.workers = max(n, 1)
            self.name = f"Dask at {scheduler} ({n} workers)"
        self._n = 0

    def submit(self, task: Mapping[str, Any]) -> Any:
        self._n += 1
        return self.client.submit(run_batch, task, pure=False, key=f"heli-mj-batch-{self._n}-"
                                  f"{os.getpid()}-{time.monotonic_ns()}")

    def done(self, pending: set[Any], timeout: float) -> set[Any]:
        end = time.monotonic() + timeout
        while True:
            done = {f for f in pending if f.done()}
            if done or time.monotonic() >= end:
                return done
            time.sleep(0.01)

    def result(self, fut: Any) -> list[dict[str, Any]]:
        return fut.result()

    def cancel(self, fut: Any) -> bool:
        fut.cancel()
        return True

    def close(self, abort: bool = False) -> None:
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def default_jobs() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _make_executor(jobs: int, scheduler: str | None,
                   worker_init: Callable[[], None] | None = None) -> Any:
    if scheduler:
        return _Dask(scheduler, jobs)
    if jobs == 1:
        return _InProcess()
    return _Pool(jobs, worker_init)


def submit_call(executor: Any, fn: Callable[[Any], Any], arg: Any) -> Any:
    """``fn(arg)`` on ``executor`` (``fn`` a module-level function, ``arg`` picklable): a
    future its ``done``/``result``/``cancel`` take; in process, the result itself. For
    work that is not a study batch but shares its workers (``heli-mj identify``)."""
    if isinstance(executor, _InProcess):
        return fn(arg)
    if isinstance(executor, _Pool):
        return executor.ex.submit(fn, arg)
    return executor.client.submit(fn, arg, pure=False)
