"""Processes under stress: dying workers, hostile user controllers, hangs, signals and
exit codes (issue 22, part D). Behaviour tests (plumbing) of the supervisor, the pool,
the signal handling and the error classification; each reproduced a defect first.

Every case that is about processes is a subprocess of the real CLI with real signals
and killed processes; the studies are tiny analytic ones so that each test takes
seconds (a Python controller's 0.6 s run, limits of 2 s).
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from heli_mj.cli import main

ENV = dict(os.environ, PYTHONUNBUFFERED="1", MUJOCO_GL="egl")

HOSTILE = """
import os, sys, time
import numpy as np

class C:
    Ts = 1e-3
    def __init__(self, mode):
        self.mode = mode
    def reset(self):
        if self.mode == "reset_raises":
            raise RuntimeError("no reset")
    def step(self, t, y, r):
        m = self.mode
        if t > 0.5:
            if m == "exit0":
                sys.exit(0)
            if m == "kbd":
                raise KeyboardInterrupt
            if m == "sleep":
                time.sleep(1000)
            if m == "busy":
                while True:
                    pass
            if m == "osexit":
                os._exit(7)
            if m == "segv":
                import ctypes
                ctypes.string_at(0)
            if m == "fork" and not getattr(self, "forked", False):
                self.forked = True
                if os.fork() == 0:
                    time.sleep(600)
                    os._exit(0)
        if m == "str":
            return ["1.0", "2.0"]
        if m == "bool":
            return [True, False]
        if m == "complex":
            return [1 + 2j, 0.0]
        return np.zeros(2)

def _make(mode):
    return lambda params, Ts: C(mode)

for _m in ("ok", "exit0", "kbd", "sleep", "busy", "osexit", "segv", "fork", "str", "bool",
           "complex", "reset_raises"):
    globals()[_m] = _make(_m)

def factory_exit(params, Ts):
    sys.exit(0)

def klass(params, Ts):
    return C

class NanTs(C):
    Ts = float("nan")

def nan_ts(params, Ts):
    return NanTs("ok")

class Bogus(C):
    def kernel(self):
        return 42

def bogus(params, Ts):
    return Bogus("ok")

class Wide(C):
    signal_shapes = {"w": (2048,)}
    def signals(self):
        return {"w": np.zeros(2048)}

def wide(params, Ts):
    return Wide("ok")
"""

STUDY = """
name = "procs"
plant = "analytic"
designs = {designs}
controllers = {controllers}
gains = ["paper"]
cases = ["case3"]
duration = {duration}
seed = 3
samples = {samples}

