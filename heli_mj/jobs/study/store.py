"""The study store: ``DIR/study.sqlite`` (one row per run), kill-safe and resumable."""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import sqlite3
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from heli_mj.jobs.study.columns import BOOL_METRICS, STATUSES, STORED_METRICS, TEXT_METRICS
from heli_mj.jobs.study.errors import StudyError, StudyFailure
from heli_mj.jobs.study.expansion import SCHEMA, canonical_json
from heli_mj.jobs.study.study import Study
from heli_mj.records.files import atomic_write

DB_NAME = "study.sqlite"
PARQUET_NAME = "results.parquet"
#: s a study waits for a lock that another process holds on its store: at the start
#: (then it is refused: the store is in use), and while it stores rows (then it fails)
OPEN_TIMEOUT_S = 2.0
WRITE_TIMEOUT_S = 30.0


def _locked(exc: BaseException) -> bool:
    return isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc)


def _in_use(path: Path, exc: BaseException) -> StudyError:
    return StudyError(
        f"{path}: locked by another process ({exc}; waited "
        f"{OPEN_TIMEOUT_S:g} s); close what holds it and rerun"
    )


# ---------------------------------------------------------------------------
# Storage
# ---------------------------------------------------------------------------


def _q(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def rho_column(requirement: str) -> str:
    """The column holding the robustness of ``requirement`` (``rho.<name>``)."""
    return f"rho.{requirement}"


def row_columns(
    variables: Sequence[str],
    requirements: Sequence[str] = (),
    extra: Sequence[tuple[str, str]] = (),
) -> list[tuple[str, str]]:
    """The ``runs`` table: (column, SQLite type), in order; ``extra`` columns (a search's
    ``origin``) come after the robustness of each requirement."""
    cols = [
        ("ordinal", "INTEGER"),
        ("run_id", "TEXT PRIMARY KEY"),
        ("sample", "INTEGER"),
        ("draw", "INTEGER"),
        ("plant", "TEXT"),
        ("case", "TEXT"),
        ("gains", "TEXT"),
        ("design", "TEXT"),
        ("seed", "INTEGER"),
    ]
    cols += [(v, "REAL") for v in variables]
    cols += [("status", "TEXT"), ("error", "TEXT")]
    for k in STORED_METRICS:
        cols.append(
            (k, "TEXT" if k in TEXT_METRICS else "INTEGER" if k in BOOL_METRICS else "REAL")
        )
    cols += [(rho_column(r), "REAL") for r in requirements]
    cols += list(extra)
    cols += [("config", "TEXT"), ("finished_at", "REAL")]
    return cols


def _check_is_a_store(path: Path) -> None:
    """Refuse a file that is not a heli-mj store before anything writes to it (opening it
    read-only: switching a foreign database to WAL would already change it)."""
    if not path.is_file():
        raise StudyError(f"{path}: not a heli-mj study store (not a regular file)")
    try:
        with contextlib.closing(
            sqlite3.connect(f"{path.absolute().as_uri()}?mode=ro", uri=True, timeout=OPEN_TIMEOUT_S)
        ) as ro:
            tables = {
                r[0] for r in ro.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
            }
            keys = (
                {r[0] for r in ro.execute("SELECT key FROM study")} if "study" in tables else set()
            )
    except sqlite3.DatabaseError as exc:
        if _locked(exc):
            raise _in_use(path, exc) from None
        raise StudyError(f"{path}: not a heli-mj study store ({exc})") from None
    if tables and not ({"study", "runs"} <= tables and "semantic_hash" in keys):
        raise StudyError(
            f"{path}: not a heli-mj study store (its tables: "
            f"{', '.join(sorted(tables))}); use a new --out"
        )


class Store:
    """``DIR/study.sqlite``: the ``study`` table (key/value) and one ``runs`` row per run.

    Only the parent process writes. WAL journal, one transaction per finished
    batch, ``INSERT OR IGNORE`` on the ``run_id`` primary key: a kill loses at
    most the batches in flight and never stores a run twice.
    """

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path = path
        self.conn = conn
        self.columns = [r[1] for r in conn.execute("PRAGMA table_info(runs)")]
        self._insert = (
            f"INSERT OR IGNORE INTO runs ({', '.join(map(_q, self.columns))}) "
            f"VALUES ({', '.join('?' * len(self.columns))})"
        )

    @staticmethod
    def _connect(path: Path) -> sqlite3.Connection:
        if path.exists():
            _check_is_a_store(path)
        try:
            conn = sqlite3.connect(path, timeout=OPEN_TIMEOUT_S, isolation_level=None)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
        except sqlite3.DatabaseError as exc:
            if _locked(exc):
                raise _in_use(path, exc) from None
            raise StudyError(f"{path}: not a heli-mj study store ({exc})") from None
        return conn

    @classmethod
    def open_for(
        cls,
        out: Path,
        study: Study,
        identity: Mapping[str, Any] | None = None,
        kind: str = "study",
        extra: Sequence[tuple[str, str]] = (),
    ) -> Store:
        """Create the store of ``study`` in ``out``, or reopen it if the hash matches.

        ``identity`` holds what else decides the results besides the study file: the
        content of the resolved gains and the heli-mj version (:func:`run_identity`);
        it enters the hash, so new gains or new code never mix with stored rows.
        ``kind`` is ``"study"`` (every run of the study file) or ``"search"`` (the runs
        a falsification, boundary or sensitivity search chose over the same file; it
        enters the hash, so the two never share a folder), ``extra`` the search's own
        columns.

        Raises:
            StudyError: ``out`` holds the results of a different study.
        """
        path = Path(out) / DB_NAME
        conn = cls._connect(path)
        h = study.semantic_hash()
        if identity:
            h = hashlib.sha256(f"{h}/{canonical_json(dict(identity))}".encode()).hexdigest()
        if kind != "study":
            h = hashlib.sha256(f"{h}/{kind}".encode()).hexdigest()
        try:
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            conn.close()
            if _locked(exc):
                raise _in_use(path, exc) from None
            raise StudyFailure(f"{path}: cannot open the store ({exc})") from None
        try:
            conn.execute("CREATE TABLE IF NOT EXISTS study (key TEXT PRIMARY KEY, value TEXT)")
            stored = dict(conn.execute("SELECT key, value FROM study"))
            if stored and stored.get("semantic_hash") != h:
                held = stored.get("kind", "study")
                what = (
                    ("a search (falsify, boundary, sensitivity)" if held == "search" else "a study")
                    if held != kind
                    else f"a different {kind}"
                )
                raise StudyError(
                    f"{out}: holds results of {what} (the study file, the gains or "
                    "the heli-mj version changed in what affects results); use a new --out or "
                    "restore them"
                    + (f" (stored copy: {Path(out) / 'study.toml'})" if stored.get("text") else "")
                )
            if not stored:
                cols = ", ".join(
                    f"{_q(c)} {t}"
                    for c, t in row_columns(
                        [v.name for v in study.variables],
                        [r.name for r in study.requirements],
                        extra,
                    )
                )
                conn.execute(f"CREATE TABLE runs ({cols})")
                conn.execute(
                    "INSERT INTO study VALUES ('semantic_hash', ?), ('semantic', ?), "
                    "('schema', ?), ('created', ?), ('kind', ?)",
                    (h, canonical_json(study.semantic()), str(SCHEMA), str(time.time()), kind),
                )
            # Not part of the hash: refreshed on every (re)start.
            conn.executemany(
                "INSERT OR REPLACE INTO study VALUES (?, ?)",
                [
                    ("text", study.text),
                    ("info", json.dumps(study.info())),
                    ("source", study.source),
                ],
            )
            conn.execute("COMMIT")
        except BaseException as exc:
            with contextlib.suppress(sqlite3.Error):
                conn.execute("ROLLBACK")
            conn.close()
            if isinstance(exc, sqlite3.OperationalError):
                if _locked(exc):
                    raise _in_use(path, exc) from None
                raise StudyFailure(f"{path}: cannot write the store ({exc})") from None
            raise
        conn.execute(f"PRAGMA busy_timeout = {int(WRITE_TIMEOUT_S * 1000)}")
        if study.text:
            atomic_write(Path(out) / "study.toml", study.text)
        return cls(path, conn)

    @classmethod
    def open_existing(cls, out: Path) -> Store:
        """Reopen the store in ``out`` for reading (``--report``).

        Raises:
            StudyError: ``out`` holds no study results.
        """
        path = Path(out) / DB_NAME
        if not path.is_file():
            raise StudyError(
                f"{out}: no study results here (no {DB_NAME}); run "
                "'heli-mj study FILE.toml --out DIR' first"
            )
        conn = cls._connect(path)
        try:
            conn.execute("SELECT value FROM study WHERE key = 'info'").fetchone()
            conn.execute("SELECT 1 FROM runs LIMIT 1")
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise StudyError(f"{path}: not a heli-mj study database ({exc})") from None
        return cls(path, conn)

    def meta(self) -> dict[str, Any]:
        m: dict[str, Any] = dict(self.conn.execute("SELECT key, value FROM study"))
        try:
            m["info"] = json.loads(m.get("info") or "{}")
        except (ValueError, TypeError):
            m["info"] = None
        if not isinstance(m["info"], dict) or not all(
            isinstance(m["info"].get(k, []), list)
            for k in ("variables", "designs", "gains", "cases")
        ):
            raise StudyError(
                f"{self.path}: not as heli-mj wrote it: the study's stored "
                "description (key 'info' of table 'study') is not a JSON table "
                "of lists; rerun the study into a new --out"
            )
        return m

    def done_ids(self) -> set[str]:
        return {r[0] for r in self.conn.execute("SELECT run_id FROM runs")}

    def count(self) -> int:
        return int(self.conn.execute("SELECT count(*) FROM runs").fetchone()[0])

    def status_counts(self) -> dict[str, int]:
        """Stored rows per status; rows whose status is none of :data:`STATUSES` (NULL,
        or a value some other program wrote) are counted as ``unknown``, never dropped."""
        counts = dict.fromkeys(STATUSES, 0)
        for status, n in self.conn.execute("SELECT status, count(*) FROM runs GROUP BY status"):
            key = status if status in STATUSES else "unknown"
            counts[key] = counts.get(key, 0) + int(n)
        return counts

    def check_rows(self, rows: Sequence[Mapping[str, Any]], info: Mapping[str, Any]) -> None:
        """Refuse a store that something other than heli-mj changed, naming the file and
        the run: a column missing, a number column holding text, a configuration that is
        not JSON, a row of a design, gains or case the study does not have.

        Raises:
            StudyError: One line.
        """
        names = [v["name"] for v in info.get("variables", [])]
        reqs = [r["name"] for r in info.get("requirements") or []]
        types = dict(row_columns(names, reqs))
        missing = [c for c in types if c not in self.columns]
        if missing:
            raise StudyError(
                f"{self.path}: not as heli-mj wrote it: the runs table has no "
                f"column {missing[0]!r}; rerun the study into a new --out"
            )
        numeric = [c for c, t in types.items() if t in ("REAL", "INTEGER")]
        allowed = {k: set(info.get(k) or []) for k in ("designs", "gains", "cases")}
        for r in rows:
            rid = r.get("run_id")
            for c in numeric:
                v = r.get(c)
                if v is None or (isinstance(v, bool) and c in BOOL_METRICS):
                    continue
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise StudyError(
                        f"{self.path}: not as heli-mj wrote it: run {rid}: {c} "
                        f"holds {v!r} where a number belongs"
                    )
            for key, col in (("designs", "design"), ("gains", "gains"), ("cases", "case")):
                if allowed[key] and r.get(col) not in allowed[key]:
                    raise StudyError(
                        f"{self.path}: not as heli-mj wrote it: run {rid}: "
                        f"{col} {r.get(col)!r} is not one of the study's "
                        f"{key} (a row from elsewhere)"
                    )
            try:
                ok = isinstance(json.loads(r.get("config") or ""), dict)
            except (ValueError, TypeError):
                ok = False
            if not ok:
                raise StudyError(
                    f"{self.path}: not as heli-mj wrote it: run {rid}: its "
                    "config is not a JSON table"
                )
        planned = info.get("n_runs")
        if isinstance(planned, int) and len(rows) > planned:
            raise StudyError(
                f"{self.path}: not as heli-mj wrote it: {len(rows)} runs stored "
                f"for a study of {planned} (rows from elsewhere)"
            )

    def insert(self, rows: Sequence[Mapping[str, Any]]) -> int:
        """Store ``rows`` in one transaction; returns how many were new."""
        before = self.conn.total_changes
        values = [tuple(_sql_value(r.get(c)) for c in self.columns) for r in rows]
        try:
            self.conn.execute("BEGIN IMMEDIATE")
            try:
                self.conn.executemany(self._insert, values)
                self.conn.execute("COMMIT")
            except BaseException:
                with contextlib.suppress(sqlite3.Error):
                    self.conn.execute("ROLLBACK")
                raise
        except sqlite3.OperationalError as exc:  # the machine's failure, not the input's
            what = (
                "the disk is full"
                if "full" in str(exc)
                else f"locked by another process for {WRITE_TIMEOUT_S:g} s"
                if _locked(exc)
                else str(exc)
            )
            raise StudyFailure(
                f"{self.path}: cannot store {len(values)} finished runs: "
                f"{what}; the rows stored before are kept, rerun to "
                "resume"
            ) from None
        return self.conn.total_changes - before

    def rows(self) -> list[dict[str, Any]]:
        """Every stored row, in study order, with booleans restored."""
        cur = self.conn.execute(f"SELECT * FROM runs ORDER BY {_q('ordinal')}, {_q('run_id')}")
        return self._restore(cur)

    def get(self, run_ids: Sequence[str]) -> dict[str, dict[str, Any]]:
        """The stored rows of ``run_ids`` (those that are stored): run_id -> row."""
        out: dict[str, dict[str, Any]] = {}
        ids = list(dict.fromkeys(run_ids))
        for i in range(0, len(ids), 500):
            chunk = ids[i : i + 500]
            cur = self.conn.execute(
                f"SELECT * FROM runs WHERE {_q('run_id')} IN ({', '.join('?' * len(chunk))})", chunk
            )
            out.update((r["run_id"], r) for r in self._restore(cur))
        return out

    @staticmethod
    def _restore(cur: sqlite3.Cursor) -> list[dict[str, Any]]:
        names = [c[0] for c in cur.description]
        out = []
        for r in cur:
            row = dict(zip(names, r, strict=True))
            for k in BOOL_METRICS:
                if row.get(k) is not None:
                    row[k] = bool(row[k])
            out.append(row)
        return out

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _sql_value(v: Any) -> Any:
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float) and math.isnan(v):
        return None  # not a number: null (metrics are never infinite; a robustness may be)
    return v


def export_parquet(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Write ``rows`` (study order) to a Parquet file, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([dict(r) for r in rows])
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


@contextlib.contextmanager
def folder_lock(out: Path, command: str = "study") -> Iterator[None]:
    """One process per folder (released by the OS even after ``kill -9``), and only a
    folder that ``command`` made (``records/folders.py``): a folder of unrelated files
    is refused, never written into."""
    from heli_mj.records.folders import FolderError, claim_folder

    try:
        claim = claim_folder(out, command, resumable=True, legacy=(DB_NAME,))
    except FolderError as exc:
        raise StudyError(str(exc)) from None
    with claim:
        yield
