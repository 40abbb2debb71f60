"""Studies stopped by a signal: Ctrl-C is the caller's, nothing half-done is stored, and a
killed study leaves no process behind.

Regression: Ctrl-C during ``heli-mj study ... --log-runs`` used to be caught by handlers
that the per-run job installed inside the worker; the run in progress was stored as
``status='ok', interrupted=1`` with null metrics, the study carried on, exited 0, and
a resume never redid that run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.stores import stored_runs as _count

from heli_mj.jobs.study import TIMING_FIELDS, Store, load_study, run_study

STUDY = """
name = "stoppable"
plant = "analytic"
designs = ["integrated"]
gains = ["paper"]
cases = ["case3"]
duration = {duration}
seed = 11
samples = {samples}

[vary.params.K_f]
dist = "uniform"
low = 0.8
high = 1.2
relative = true
"""


def _start(path: Path, out: Path, jobs: int, log_runs: bool) -> subprocess.Popen:
    argv = [
        sys.executable,
        "-m",
        "heli_mj.cli",
        "study",
        str(path),
        "--out",
        str(out),
        "--jobs",
        str(jobs),
    ] + (["--log-runs"] if log_runs else [])
    # A session of its own: Ctrl-C at a terminal reaches the whole foreground group.
    return subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _wait_rows(proc: subprocess.Popen, db: Path, n: int, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _count(db) >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"study ended early: {proc.communicate()}")
        time.sleep(0.05)
    raise AssertionError("no rows stored in time")


def _session_members(sid: int) -> list[int]:
    """Processes whose session id is ``sid`` (Linux /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # session id, not a zombie
            out.append(int(entry.name))
    return out


def _reap(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


def _rows(out: Path) -> list[dict]:
    with Store.open_existing(out) as store:
        return [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in store.rows()]


@pytest.mark.parametrize(
    ("jobs", "log_runs"),
    [(1, False), (2, False), (1, True), (2, True)],
    ids=["in-process", "pool", "in-process-log-runs", "pool-log-runs"],
)
def test_ctrl_c_stops_the_study_and_stores_only_finished_runs(tmp_path, jobs, log_runs):
    samples, duration = (40, 2.0) if log_runs else (300, 5.0)
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(samples=samples, duration=duration))
    out = tmp_path / "out"
    proc = _start(path, out, jobs, log_runs)
    try:
        _wait_rows(proc, out / "study.sqlite", 2)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C at a terminal does
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        _reap(proc)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert "interrupted by SIGINT" in last and "rerun the same command to resume" in last
    stored = _rows(out)
    assert 0 < len(stored) < samples
    for row in stored:  # a stored run is a finished run: complete metrics, never interrupted
        assert row["status"] in ("ok", "diverged") and not row["interrupted"], row
        assert row["rms_elev_last10_deg"] is not None or row["status"] == "diverged", row
    # resume: the rest runs, nothing twice, and the rows equal an uninterrupted study's
    again = subprocess.run(
        [
            sys.executable,
            "-m",
            "heli_mj.cli",
            "study",
            str(path),
            "--out",
            str(out),
            "--jobs",
            str(jobs),
        ]
        + (["--log-runs"] if log_runs else []),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert again.returncode == 0, again.stderr
    reference = run_study(load_study(path), tmp_path / "reference", jobs=1)
    assert reference.complete
    assert _rows(out) == _rows(tmp_path / "reference")
    if log_runs:
        runs = [p for p in (out / "runs").iterdir() if p.is_dir()]
        assert len(runs) == samples
        assert all((p / "run.mcap").is_file() and (p / "metrics.json").is_file() for p in runs)


def test_kill_9_of_a_study_leaves_no_process_behind(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(samples=400, duration=10.0))
    out = tmp_path / "out"
    proc = _start(path, out, jobs=2, log_runs=False)
    try:
        _wait_rows(proc, out / "study.sqlite", 1)
        assert len(_session_members(proc.pid)) >= 3  # the study, the forkserver, workers
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 5.0
        left = _session_members(proc.pid)
        while left and time.monotonic() < deadline:
            time.sleep(0.1)
            left = _session_members(proc.pid)
        assert not left, f"left behind: {left}"
    finally:
        _reap(proc)
