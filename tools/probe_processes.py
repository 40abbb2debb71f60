"""The reliability probe of issue 22, second pass, for processes: killed and stopped
workers, hostile user controllers, signals at every phase of study and boundary, Dask.

    python tools/probe_processes.py [--quick | --dask-local]

Each case runs the real CLI as a subprocess in a session of its own, does something
hostile to it, and checks what the issue asks: the exit code, no traceback, an end
within seconds, no process left behind in the session, and (studies) a store that a
rerun completes. It prints one Markdown row per case (docs/testing.md, "Reliability
probe, second pass: processes"). Minutes on 2 cores; not part of the test suite.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from test_processes import HOSTILE, STUDY  # noqa: E402

ENV = dict(os.environ, PYTHONUNBUFFERED="1", MUJOCO_GL="egl")
ROWS: list[tuple[str, str, str]] = []


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "heli_mj.cli", *args]


def session(sid: int) -> list[int]:
    out = []
    for e in Path("/proc").iterdir():
        if e.name.isdigit():
            try:
                f = (e / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(f[3]) == sid and f[0] != "Z":
                out.append(int(e.name))
    return out


def parent(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def count(out: Path) -> int:
    try:
        with sqlite3.connect(out / "study.sqlite", timeout=1) as c:
            return c.execute("SELECT count(*) FROM runs").fetchone()[0]
    except sqlite3.Error:
        return 0


def study_file(d: Path, controllers=(), designs=("integrated",), samples=1, duration=0.6) -> Path:
    (d / "hostile.py").write_text(HOSTILE)
    p = d / f"study-{len(list(d.iterdir()))}.toml"
    p.write_text(
        STUDY.format(
            designs=json.dumps(list(designs)),
            controllers=json.dumps([f"hostile.py:{c}" for c in controllers]),
            samples=samples,
            duration=duration,
        )
    )
    return p


def start(argv: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        start_new_session=True,
        cwd=cwd,
    )


def finish(proc: subprocess.Popen, timeout: float = 120) -> tuple[int | None, str, float, list]:
    t0 = time.monotonic()
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        return None, err, time.monotonic() - t0, []
    took = time.monotonic() - t0
    end = time.monotonic() + 5
    left = session(proc.pid)
    while left and time.monotonic() < end:
        time.sleep(0.1)
        left = session(proc.pid)
    for pid in left:
        with __import__("contextlib").suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    return proc.returncode, err, took, left


def record(
    case: str,
    rc,
    err: str,
    took: float,
    left: list,
    want: int,
    extra: str = "",
    ok_extra: bool = True,
) -> None:
    problems = []
    if rc is None:
        problems.append("HANG")
    elif rc != want:
        problems.append(f"exit {rc}, wanted {want}")
    if "Traceback" in err:
        problems.append("traceback")
    if left:
        problems.append(f"{len(left)} processes left")
    if not ok_extra:
        problems.append(extra)
    verdict = "ok" if not problems else "DEFECT: " + "; ".join(problems)
    ROWS.append(
        (case, f"exit {rc}, {took:.1f} s" + (f"; {extra}" if extra and ok_extra else ""), verdict)
    )
    print(f"| {case} | {ROWS[-1][1]} | {verdict} |", flush=True)


def wait_rows(proc, out: Path, n: int, timeout: float = 120) -> None:
    end = time.monotonic() + timeout
    while count(out) < n and time.monotonic() < end and proc.poll() is None:
        time.sleep(0.05)


def resumes(path: Path, out: Path, cwd: Path, total: int) -> bool:
    r = subprocess.run(
        cli("study", str(path), "--out", str(out), "--jobs", "1"),
        capture_output=True,
        text=True,
        env=ENV,
        cwd=cwd,
        timeout=600,
    )
    return r.returncode == 0 and count(out) == total


def killed_worker(d: Path, how: str, k: int) -> None:
    path = study_file(d, samples=300, duration=5.0)
    out = d / f"kw-{how}-{k}"
    proc = start(cli("study", str(path), "--out", str(out), "--jobs", "2"), d)
    wait_rows(proc, out, 1)
    workers = [p for p in session(proc.pid) if p != proc.pid and parent(p) != proc.pid]
    os.kill(workers[0], getattr(signal, how))
    rc, err, took, left = finish(proc)
    ok = resumes(path, out, d, 300)
    record(
        f"`kill -{how[3:]}` of a pool worker (try {k})",
        rc,
        err,
        took,
        left,
        1,
        "rerun completes" if ok else "rerun does not complete",
        ok,
    )


def stopped_worker(d: Path) -> None:
    path = study_file(d, samples=200, duration=5.0)
    out = d / "stopped"
    proc = start(cli("study", str(path), "--out", str(out), "--jobs", "2"), d)
    wait_rows(proc, out, 1)
    workers = [p for p in session(proc.pid) if p != proc.pid and parent(p) != proc.pid]
    os.kill(workers[0], signal.SIGSTOP)
    time.sleep(3)
    os.kill(workers[0], signal.SIGCONT)
    os.kill(proc.pid, signal.SIGSTOP)
    time.sleep(2)
    os.kill(proc.pid, signal.SIGCONT)
    rc, err, took, left = finish(proc, 300)
    record(
        "SIGSTOP/SIGCONT of a worker (3 s) and of the study (2 s)",
        rc,
        err,
        took,
        left,
        0,
        f"{count(out)} of 200 rows",
        count(out) == 200,
    )


def hostile_study(d: Path, jobs: int) -> None:
    modes = ["ok", "exit0", "kbd", "osexit", "segv", "sleep", "busy", "fork"]
    path = study_file(d, controllers=modes, designs=())
    out = d / f"hostile-{jobs}"
    proc = start(
        cli("study", str(path), "--out", str(out), "--jobs", str(jobs), "--run-time-limit", "2"), d
    )
    rc, err, took, left = finish(proc, 300)
    with sqlite3.connect(out / "study.sqlite") as c:
        rows = dict(c.execute("SELECT design, status FROM runs"))
    errors = sum(1 for v in rows.values() if v == "error")
    record(
        f"study --jobs {jobs}: controllers that sys.exit(0), raise KeyboardInterrupt, "
        "os._exit(7), segfault, sleep, spin, fork",
        rc,
        err,
        took,
        left,
        0,
        f"{errors} error rows of {len(rows)} (6 expected)",
        errors == 6 and len(rows) == 8,
    )


def hostile_run(d: Path, mode: str, want: int) -> None:
    (d / "hostile.py").write_text(HOSTILE)
    proc = start(
        cli(
            "run",
            "--plant",
            "analytic",
            "--duration",
            "1",
            "--no-video",
            "--no-plots",
            "--controller",
            f"hostile.py:{mode}",
            "--out",
            str(d / f"run-{mode}"),
        ),
        d,
    )
    rc, err, took, left = finish(proc)
    lines = [ln for ln in err.splitlines() if ln.startswith("heli-mj")]
    record(
        f"run, controller `{mode}`",
        rc,
        err,
        took,
        left,
        want,
        lines[-1][:90] if lines else "",
        True,
    )


def hung_run(d: Path, mode: str, sig: str) -> None:
    (d / "hostile.py").write_text(HOSTILE)
    out = d / f"hung-{mode}-{sig}"
    proc = start(
        cli(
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
        d,
    )
    end = time.monotonic() + 120
    while not (out / "run.mcap.partial").exists() and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(1.5)
    os.kill(proc.pid, getattr(signal, sig))
    rc, err, took, left = finish(proc, 30)
    m = out / "metrics.json"
    ok = m.exists() and json.loads(m.read_text())["interrupted"] is True
    record(
        f"run with a controller that {'sleeps' if mode == 'sleep' else 'spins'} in step(), "
        f"one {sig}",
        rc,
        err,
        took,
        left,
        128 + int(getattr(signal, sig)),
        "metrics.json says interrupted" if ok else "no metrics.json",
        ok,
    )


def hung_study(d: Path, sig: str) -> None:
    path = study_file(d, controllers=["sleep", "busy"], designs=(), samples=4)
    out = d / f"hung-study-{sig}"
    proc = start(cli("study", str(path), "--out", str(out), "--jobs", "2"), d)
    end = time.monotonic() + 120
    while time.monotonic() < end and len(session(proc.pid)) < 5:
        time.sleep(0.1)
    time.sleep(2)
    os.killpg(proc.pid, getattr(signal, sig))
    rc, err, took, left = finish(proc, 60)
    record(
        f"study --jobs 2 of hung controllers, {sig} to the group",
        rc,
        err,
        took,
        left,
        128 + int(getattr(signal, sig)),
    )


HOOK = """
import os, signal, sys
import {module} as m
from heli_mj.cli import main
original = m.{fn}
def hooked(*a, **k):
    os.kill(os.getpid(), signal.{sig})
    return original(*a, **k)
