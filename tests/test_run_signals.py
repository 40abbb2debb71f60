"""``heli-mj run`` signalled at every phase: what it leaves behind reads back and agrees.

For SIGINT and SIGTERM at start-up, before the loop, in the loop, while the outputs
are written, at the plots, the overlay run, the video and after the run, the main job
(MuJoCo, case 3, integrated design; 4 s to keep it short) must exit 128 + signal with no
traceback, and every file it leaves must be whole: the MCAP has its summary and says
the run was interrupted, ``metrics.json`` says ``interrupted`` where the run was cut
short, the video decodes with all its frames or does not exist, no temporary file is
left. A killed run (SIGKILL) leaves ``run.mcap.partial`` that ``heli-mj inspect``
recovers. Behaviour tests of the run transaction (plumbing); the physics is elsewhere.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import av
import pytest

from heli_mj.records.mcap import read_summary

ROOT = Path(__file__).resolve().parent.parent
DRIVER = ROOT / "tests" / "helpers" / "run_with_signal.py"
DURATION = 4.0  # four blocks: a stop half way leaves the loop one block ahead, unfinished
ARGS = ["run", "--duration", str(DURATION)]
# the phase a signal at each point cuts short (None: the run was complete)
CUT = {
    "before-loop": "simulate",
    "simulate": "simulate",
    "outputs": "plots",
    "plots": "overlay",
    "overlay": "overlay",
    "video": "video",
    "after": None,
}
ENV = dict(os.environ, PYTHONUNBUFFERED="1", MUJOCO_GL="egl")


def _check_folder(out: Path, cut: str | None) -> dict:
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.endswith(".partial") or ".partial." in n], names
    info = read_summary(out / "run.mcap")
    assert not info["recovered"], info["note"]  # closed properly: summary and footer
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is (cut is not None), metrics
    assert metrics["interrupted_in"] == cut, metrics
    for name in ("config.json", "scenario.toml", "gains.json", "foxglove-layout.json"):
        assert name in names, (name, names)
    n_state = info["topics"]["/heli/state"][2]
    if cut == "simulate":
        assert 0 <= n_state < DURATION / 1e-3
    else:
        assert n_state == int(DURATION / 1e-3)
    plots = {"angles.png", "efforts.png", "fault_estimates.png"}
    if cut in ("simulate", "plots"):
        assert not plots & set(names)
    else:
        assert plots <= set(names)
    if "video.mp4" in names:
        assert cut is None  # a video exists only whole
        with av.open(str(out / "video.mp4")) as c:
            frames = sum(1 for _ in c.decode(video=0))
        assert frames == int(30 * DURATION)
    else:
        assert cut is not None
    return metrics


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("phase", list(CUT))
def test_a_signal_at_each_phase_leaves_whole_files_that_agree(tmp_path, sig, phase):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, str(DRIVER), sig, phase, *ARGS, "--out", str(out)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
        cwd=tmp_path,
    )
    signum = int(getattr(signal, sig))
    assert proc.returncode == 128 + signum, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr
    if CUT[phase] is not None:
        assert f"INTERRUPTED by {sig}" in proc.stdout, proc.stdout
    else:
        assert "arrived after the run was complete" in proc.stderr
    _check_folder(out, CUT[phase])


def _wait_for_handlers(pid: int, timeout: float = 60.0) -> None:
    """Until the process catches SIGTERM (the CLI's handler: Python itself does not)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with open(f"/proc/{pid}/status") as f:
            caught = next(int(ln.split()[1], 16) for ln in f if ln.startswith("SigCgt:"))
        if caught & (1 << (signal.SIGTERM - 1)):
            return
        time.sleep(0.002)
    raise AssertionError("the CLI never installed its handlers")


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_at_start_up_writes_nothing_and_prints_no_traceback(tmp_path, sig):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "heli_mj.cli", *ARGS, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        cwd=tmp_path,
    )
    _wait_for_handlers(proc.pid)  # then the heavy imports are under way
    proc.send_signal(getattr(signal, sig))
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 128 + int(getattr(signal, sig)), stderr
    assert "Traceback" not in stderr and "Traceback" not in stdout, stderr
    assert "interrupted" in stderr
    assert not out.exists() or not any(out.iterdir())


def test_sigint_stops_a_long_analytic_run_at_its_next_block(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            str(DRIVER),
            "SIGINT",
            "simulate",
            "run",
            "--plant",
            "analytic",
            "--duration",
            "600",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 130, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["interrupted"] is True and m["interrupted_in"] == "simulate"
    n = read_summary(out / "run.mcap")["topics"]["/heli/state"][2]
    assert 300_000 <= n < 600_000  # stopped after half way, at a block boundary


def test_a_killed_run_leaves_an_mcap_that_inspect_recovers(tmp_path, capsys):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "heli_mj.cli",
            "run",
            "--plant",
            "analytic",
            "--duration",
            "600",
            "--out",
            str(out),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=ENV,
        cwd=tmp_path,
    )
    partial = out / "run.mcap.partial"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (
        not partial.exists() or partial.stat().st_size < 5_000_000
    ):
        time.sleep(0.05)
    proc.kill()
    proc.wait(timeout=60)
    assert partial.exists() and not (out / "run.mcap").exists()
    info = read_summary(partial)
    assert info["recovered"] and info["topics"]["/heli/state"][2] > 0
    from heli_mj.cli import main

    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    assert "recovered" in text and "/heli/state" in text and "killed" in text


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_during_the_paper_report_stops_it_and_writes_no_report(tmp_path, sig):
    """Plumbing: ``heli-mj paper`` stops at the run after the signal (not after all 321),
    writes no report (it needs every run), says so in one line and exits 128 + signal."""
    out = tmp_path / "paper"
    proc = subprocess.run(
        [sys.executable, str(DRIVER), sig, "paper-run", "paper", "--out", str(out)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 128 + int(getattr(signal, sig)), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    assert "interrupted: no report written" in proc.stdout
    assert not (out / "report.md").exists() and not (out / "results.json").exists()
