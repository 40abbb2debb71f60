"""Running a study: the runs not yet stored, in batches on an executor, stored as they finish."""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from heli_mj.errors import one_line
from heli_mj.jobs.resources import check as check_resources
from heli_mj.jobs.resources import study_needs
from heli_mj.jobs.study.errors import StudyError, StudyFailure
from heli_mj.jobs.study.executors import (
    MACHINE_FAILURE,
    DaskExecutor,
    InProcessExecutor,
    default_jobs,
    gains_key,
    gains_key_of,
    make_executor,
)
from heli_mj.jobs.study.expansion import RunSpec, canonical_json
from heli_mj.jobs.study.store import Store, folder_lock
from heli_mj.jobs.study.study import Study

# Rough cost of one 20 s run on one core (s), used only to size batches.
_RUN_COST_S = {"analytic": 0.015, "mujoco": 1.0, "logged": 2.0}
_BATCH_TARGET_S = 0.5
#: s a stopped study waits for the batches in flight before it abandons them (a rerun
#: makes their runs) and stops its workers
STOP_GRACE_S = 5.0


# ---------------------------------------------------------------------------
# Running a study
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyResult:
    """What one call of :func:`run_study` did."""

    out: Path
    total: int  # runs in the study
    stored: int  # rows stored at the end
    resumed: int  # rows already stored at the start (skipped)
    ran: int  # runs finished and stored by this call
    status: dict[str, int]  # stored rows per status (ok, diverged, error)
    wall_s: float  # s, the whole call
    setup_s: float  # s, planning, gains and executor start-up until the first submission
    executor: str
    interrupted: bool
    machine_failures: int = 0  # runs that failed for lack of disk: not stored, redone on resume
    machine_error: str = ""  # the first of their errors

    @property
    def complete(self) -> bool:
        return self.stored == self.total

    @property
    def runs_per_s(self) -> float:
        """Runs finished by this call per second of wall time."""
        return self.ran / self.wall_s if self.wall_s > 0 else 0.0


def batch_size(study: Study, pending: int, workers: int, log_runs: bool = False) -> int:
    """Runs per task: about half a second of work, and >= 4 tasks per worker."""
    cost = _RUN_COST_S["logged" if log_runs else study.plant] * study.duration / 20.0
    return max(1, min(100, int(_BATCH_TARGET_S / cost), math.ceil(pending / (4 * workers))))


def run_identity(gains: Mapping[str, Any]) -> dict[str, Any]:
    """What decides the results besides the study file: gains content and code version."""
    import heli_mj
    from heli_mj_controllers.gains import MATRIX_KEYS, SCALAR_KEYS

    def digest(g: Any) -> str:
        data = {k: getattr(g, k).tolist() for k in MATRIX_KEYS}
        data.update({k: getattr(g, k) for k in SCALAR_KEYS})
        return hashlib.sha256(canonical_json(data).encode()).hexdigest()[:16]

    return {
        "gains": {k: digest(g) for k, g in sorted(gains.items())},
        "heli_mj": heli_mj.__version__,
    }


def resolve_study_gains(study: Study) -> dict[str, Any]:
    """Every (gain source, design) of the study resolved once (synthesis where needed)."""
    from heli_mj.jobs.experiment import resolve_gains

    return {gains_key(g, d): resolve_gains(g, d) for g in study.gains for d in study.designs}