m.{fn} = hooked
sys.exit(main({argv!r}))
"""


def signal_at(d: Path, command: str, phase: str, module: str, fn: str, sig: str) -> None:
    path = study_file(d, samples=6, duration=0.5)
    out = d / f"{command}-{phase}-{sig}"
    argv = [command, str(path), "--out", str(out), "--jobs", "2"]
    if command == "boundary":
        argv += ["--x", "params.K_f", "--budget", "3"]
    code = textwrap.dedent(HOOK.format(module=module, fn=fn, sig=sig, argv=argv))
    proc = start([sys.executable, "-c", code], d)
    rc, err, took, left = finish(proc, 300)
    record(f"{command}: {sig} at {phase}", rc, err, took, left, 128 + int(getattr(signal, sig)))


def dask_local_ctrl_c(d: Path) -> None:
    path = study_file(d, samples=400, duration=5.0)
    out = d / "dask-local"
    proc = start(
        cli("study", str(path), "--out", str(out), "--jobs", "2", "--scheduler", "local"), d
    )
    wait_rows(proc, out, 1, 180)
    os.killpg(proc.pid, signal.SIGINT)
    rc, err, took, left = finish(proc, 120)
    said = [
        ln
        for ln in err.splitlines()  # progress bars aside ("\r" splits lines too)
        if ln.strip() and not any(u in ln for u in ("run/s", "part/s", "it/s"))
    ]
    record(
        "study --scheduler local, Ctrl-C (SIGINT to the group)",
        rc,
        err,
        took,
        left,
        130,
        f"{len(said)} line(s) on stderr besides progress bars",
        len(said) <= 2,
    )


def dask_no_workers(d: Path) -> None:
    code = textwrap.dedent("""
        import subprocess, sys, time, distributed
        from heli_mj.jobs.study import executors
        executors.DASK_WORKER_WAIT_S = 3.0
        from heli_mj.cli import main
        with distributed.LocalCluster(n_workers=0, processes=False,
                                      dashboard_address=None) as c:
            sys.exit(main(["study", sys.argv[1], "--out", sys.argv[2], "--scheduler",
                           c.scheduler_address]))
    """)
    path = study_file(d, samples=4)
    proc = start([sys.executable, "-c", code, str(path), str(d / "dask-none")], d)
    rc, err, took, left = finish(proc, 120)
    record(
        "study against a Dask scheduler with 0 workers (wait 3 s)",
        rc,
        err,
        took,
        left,
        1,
        (err.strip().splitlines() or [""])[-1][:80],
    )


def main() -> None:
    quick = "--quick" in sys.argv
    if "--dask-local" in sys.argv:  # that case alone
        with tempfile.TemporaryDirectory() as tmp:
            dask_local_ctrl_c(Path(tmp))
        return
    print("| case | outcome | verdict |\n|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for k in range(1 if quick else 3):
            killed_worker(d, "SIGKILL", k + 1)
        killed_worker(d, "SIGSEGV", 1)
        stopped_worker(d)
        for jobs in (1, 2):
            hostile_study(d, jobs)
        for mode, want in (
            ("exit0", 1),
            ("kbd", 1),
            ("factory_exit", 2),
            ("klass", 2),
            ("nan_ts", 2),
            ("reset_raises", 2),
            ("bogus", 2),
            ("wide", 2),
            ("str", 2),
            ("bool", 2),
            ("complex", 2),
        ):
            hostile_run(d, mode, want)
        for mode, sig in (
            ("sleep", "SIGTERM"),
            ("busy", "SIGTERM"),
            ("sleep", "SIGINT"),
            ("busy", "SIGINT"),
        ):
            hung_run(d, mode, sig)
        for sig in ("SIGINT", "SIGTERM"):
            hung_study(d, sig)
        for sig in ("SIGINT", "SIGTERM"):
            signal_at(d, "study", "the plan", "heli_mj.jobs.study.runner", "tasks_of", sig)
            signal_at(
                d,
                "study",
                "the first stored batch",
                "heli_mj.jobs.study.store",
                "Store.insert",
                sig,
            )
            signal_at(d, "study", "the report", "heli_mj.jobs.study.report", "write_report", sig)
            signal_at(
                d, "boundary", "the first round", "heli_mj.jobs.falsify.engine", "tasks_of", sig
            )
            signal_at(
                d, "boundary", "the report", "heli_mj.jobs.falsify.boundary", "write_report", sig
            )
        dask_no_workers(d)
        dask_local_ctrl_c(d)
    bad = [r for r in ROWS if r[2] != "ok"]
    print(f"\n{len(ROWS)} cases, {len(bad)} defects")


if __name__ == "__main__":
    main()