[vary.params.K_f]
dist = "uniform"
low = 0.9
high = 1.1
relative = true
"""


def _study(
    tmp_path: Path, controllers=(), designs=("integrated",), samples=1, duration=0.6
) -> Path:
    (tmp_path / "hostile.py").write_text(HOSTILE)
    path = tmp_path / "study.toml"
    path.write_text(
        STUDY.format(
            designs=json.dumps(list(designs)),
            controllers=json.dumps([f"hostile.py:{c}" for c in controllers]),
            samples=samples,
            duration=duration,
        )
    )
    return path


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "heli_mj.cli", *args]


def _session(sid: int) -> list[int]:
    """Live processes of the session ``sid`` (Linux /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid and fields[0] != "Z":
                out.append(int(entry.name))
    return out


def _parent(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def _rows(out: Path) -> list[tuple]:
    with sqlite3.connect(out / "study.sqlite") as c:
        return list(c.execute("SELECT design, status, error FROM runs ORDER BY ordinal, design"))


def _count(out: Path) -> int:
    try:
        with sqlite3.connect(out / "study.sqlite", timeout=1) as c:
            return c.execute("SELECT count(*) FROM runs").fetchone()[0]
    except sqlite3.Error:
        return 0


def _reap(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


def _gone(sid: int, timeout: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout
    left = _session(sid)
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = _session(sid)
    return left


# -- item 1: a dead pool worker ends the study, exit 1, resumable -------------------------


def test_a_killed_pool_worker_ends_the_study_with_exit_1_and_a_resumable_store(tmp_path):
    path = _study(tmp_path, samples=300, duration=5.0)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _cli("study", str(path), "--out", str(out), "--jobs", "2"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        start_new_session=True,
        cwd=tmp_path,
    )
    try:
        deadline = time.monotonic() + 120
        while _count(out) < 1 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        workers = [p for p in _session(proc.pid) if p != proc.pid and _parent(p) != proc.pid]
        assert workers, "no pool worker found"
        os.kill(workers[0], signal.SIGKILL)  # what the OOM killer does
        t0 = time.monotonic()
        _, stderr = proc.communicate(timeout=60)
        ended_in = time.monotonic() - t0
        left = _gone(proc.pid)
    finally:
        _reap(proc)
    assert proc.returncode == 1, stderr
    assert ended_in < 20, ended_in  # seconds, never a hang
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert "a worker process died" in last and "rerun to resume" in last, last
    assert not left, f"left behind: {left}"
    stored = _count(out)
    assert 0 < stored < 300
    again = subprocess.run(
        _cli("study", str(path), "--out", str(out), "--jobs", "1"),
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
        cwd=tmp_path,
    )
    assert again.returncode == 0, again.stderr
    assert _count(out) == 300


# -- items 3 and 5: hostile controllers in a study cost their run only ----------------------


@pytest.mark.parametrize("jobs", [1, 2])
def test_hostile_controllers_in_a_study_become_error_rows_with_their_reason(tmp_path, jobs):
    modes = ["ok", "osexit", "segv", "exit0", "kbd", "sleep", "busy", "fork"]
    path = _study(tmp_path, controllers=modes, designs=())
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _cli("study", str(path), "--out", str(out), "--jobs", str(jobs), "--run-time-limit", "2"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        start_new_session=True,
        cwd=tmp_path,
    )
    try:
        stdout, stderr = proc.communicate(timeout=240)
        left = _gone(proc.pid)
    finally:
        _reap(proc)
    assert proc.returncode == 0, stderr  # one controller succeeded
    assert "Traceback" not in stderr
    assert not left, f"left behind (a fork of the controller?): {left}"
    rows = {d.rsplit(":", 1)[1]: (status, error) for d, status, error in _rows(out)}
    assert set(rows) == set(modes)
    expect = {
        "osexit": "exited with code 7",
        "segv": "killed by SIGSEGV",
        "exit0": "step() raised at t = 0.5010 s: SystemExit: 0",
        "kbd": "step() raised at t = 0.5010 s: KeyboardInterrupt",
        "sleep": "wall-clock limit of 2 s",
        "busy": "wall-clock limit of 2 s",
    }
    for mode, text in expect.items():
        status, error = rows[mode]
        assert status == "error" and text in error, (mode, rows[mode])
    assert rows["ok"][0] == rows["fork"][0] != "error"


def test_ctrl_c_stops_a_study_whose_controller_hangs_within_seconds(tmp_path):
    path = _study(tmp_path, controllers=["sleep", "busy"], designs=(), samples=4)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _cli("study", str(path), "--out", str(out), "--jobs", "2"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        start_new_session=True,
        cwd=tmp_path,
    )
    try:
        deadline = time.monotonic() + 120  # until the hung runs are under way
        while time.monotonic() < deadline and len(_session(proc.pid)) < 5:
            time.sleep(0.1)
        time.sleep(2.0)
        os.killpg(proc.pid, signal.SIGINT)
        t0 = time.monotonic()
        _, stderr = proc.communicate(timeout=60)
        ended_in = time.monotonic() - t0
        left = _gone(proc.pid)
    finally:
        _reap(proc)
    assert proc.returncode == 130, stderr
    assert ended_in < 15, ended_in  # one Ctrl-C, a grace of 5 s, never a hang
    assert "Traceback" not in stderr and "interrupted by SIGINT" in stderr
    assert not left, f"left behind: {left}"


# -- item 5: SIGTERM and Ctrl-C stop a run whose step() hangs ------------------------------


@pytest.mark.parametrize(("mode", "sig"), [("sleep", "SIGTERM"), ("busy", "SIGINT")])
def test_one_signal_stops_a_run_whose_controller_hangs(tmp_path, mode, sig):
    (tmp_path / "hostile.py").write_text(HOSTILE)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        _cli(
            "run",
            "--plant",
            "analytic",
            "--duration",
            "2",
            "--no-video",
            "--no-plots",
            "--controller",
            f"hostile.py:{mode}",
            "--out",
            str(out),
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        cwd=tmp_path,
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "run.mcap.partial").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.5)  # the loop reaches t = 0.5 s and hangs
        proc.send_signal(getattr(signal, sig))
        stdout, stderr = proc.communicate(timeout=20)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 128 + int(getattr(signal, sig)), stderr
    assert "Traceback" not in stderr
    assert f"INTERRUPTED by {sig} during simulate" in stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["interrupted"] is True and m["interrupted_in"] == "simulate"
    from heli_mj.records.mcap import read_summary

    info = read_summary(out / "run.mcap")
    assert not info["recovered"] and info["topics"]["/heli/state"][2] == 501


# -- item 3 in run: the controller's own SystemExit / KeyboardInterrupt --------------------


@pytest.mark.parametrize("mode", ["exit0", "kbd"])
def test_a_controller_exiting_in_step_is_a_failed_run_with_its_files(tmp_path, capsys, mode):
    (tmp_path / "hostile.py").write_text(HOSTILE)
    out = tmp_path / "run"
    rc = main(
        [
            "run",
            "--plant",
            "analytic",
            "--duration",
            "1",
            "--no-video",
            "--no-plots",
            "--controller",
            f"{tmp_path / 'hostile.py'}:{mode}",
            "--out",
            str(out),
        ]
    )
    assert rc == 1, capsys.readouterr().err  # neither 0 (sys.exit(0)) nor 130 (no signal)
    m = json.loads((out / "metrics.json").read_text())
    assert m["diverged"] is True and "step() raised at t = 0.5010 s" in m["diverged_reason"]
    assert ("SystemExit: 0" if mode == "exit0" else "KeyboardInterrupt") in m["diverged_reason"]
    assert (out / "run.mcap").is_file() and not (out / "run.mcap.partial").exists()


# -- item 14: controller checks with gaps --------------------------------------------------


@pytest.mark.parametrize(
    ("factory", "message"),
    [
        ("factory_exit", "factory_exit(params, Ts) raised SystemExit: 0"),
        ("nan_ts", "Ts must be a positive, finite number of seconds, got nan"),
        ("klass", "is the class C, not an instance"),
        ("reset_raises", "reset() raised RuntimeError: no reset"),
        ("bogus", "kernel() must return (tick, constants, state)"),
        ("wide", "signal_shapes declare 2048 values; at most 2046"),
        ("str", "must return 2 real numbers (volts), got list of strings"),
        ("bool", "must return 2 real numbers (volts), got list of booleans"),
        ("complex", "must return 2 real numbers (volts), got list of complex numbers"),
    ],
)
def test_a_controller_that_cannot_run_is_one_line_and_exit_2(tmp_path, capsys, factory, message):
    (tmp_path / "hostile.py").write_text(HOSTILE)
    spec = f"{tmp_path / 'hostile.py'}:{factory}"
    rc = main(
        [
            "run",
            "--plant",
            "analytic",
            "--duration",
            "1",
            "--no-video",
            "--no-plots",
            "--controller",
            spec,
            "--out",
            str(tmp_path / "run"),
        ]
    )
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("heli-mj:")]
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"heli-mj: error: controller {spec}:") and message in err[0], err


def test_an_import_that_exits_is_one_line_and_exit_2(tmp_path, capsys):
    (tmp_path / "leaves.py").write_text("import sys\nsys.exit(0)\n")
    rc = main(
        [
            "run",
            "--plant",
            "analytic",
            "--duration",
            "1",
            "--no-video",
            "--controller",
            f"{tmp_path / 'leaves.py'}:make",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert rc == 2
    assert "leaves.py failed: SystemExit: 0" in capsys.readouterr().err


# -- item 11: a signal in the report phase ----------------------------------------------------


def _signal_at(module: str, fn: str, sig: str, argv: list[str]) -> str:
    return textwrap.dedent(f"""
        import os, signal, sys
        import {module} as m
        from heli_mj.cli import main
        original = m.{fn}
        def hooked(*a, **k):
            os.kill(os.getpid(), signal.{sig})
            return original(*a, **k)
        m.{fn} = hooked
        sys.exit(main({argv!r}))
    """)


@pytest.mark.parametrize(
    ("command", "module", "fn"),
    [
        ("study", "heli_mj.jobs.study.report", "write_report"),
        ("boundary", "heli_mj.jobs.falsify.boundary", "write_report"),
    ],
)
def test_a_signal_during_the_report_phase_gives_128_plus_signal_and_a_note(
    tmp_path, command, module, fn
):
    path = _study(tmp_path, samples=2, duration=0.5)
    argv = [command, str(path), "--out", str(tmp_path / "out"), "--jobs", "1"]
    if command == "boundary":
        argv += ["--x", "params.K_f", "--budget", "3"]
    proc = subprocess.run(
        [sys.executable, "-c", _signal_at(module, fn, "SIGTERM", argv)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=240,
        cwd=tmp_path,
    )
    assert proc.returncode == 143, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "SIGTERM arrived after the runs were complete" in proc.stderr


# -- item 12: exit codes that mean what the README says ------------------------------------


def _store(tmp_path: Path):
    from heli_mj.jobs.study import Store, load_study
    from heli_mj.jobs.study.runner import resolve_study_gains, run_identity

    study = load_study(_study(tmp_path, samples=2))
    out = tmp_path / "out"
    out.mkdir()
    return Store.open_for(out, study, run_identity(resolve_study_gains(study))), out


def test_a_full_store_is_a_failure_of_the_machine_exit_1(tmp_path):
    from heli_mj.cli.errors import classify
    from heli_mj.jobs.study.errors import StudyFailure

    store, out = _store(tmp_path)
    with store:
        pages = store.conn.execute("PRAGMA page_count").fetchone()[0]
        store.conn.execute(f"PRAGMA max_page_count = {pages}")  # SQLite's own SQLITE_FULL
        rows = [{"run_id": f"r{i}", "ordinal": i, "config": "x" * 4000} for i in range(50)]
        with pytest.raises(StudyFailure) as info:
            store.insert(rows)
        assert store.count() == 0
    code, line = classify(info.value)
    assert code == 1 and "the disk is full" in line and "study.sqlite" in line, line


def test_a_lock_on_the_store_is_one_line_at_start_and_a_failure_mid_study(
    tmp_path, monkeypatch, capsys
):
    from heli_mj.cli.errors import classify
    from heli_mj.jobs.study import store as store_module
    from heli_mj.jobs.study.errors import StudyFailure

    monkeypatch.setattr(store_module, "WRITE_TIMEOUT_S", 0.5)
    store, out = _store(tmp_path)
    other = sqlite3.connect(out / "study.sqlite", isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    try:
        with store, pytest.raises(StudyFailure) as info:  # mid-study
            store.insert([{"run_id": "r0", "ordinal": 0}])
        assert classify(info.value)[0] == 1 and "locked" in str(info.value)
        t0 = time.monotonic()  # at the start: one line, exit 2, in seconds (not 30 s)
        rc = main(["study", str(tmp_path / "study.toml"), "--out", str(out), "--jobs", "1"])
        assert time.monotonic() - t0 < 20
    finally:
        other.execute("ROLLBACK")
        other.close()
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("heli-mj")]
    assert rc == 2 and len(err) == 1 and "locked by another process" in err[0], err


def test_the_error_handler_imports_nothing_heavy():
    """Under ``ulimit -v`` the handler ran out of memory importing cvxpy to classify."""
    code = textwrap.dedent("""
        import sys, errno
        from heli_mj.cli.errors import classify
        for exc in (RuntimeError("can't start new thread"), OSError(errno.ENOSPC, "full"),
                    MemoryError(), ValueError("x")):
            classify(exc)
        print(sorted(m for m in ("cvxpy", "scipy", "mujoco", "numpy", "numba")
                     if m in sys.modules))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == "[]", proc.stdout + proc.stderr


def test_the_exit_codes_of_the_machines_failures_and_of_bad_input():
    """Plumbing: the table of heli_mj/cli/errors.py, case by case."""
    from heli_mj.cli.errors import classify
    from heli_mj.jobs.study.errors import StudyError, StudyFailure
    from heli_mj.loop.controller import ControllerError

    assert classify(StudyFailure("a worker process died"))[0] == 1
    assert classify(sqlite3.OperationalError("database or disk is full"))[0] == 1
    assert classify(RuntimeError("can't start new thread"))[0] == 1
    assert classify(StudyError("bad file"))[0] == 2
    assert classify(ControllerError("controller x: bad"))[0] == 2
    assert classify(OSError(30, "Read-only file system"))[0] == 2


# -- item 12: a Dask scheduler without workers ----------------------------------------------


def test_a_dask_scheduler_without_workers_fails_in_time_with_a_message(monkeypatch):
    distributed = pytest.importorskip("distributed")
    from heli_mj.jobs.study import executors
    from heli_mj.jobs.study.errors import StudyFailure

    monkeypatch.setattr(executors, "DASK_WORKER_WAIT_S", 1.0)
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as c:
        t0 = time.monotonic()
        with pytest.raises(StudyFailure, match="no worker joined the scheduler within 1 s"):
            executors.DaskExecutor(c.scheduler_address, 1)
        assert time.monotonic() - t0 < 15


def test_a_lost_dask_scheduler_fails_the_study_instead_of_waiting_forever(monkeypatch):
    """Plumbing: a client that is no longer ``running`` (its scheduler died) for
    DASK_LOST_S is a StudyFailure (exit 1); a lost scheduler's futures never finish."""
    from heli_mj.cli.errors import classify
    from heli_mj.jobs.study import executors
    from heli_mj.jobs.study.errors import StudyFailure

    class LostClient:
        status = "connecting"

    monkeypatch.setattr(executors, "DASK_LOST_S", 0.2)
    dask = executors.DaskExecutor.__new__(executors.DaskExecutor)
    dask.client = LostClient()
    assert dask.done(set(), 0.0) == set()  # lost since now: not yet a failure
    time.sleep(0.3)
    with pytest.raises(StudyFailure, match="lost the Dask scheduler") as info:
        dask.done(set(), 0.0)
    assert classify(info.value)[0] == 1
