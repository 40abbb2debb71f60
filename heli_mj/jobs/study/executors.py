"""Where study runs execute: in this process, a local process pool, or Dask.

Workers run batches of runs (:func:`run_batch`) with the gains the parent resolved once
and return rows; only the parent writes the store. A user controller's runs go to a
supervised child of the worker (:mod:`heli_mj.jobs.study.supervisor`), so that its
crash, exit, hang or fork costs that run only. Pool workers must obey SIGTERM (the
CLI's ``worker_init`` leaves them SIGTERM and takes SIGINT only), so that the pool can
always stop them (and does, after a grace period, on a stop or a failure).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from heli_mj.errors import one_line
from heli_mj.jobs.study.columns import STORED_METRICS
from heli_mj.jobs.study.errors import StudyError, StudyFailure
from heli_mj.jobs.study.supervisor import default_limit_s, supervised_rows
from heli_mj.processes import available_cores, die_with_parent
from heli_mj.settings import RunConfig

# ---------------------------------------------------------------------------
# Workers
# ---------------------------------------------------------------------------


def run_one(
    config: Mapping[str, Any],
    gains: Any,
    log_dir: str | None = None,
    requirements: Sequence[Any] = (),
) -> dict[str, Any]:
    """One run of a study: ``{status, error, <metrics>, rho.<requirement>...}``; never
    raises for a bad run. ``requirements`` (parsed,
    :class:`heli_mj.records.requirements.Requirement`) are evaluated on the trajectory."""
    from heli_mj.jobs.experiment import run_experiment

    try:
        cfg = RunConfig.from_dict(dict(config))
        if log_dir is not None:
            from heli_mj.jobs.run import record_run

            # replace: a run that a kill left half written in its folder is redone whole
            result = record_run(
                cfg,
                Path(log_dir),
                video=False,
                mcap=True,
                overlay=False,
                plots=False,
                gains=gains,
                replace=True,
            )
            if result.experiment is None:  # record_run keeps the experiment of every run it made
                raise RuntimeError("the run recorded no experiment")
            exp = result.experiment
        else:
            exp = run_experiment(cfg, gains=gains)
        metrics = exp.metrics
        rho = {}
        if requirements:
            from heli_mj.records.requirements import evaluate, experiment_signals

            rho = evaluate(requirements, experiment_signals(exp))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a failed study
        row: dict[str, Any] = {"status": "error", "error": one_line(exc)}
        if machine_failure(exc):
            row[MACHINE_FAILURE] = True  # not the run's fault: never stored, redone on resume
        return row
    failed = exp.trajectory.meta.get("controller_failed")
    if failed:  # the controller ended the run itself (sys.exit() in step()): its failure
        return {"status": "error", "error": failed}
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


def run_batch(
    task: Mapping[str, Any], stop: Callable[[], bool] | None = None
) -> list[dict[str, Any]]:
    """Worker entry point: run ``task["runs"]`` (``[(run_id, config)]``) with the shipped gains.

    ``task["gains"]`` maps ``"<source>|<design>"`` to the resolved
    :class:`~heli_mj_controllers.gains.Gains`, so a worker never synthesises. A user
    controller's runs are supervised (:func:`~heli_mj.jobs.study.supervisor.supervised_rows`)
    with ``task["run_time_limit_s"]`` (None: from each run's duration); ``stop`` (the
    study process's flag, in-process only) ends them early, their rows not returned.
    """
    gains = task["gains"]
    log_root = task.get("log_dir")
    requirements = task.get("requirements", ())
    limit = task.get("run_time_limit_s")
    rows: dict[str, dict[str, Any]] = {}
    user = []
    for rid, config in task["runs"]:
        key = gains_key_of(config)
        g = None if key is None else gains[key]  # a user controller takes no design gains
        log_dir = str(Path(log_root) / rid) if log_root else None
        if config.get("controller"):
            user.append((rid, config, g, log_dir))
            continue
        rows[rid] = run_one(config, g, log_dir, requirements)
        rows[rid]["finished_at"] = time.time()
    if user:

        def limit_s(config: Mapping[str, Any]) -> float:
            return float(limit) if limit else default_limit_s(config.get("duration") or 20.0)

        for rid, row in supervised_rows(
            user,
            requirements,
            limit_s,
            stop or (lambda: False),
            run=run_one,
            start_method=START_METHOD,
            preload=_PRELOAD,
        ):
            row["finished_at"] = time.time()
            rows[rid] = row
    out = []
    for rid, _ in task["runs"]:
        if rid in rows:
            row = rows[rid]
            row["run_id"] = rid
            out.append(row)
    return out


def gains_key(source: str, design: str) -> str:
    """The key of the gains of ``design`` from ``source`` in a task's table of gains."""
    return f"{source}|{design}"


def gains_key_of(config: Mapping[str, Any]) -> str | None:
    """The key of a run's gains in a task, None for a user controller's run."""
    if config.get("controller"):
        return None
    return gains_key(config["gains"], config["design"])


def _pool_init(worker_init: Callable[[], None] | None) -> None:
    die_with_parent()
    if worker_init is not None:
        worker_init()


# ---------------------------------------------------------------------------
# Executors
# ---------------------------------------------------------------------------


class InProcessExecutor:
    """Runs each batch in this process when it is submitted (``jobs=1``)."""

    name = "in-process"
    workers = 1

    def __init__(self, stop: Callable[[], bool] | None = None) -> None:
        self.stop = stop

    def submit(self, task: Mapping[str, Any]) -> Any:
        return run_batch(task, self.stop)  # done at once: the "future" is the result

    def done(self, pending: set[Any], timeout: float) -> set[Any]:
        return set(pending)

    def result(self, fut: Any) -> list[dict[str, Any]]:
        return fut

    def cancel(self, fut: Any) -> bool:
        return True

    def close(self, abort: bool = False) -> None:
        pass


START_METHOD = "forkserver"  # of the process pool; "spawn" where there is no forkserver
_PRELOAD = (
    "heli_mj.jobs.study.forkserver_guard",
    "heli_mj.jobs.study",
    "heli_mj.jobs.experiment",
    "heli_mj.loop.simulate",
)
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
        self.ex = cf.ProcessPoolExecutor(
            max_workers=jobs, mp_context=ctx, initializer=_pool_init, initargs=(worker_init,)
        )

    def submit(self, task: Mapping[str, Any]) -> Any:
        return self.ex.submit(run_batch, task)

    def done(self, pending: set[Any], timeout: float) -> set[Any]:
        done, _ = self._cf.wait(pending, timeout=timeout, return_when=self._cf.FIRST_COMPLETED)
        return done

    def result(self, fut: Any) -> list[dict[str, Any]]:
        return fut.result()

    def cancel(self, fut: Any) -> bool:
        return fut.cancel()

    def close(self, abort: bool = False) -> None:
        if abort:  # SIGTERM (which workers obey), then SIGKILL for any still there
            # Python 3.11's pool sets an exception on every pending work item once a
            # worker is gone, a cancelled one too, and its thread dies of that
            # (InvalidStateError, a traceback). A done item cannot simply be dropped: the
            # pool's thread may still look its id up (KeyError, a traceback, seen in CI).
            # So each done item gets a fresh future that nobody waits on.
            from concurrent.futures import Future

            items = getattr(self.ex, "_pending_work_items", None) or {}
            for item in list(items.values()):
                if item.future.done():
                    item.future = Future()
            procs = list((getattr(self.ex, "_processes", None) or {}).values())
            for p in procs:
                with contextlib.suppress(Exception):
                    p.terminate()
            end = time.monotonic() + 2.0
            for p in procs:
                with contextlib.suppress(Exception):
                    p.join(max(0.0, end - time.monotonic()))
                    if p.is_alive():
                        p.kill()
                        p.join(2.0)
        # an abort cancels nothing more (that would race the broken pool's own clean-up)
        self.ex.shutdown(wait=not abort, cancel_futures=not abort)
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: s a study waits for a Dask scheduler without workers to get one
DASK_WORKER_WAIT_S = 30.0
#: s a study goes on without a connection to its Dask scheduler before it fails
DASK_LOST_S = 30.0


class DaskExecutor:
    """Runs batches on the workers of a Dask scheduler (``--scheduler``)."""

    def __init__(
        self, scheduler: str, jobs: int, worker_init: Callable[[], None] | None = None
    ) -> None:
        try:
            import distributed
        except ImportError:
            raise StudyError("--scheduler needs Dask: pip install 'heli-mj[dask]'") from None
        import logging

        self.cluster = None
        if scheduler == "local":
            self.cluster = distributed.LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.client = distributed.Client(self.cluster)
            if worker_init is not None:
                # the local workers are in this terminal's process group: Ctrl-C reached
                # them too, and each printed its KeyboardInterrupt traceback
                with contextlib.suppress(Exception):
                    self.client.run(worker_init)
            self.workers = jobs
            self.name = f"Dask LocalCluster ({jobs} workers)"
        else:
            try:
                self.client = distributed.Client(scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError) as exc:
                raise StudyError(
                    f"--scheduler {scheduler}: cannot connect ({one_line(exc)})"
                ) from None
            n = len(self.client.scheduler_info().get("workers", {}))
            if n == 0:
                try:
                    self.client.wait_for_workers(1, timeout=DASK_WORKER_WAIT_S)
                except (TimeoutError, OSError) as exc:
                    self.close()
                    raise StudyFailure(
                        f"--scheduler {scheduler}: no worker joined the "
                        f"scheduler within {DASK_WORKER_WAIT_S:g} s; start "
                        "workers (dask worker ADDRESS) and rerun"
                    ) from exc
                n = len(self.client.scheduler_info().get("workers", {}))
            self.workers = max(n, 1)
            self.name = f"Dask at {scheduler} ({n} workers)"
        self._n = 0

    def submit(self, task: Mapping[str, Any]) -> Any:
        self._n += 1
        return self.client.submit(
            run_batch,
            task,
            pure=False,
            key=f"heli-mj-batch-{self._n}-{os.getpid()}-{time.monotonic_ns()}",
        )

    def done(self, pending: set[Any], timeout: float) -> set[Any]:
        end = time.monotonic() + timeout
        while True:
            done = {f for f in pending if f.done()}
            if done or time.monotonic() >= end:
                self._check_connected()
                return done
            time.sleep(0.01)

    def _check_connected(self) -> None:
        """Raise :class:`StudyFailure` once the scheduler has been out of reach for
        :data:`DASK_LOST_S` (a lost scheduler's futures never finish)."""
        if getattr(self.client, "status", "running") == "running":
            self._lost_since = None
            return
        lost_since = getattr(self, "_lost_since", None)
        if lost_since is None:
            self._lost_since = time.monotonic()
        elif time.monotonic() - lost_since > DASK_LOST_S:
            raise StudyFailure(
                f"lost the Dask scheduler (client {self.client.status} for {DASK_LOST_S:g} s)"
            )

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
    """All cores this process may use (:func:`heli_mj.processes.available_cores`)."""
    return available_cores()


def make_executor(
    jobs: int,
    scheduler: str | None,
    worker_init: Callable[[], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> Any:
    """The executor of a study or a search: Dask when ``scheduler`` is given, else in
    process for ``jobs == 1``, else a pool of ``jobs`` processes; ``stop`` polled between
    runs in process, ``worker_init`` run in each worker."""
    if scheduler:
        return DaskExecutor(scheduler, jobs, worker_init)
    if jobs == 1:
        return InProcessExecutor(stop)
    return _Pool(jobs, worker_init)


def submit_call(executor: Any, fn: Callable[[Any], Any], arg: Any) -> Any:
    """``fn(arg)`` on ``executor`` (``fn`` a module-level function, ``arg`` picklable): a
    future its ``done``/``result``/``cancel`` take; in process, the result itself. For
    work that is not a study batch but shares its workers (``heli-mj identify``)."""
    if isinstance(executor, InProcessExecutor):
        return fn(arg)
    if isinstance(executor, _Pool):
        return executor.ex.submit(fn, arg)
    return executor.client.submit(fn, arg, pure=False)