def run_study(
    study: Study,
    out: str | Path,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    log_runs: bool = False,
    stop_requested: Callable[[], bool] | None = None,
    batch: int | None = None,
    worker_init: Callable[[], None] | None = None,
    run_time_limit_s: float | None = None,
) -> StudyResult:
    """Run every run of ``study`` not yet stored in ``out``; resumable and kill-safe.

    Args:
        study: The study (:func:`load_study` or :meth:`Study.from_dict`).
        out: The study folder (created if needed).
        jobs: Worker processes (default: all cores); 1 runs in this process.
        scheduler: Dask scheduler address ``tcp://HOST:PORT``, or ``"local"`` for a
            LocalCluster of ``jobs`` workers; None for the local process pool.
        progress: Called with ``(runs stored, runs in the study)`` as batches finish.
        log_runs: Also write the full per-run record (MCAP) to ``out/runs/<run_id>/``.
        stop_requested: Polled while running; True stops submitting, stores what
            finished and returns with ``interrupted = True``.
        batch: Runs per task (default: :func:`batch_size`).
        worker_init: Called once in each worker process of the pool (the CLI passes
            one that leaves SIGINT to the parent).
        run_time_limit_s: Wall-clock limit (s) of each run of a user controller (None:
            :func:`~heli_mj.jobs.study.supervisor.default_limit_s` of its duration); a
            run past it is stored as an ``error`` row.

    Raises:
        StudyError: ``out`` holds a different study, or is in use.
        TypeError: ``progress`` or ``stop_requested`` is given and is not callable
            (refused before anything is written).
        StudyFailure: a worker process died, the scheduler was lost, or the store could
            not be written; what was stored is kept (rerun to resume).
    """
    for arg, value in (("progress", progress), ("stop_requested", stop_requested)):
        if value is not None and not callable(value):
            raise TypeError(
                f"run_study: {arg} must be a callable or None, got {type(value).__name__} {value!r}"
            )
    t0 = time.perf_counter()
    out = Path(out)
    jobs = jobs or default_jobs()
    if jobs < 1:
        raise StudyError(f"--jobs must be >= 1, got {jobs}")
    if run_time_limit_s is not None and not (0 < run_time_limit_s < math.inf):
        raise StudyError(
            f"--run-time-limit must be a positive number of seconds, got {run_time_limit_s}"
        )
    stop = stop_requested or (lambda: False)
    # before the plan is built (it is held in memory); a remote scheduler's workers are
    # not this machine's memory
    check_resources(
        study_needs(
            study.n_runs,
            study.duration,
            float(study.base.get("dt_control") or 1e-3),
            1 if jobs == 1 or scheduler else jobs,
            log_runs,
        ),
        out,
    )
    specs = study.runs()
    gains = resolve_study_gains(study)  # once, in the parent; workers never synthesise
    with folder_lock(out), Store.open_for(out, study, run_identity(gains)) as store:
        done_ids = store.done_ids()
        resumed = len(done_ids & {s.run_id for s in specs})
        pending = [s for s in specs if s.run_id not in done_ids]
        by_id = {s.run_id: s for s in pending}
        ran = 0
        machine: list[str] = []  # errors of runs that failed for lack of disk
        interrupted = False
        executor_name = "none (all runs stored)"
        setup_s = time.perf_counter() - t0
        if pending and not stop():
            executor = make_executor(jobs, scheduler, worker_init, stop)
            workers = executor.workers
            executor_name = executor.name
            abort = True
            try:
                size = batch or batch_size(study, len(pending), workers, log_runs)
                log_dir = str(out / "runs") if log_runs else None
                tasks = tasks_of(
                    pending, gains, size, log_dir, study.requirements, run_time_limit_s
                )
                setup_s = time.perf_counter() - t0
                if progress is not None:
                    progress(resumed, len(specs))
                try:

                    def store_rows(rows: list[dict[str, Any]]) -> None:
                        nonlocal ran
                        machine.extend(r["error"] for r in rows if r.get(MACHINE_FAILURE))
                        full = [
                            full_row(by_id[r["run_id"]], r, study.plant)
                            for r in rows
                            if not r.get(MACHINE_FAILURE)
                        ]
                        ran += store.insert(full)
                        if progress is not None:
                            progress(resumed + ran, len(specs))

                    interrupted = drive(executor, tasks, 2 * workers + 1, stop, store_rows)
                except (StudyError, StudyFailure, KeyboardInterrupt):
                    raise
                except Exception as exc:  # a worker process died (segfault, out of memory)
                    raise StudyFailure(
                        f"{executor_failed(exc)}; {store.count()} of "
                        f"{len(specs)} runs stored in {out}; rerun to resume"
                    ) from None
                abort = interrupted  # what is still in flight was abandoned: stop it
            finally:
                executor.close(abort=abort)
        stored = store.count()
        status = store.status_counts()
    interrupted = interrupted or (stop() and stored < len(specs))
    return StudyResult(
        out,
        len(specs),
        stored,
        resumed,
        ran,
        status,
        time.perf_counter() - t0,
        setup_s,
        executor_name,
        interrupted,
        len(machine),
        machine[0] if machine else "",
    )


def executor_failed(exc: BaseException) -> str:
    """What a failure of the executor means, in words (the start of its one line)."""
    name = type(exc).__name__
    if name == "BrokenProcessPool":
        return "a worker process died (killed, out of memory or crashed) and took the pool with it"
    return f"the executor failed ({one_line(exc)})"


def tasks_of(
    specs: Sequence[RunSpec],
    gains: Mapping[str, Any],
    size: int,
    log_dir: str | None,
    requirements: Sequence[Any],
    run_time_limit_s: float | None = None,
) -> Iterator[dict[str, Any]]:
    """The worker tasks of ``specs`` in batches of ``size``, each with the gains its runs
    use (user controllers' runs need none), what a worker evaluates on every run and the
    wall-clock limit of a user controller's run (None: from its duration)."""
    for chunk in _chunks(specs, size):
        keys = {k for s in chunk if (k := gains_key_of(s.config)) is not None}
        yield {
            "runs": [(s.run_id, s.config) for s in chunk],
            "gains": {k: gains[k] for k in keys},
            "log_dir": log_dir,
            "requirements": requirements,
            "run_time_limit_s": run_time_limit_s,
        }


