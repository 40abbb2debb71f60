"""Running a search's candidates: the study's executors and a resumable store.

A search (falsification, boundary, sensitivity) proposes runs in rounds; the
:class:`Evaluator` answers each round from ``DIR/study.sqlite`` where a run is already
stored and runs the rest on the study's executors (this process, a process pool or
Dask), one transaction per finished batch, exactly as :func:`heli_mj.jobs.study.run_study`
does. Rows are then read back from the store, so a search resumed after ``kill -9``
sees exactly the values of the first attempt: searches are deterministic functions of
their seed and of those values, so they ask the same candidates again, find them
stored and run only what is missing. Nothing is lost but the batches in flight, and
nothing is stored twice (``run_id`` is the primary key).

The store is a *search* store (``kind = "search"``): it holds the runs that searches
over one study file chose, with an ``origin`` column naming the search that first ran
each; a study folder and a search folder never mix. Several searches (two
requirements, falsify and boundary) may share one folder and reuse each other's runs.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from heli_mj.jobs.study.errors import StudyError, StudyFailure
from heli_mj.jobs.study.executors import default_jobs, make_executor
from heli_mj.jobs.study.expansion import RunSpec
from heli_mj.jobs.study.runner import (
    batch_size,
    drive,
    executor_failed,
    full_row,
    resolve_study_gains,
    run_identity,
    tasks_of,
)
from heli_mj.jobs.study.store import Store, folder_lock, rho_column
from heli_mj.jobs.study.study import Study

ORIGIN = ("origin", "TEXT")


class Interrupted(Exception):
    """A stop request ended the search between rounds (what finished is stored)."""


class Evaluator:
    """Runs and stores a search's candidates; a context manager over one folder.

    Args:
        study: The study whose file the search runs.
        out: The search folder (created if needed).
        jobs: Worker processes (default: all cores); 1 runs in this process.
        scheduler: Dask ``tcp://HOST:PORT`` or ``"local"``; None: the process pool.
        progress: Called with ``(runs done, runs planned)`` as batches finish.
        stop_requested: Polled between batches; True ends the search (:class:`Interrupted`).
        worker_init: Called once in each pool worker (the CLI's signal set-up).
        planned: Runs the search expects to make (for ``progress``).
    """

    def __init__(
        self,
        study: Study,
        out: str | Path,
        *,
        jobs: int | None = None,
        scheduler: str | None = None,
        progress: Callable[[int, int], None] | None = None,
        stop_requested: Callable[[], bool] | None = None,
        worker_init: Callable[[], None] | None = None,
        planned: int = 0,
    ) -> None:
        self.study = study
        self.out = Path(out)
        self.jobs = jobs or default_jobs()
        if self.jobs < 1:
            raise StudyError(f"--jobs must be >= 1, got {self.jobs}")
        self.scheduler = scheduler
        self.progress = progress
        self.stop = stop_requested or (lambda: False)
        self.worker_init = worker_init
        self.planned = planned
        self.ran = 0  # runs made by this call
        self.reused = 0  # runs found stored
        self.executor_name = "none (every run stored)"
        self._executor: Any = None
        self._stack = contextlib.ExitStack()
        self.t0 = time.perf_counter()

    def __enter__(self) -> Evaluator:
        self.gains = resolve_study_gains(self.study)
        try:
            self._stack.enter_context(folder_lock(self.out, "search"))
            self.store = self._stack.enter_context(
                Store.open_for(
                    self.out, self.study, run_identity(self.gains), kind="search", extra=[ORIGIN]
                )
            )
        except BaseException:
            self._stack.close()
            raise
        missing = [
            r.name for r in self.study.requirements if rho_column(r.name) not in self.store.columns
        ]
        if missing:  # pragma: no cover - the hash covers the requirements
            self._stack.close()
            raise StudyError(f"{self.out}: the store has no column for {missing[0]}")
        return self

    def __exit__(self, exc_type: Any, *exc: object) -> None:
        try:
            if self._executor is not None:
                self._executor.close(abort=exc_type is not None)
        finally:
            self._stack.close()

    @property
    def done(self) -> int:
        return self.ran + self.reused

    def _report(self) -> None:
        if self.progress is not None:
            self.progress(self.done, max(self.planned, self.done))

    def evaluate(self, specs: Sequence[RunSpec], origins: Sequence[str]) -> list[dict[str, Any]]:
        """The stored row of each of ``specs`` (run first where not stored), in order.

        Raises:
            Interrupted: a stop request left some of them unrun.
            StudyError: the executor failed (a worker died).
        """
        ids = [s.run_id for s in specs]
        unique = dict(zip(ids, zip(specs, origins, strict=True), strict=False))
        stored = self.store.get(list(unique))
        pending = [(s, o) for rid, (s, o) in unique.items() if rid not in stored]
        self.reused += len(unique) - len(pending)
        self._report()
        if pending and not self.stop():
            self._run(pending)
        rows = self.store.get(list(unique))
        if len(rows) < len(unique):
            raise Interrupted(f"{len(unique) - len(rows)} of this round's runs not made")
        return [rows[rid] for rid in ids]

    def _run(self, pending: Sequence[tuple[RunSpec, str]]) -> None:
        if self._executor is None:
            self._executor = make_executor(self.jobs, self.scheduler, self.worker_init, self.stop)
            self.executor_name = self._executor.name
        ex = self._executor
        by_id = {s.run_id: (s, o) for s, o in pending}
        size = batch_size(self.study, len(pending), ex.workers)
        tasks = tasks_of([s for s, _ in pending], self.gains, size, None, self.study.requirements)

        def store_rows(rows: list[dict[str, Any]]) -> None:
            full = []
            for r in rows:
                spec, origin = by_id[r["run_id"]]
                row = full_row(spec, r, self.study.plant)
                row["origin"] = origin
                full.append(row)
            self.ran += self.store.insert(full)
            self._report()

        try:
            drive(ex, tasks, 2 * ex.workers + 1, self.stop, store_rows)
        except (StudyError, StudyFailure, KeyboardInterrupt):
            raise
        except Exception as exc:  # a worker process died (segfault, out of memory)
            raise StudyFailure(
                f"{executor_failed(exc)}; {self.store.count()} runs stored in "
                f"{self.out}; rerun to resume"
            ) from None

    @property
    def wall_s(self) -> float:
        return time.perf_counter() - self.t0

    def tally(self) -> dict[str, Any]:
        """What a search's result (:class:`heli_mj.jobs.falsify.result.SearchResult`)
        says of its runs, read now: ``ran``, ``reused``, ``wall_s`` and ``executor``."""
        return {
            "ran": self.ran,
            "reused": self.reused,
            "wall_s": self.wall_s,
            "executor": self.executor_name,
        }


def rho_of(row: dict[str, Any], requirement: str) -> float:
    """The robustness of ``requirement`` in a stored row (NaN: none)."""
    v = row.get(rho_column(requirement))
    return math.nan if v is None else float(v)


def ask_tell(
    ev: Evaluator,
    searches: Sequence[Any],
    arms: Sequence[Any],
    space: Any,
    origin: Callable[[Any], str],
    score: Callable[[int, Any, list[dict[str, Any]]], list[float]],
) -> None:
    """Rounds of the searches until none asks: every search asks (one search per arm),
    the evaluator answers all their candidates at once, and each search is told
    ``score(k, batch, rows)``. :class:`Interrupted` ends it between rounds."""
    while True:
        asked = [(k, batch) for k, s in enumerate(searches) if (batch := s.ask()) is not None]
        if not asked:
            return
        specs, origins = [], []
        for k, batch in asked:
            for j, u in enumerate(batch):
                specs.append(space.spec(arms[k], u, searches[k].spent + j))
                origins.append(origin(arms[k]))
        rows = iter(ev.evaluate(specs, origins))
        for k, batch in asked:
            searches[k].tell(score(k, batch, [next(rows) for _ in batch]))