def _chunks(items: Sequence[RunSpec], size: int) -> Iterator[Sequence[RunSpec]]:
    for i in range(0, len(items), size):
        yield items[i : i + size]


def drive(
    ex: Any,
    tasks: Iterator[dict[str, Any]],
    window: int,
    stop: Callable[[], bool],
    on_result: Callable[[list[dict[str, Any]]], None],
) -> bool:
    """Keep ``window`` tasks in flight on the executor ``ex`` (of :func:`make_executor`),
    hand each result to ``on_result``; True if stopped.

    Once stopped, the tasks in flight get :data:`STOP_GRACE_S` to finish (their rows are
    stored); then they are abandoned (the caller stops the executor), and a task that
    failed meanwhile (a worker that the signal reached too) is one more abandoned one.
    """
    pending: set[Any] = set()
    stopped = False
    give_up_at = math.inf

    def fill() -> None:
        while len(pending) < window and not stop():
            task = next(tasks, None)
            if task is None:
                return
            fut = ex.submit(task)
            if isinstance(ex, InProcessExecutor):
                on_result(ex.result(fut))
            else:
                pending.add(fut)

    fill()
    while pending:
        for fut in ex.done(pending, 0.2):
            pending.discard(fut)
            if fut.cancelled():
                continue
            try:
                rows = ex.result(fut)
            except Exception:
                if not stop():
                    raise
                continue  # stopped: a worker that the signal ended is an abandoned task
            on_result(rows)
        if stop():
            if not stopped:
                give_up_at = time.monotonic() + STOP_GRACE_S
            if time.monotonic() > give_up_at:
                return True
            stopped = True
            for fut in list(pending):  # what has not started is dropped; the rest is stored
                if ex.cancel(fut) and (fut.cancelled() or isinstance(ex, DaskExecutor)):
                    pending.discard(fut)
        else:
            fill()
    return stopped or stop()


def full_row(spec: RunSpec, result: Mapping[str, Any], plant: str) -> dict[str, Any]:
    """The stored row of one run: its place in the study, its labels and values, the
    worker's ``result`` (status and metrics) and its configuration as JSON."""
    row: dict[str, Any] = {
        "ordinal": spec.ordinal,
        "run_id": spec.run_id,
        "sample": spec.sample,
        "draw": spec.draw,
        "plant": plant,
        "case": spec.case,
        "gains": spec.gains,
        "design": spec.design,
        "seed": spec.seed,
    }
    row.update(spec.values)
    row.update(result)
    row["config"] = json.dumps(spec.config, sort_keys=True)
    return row


# ---------------------------------------------------------------------------
# Programmatic studies (heli-mj bench)
# ---------------------------------------------------------------------------


def benchmark_study(
    plant: str = "analytic",
    runs: int = 1000,
    *,
    duration: float = 20.0,
    design: str = "integrated",
    gains: str = "corrected",
) -> Study:
    """A Monte Carlo study of exactly ``runs`` runs, for ``heli-mj bench``.

    Analytic: K_f and J_eps of the plant uniform in +-10 % of nominal; MuJoCo:
    every mismatch option that is off by default, uniform over a modest range.
    """
    vary: dict[str, Any] = {
        "params": {
            "K_f": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True},
            "J_eps": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True},
        },
    }
    if plant == "mujoco":
        vary["mismatch"] = {
            "motor_lag_s": {"dist": "uniform", "low": 0.0, "high": 0.02},
            "elev_friction": {"dist": "uniform", "low": 0.0, "high": 0.05},
            "pitch_damping": {"dist": "uniform", "low": 0.0, "high": 0.01},
        }
    return Study.from_dict(
        {
            "name": f"bench-{plant}-{runs}",
            "plant": plant,
            "designs": [design],
            "gains": [gains],
            "cases": ["case3"],
            "duration": duration,
            "seed": 0,
            "samples": runs,
            "vary": vary,
        }
    )


def bench_study(
    plant: str, runs: int, duration: float, out: str | Path, *, jobs: int | None = None
) -> dict[str, Any]:
    """Run :func:`benchmark_study` in a fresh folder ``out``; timings for ``heli-mj bench``.

    Returns:
        ``jobs``, ``runs``, ``wall_s`` (s, the whole call: planning, gains, worker
        start-up, runs, storage), ``setup_s`` (s, until the first submission),
        ``runs_per_s``, ``executor`` and ``status`` (rows per status).
    """
    jobs = jobs or default_jobs()
    res = run_study(benchmark_study(plant, runs, duration=duration), out, jobs=jobs)
    return {
        "jobs": jobs,
        "runs": res.ran,
        "wall_s": res.wall_s,
        "setup_s": res.setup_s,
        "runs_per_s": res.runs_per_s,
        "executor": res.executor,
        "status": res.status,
    }
