"""Issue 22, the file cases: full disks, shared folders, stores, replays and ``inspect``.

Each test reproduces a reported defect (the comment quotes the issue) and failed before
its fix. Real tmpfs mounts where the test can make one (skipped where mounting is not
permitted), real concurrent processes for the folder lock, and in-process fault
injection (an ``OSError(ENOSPC)`` raised where the job writes) where that is faithful.
These are behaviour tests of the file layer (plumbing, no physics), except the size
test, which measures real run folders against the estimate.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from heli_mj.cli import main

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONUNBUFFERED="1", MUJOCO_GL="egl")
STUDY = (
    'name = "files"\nplant = "analytic"\ndesigns = ["integrated"]\ngains = ["paper"]\n'
    'cases = ["case3"]\nseed = 0\n'
)
VARY = '\n[vary.params.K_f]\ndist = "uniform"\nlow = 0.9\nhigh = 1.1\nrelative = true\n'


def _err_lines(capsys) -> list[str]:
    err = capsys.readouterr().err  # a progress bar's line ends with \r and is cleared
    return [ln.rsplit("\r", 1)[-1] for ln in err.split("\n") if ln.rsplit("\r", 1)[-1].strip()]


def one_line(capsys, argv, code, match=""):
    """The CLI in this process: exit ``code``, one line on stderr holding ``match``."""
    rc = main([str(a) for a in argv])
    lines = _err_lines(capsys)
    text = "\n".join(lines)
    assert rc == code, text
    assert len(lines) == 1, text
    assert "Traceback" not in text and "unexpected error" not in text, text
    assert match in text, text
    return text


def _cli(
    *argv, cwd: Path, env: dict | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "heli_mj.cli", *map(str, argv)],
        capture_output=True,
        text=True,
        env=env or ENV,
        cwd=cwd,
        timeout=timeout,
    )


@contextlib.contextmanager
def tmpfs(path: Path, size: str):
    """A real tmpfs of ``size`` at ``path`` (skips the test where mounting is refused)."""
    path.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip()})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def _study(tmp_path: Path, samples: int, duration: float) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(STUDY + f"duration = {duration}\nsamples = {samples}\n" + VARY)
    return path


# -- folders: never shared, never overwritten ---------------------------------------------


def test_a_folder_of_dotfiles_is_not_empty(capsys, tmp_path):
    # "`run` treats a folder holding only dotfiles (a fresh git repository, a home folder)
    # as empty and writes there"
    out = tmp_path / "repo"
    (out / ".git").mkdir(parents=True)
    (out / ".bashrc").write_text("alias x=y\n")
    one_line(
        capsys,
        ["run", "--plant", "analytic", "--duration", "0.1", "--out", out],
        2,
        "exists and is not empty",
    )
    assert sorted(p.name for p in out.iterdir()) == [".bashrc", ".git"]


@pytest.mark.parametrize("command", ["study", "compare", "lab", "paper"])
def test_no_command_writes_into_a_folder_of_other_files(capsys, tmp_path, command):
    # "`echo notes > p/summary.md; heli-mj study <study> --out p` overwrites the user's
    # `summary.md`, `study.toml` and `results.parquet`" (and compare, lab, paper alike)
    out = tmp_path / "p"
    out.mkdir()
    (out / "summary.md").write_text("notes\n")
    argv = {
        "study": ["study", _study(tmp_path, 2, 0.1)],
        "compare": ["compare", "--duration", "0.1"],
        "lab": ["lab", "--duration", "1"],
        "paper": ["paper", "--duration", "0.1", "--seeds", "1"],
    }[command]
    one_line(capsys, [*argv, "--out", out], 2, "exists and is not empty")
    assert sorted(p.name for p in out.iterdir()) == ["summary.md"]  # not even a lock file
    assert (out / "summary.md").read_text() == "notes\n"


def test_a_folder_of_one_command_is_refused_by_another(capsys, tmp_path):
    out = tmp_path / "r"
    assert (
        main(["run", "--plant", "analytic", "--duration", "0.1", "--no-plots", "--out", str(out)])
        == 0
    )
    capsys.readouterr()
    one_line(
        capsys,
        ["study", _study(tmp_path, 2, 0.1), "--out", out],
        2,
        "holds the output of 'heli-mj run'",
    )


def test_a_study_resumes_its_own_folder(capsys, tmp_path):
    """The rule keeps what worked: a study reruns (resumes) in the folder it made."""
    study = _study(tmp_path, 3, 0.1)
    out = tmp_path / "st"
    assert main(["study", str(study), "--out", str(out), "--jobs", "1"]) == 0
    assert main(["study", str(study), "--out", str(out), "--jobs", "1"]) == 0
    assert "(0 run now, 3 already stored)" in capsys.readouterr().out


_HOLD = """
import sys, time
from heli_mj.records.folders import claim_folder
claim = claim_folder(sys.argv[1], sys.argv[2], resumable=True)
print("held", flush=True)
time.sleep(60)
"""


def test_a_claimed_folder_is_refused_to_a_second_process(capsys, tmp_path):
    # "Two `heli-mj run --out X` started together both pass the folder check" -- the
    # claim is a lock that another process sees, whatever the command
    out = tmp_path / "x"
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(out), "run"], stdout=subprocess.PIPE, text=True, env=ENV
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        one_line(
            capsys,
            ["run", "--plant", "analytic", "--duration", "0.1", "--out", out],
            2,
            "another heli-mj run is writing in this folder",
        )
        one_line(
            capsys,
            ["study", _study(tmp_path, 2, 0.1), "--out", out],
            2,
            "is writing in this folder",
        )
    finally:
        holder.kill()
        holder.wait()
    assert sorted(p.name for p in out.iterdir()) == [".heli-mj.json", ".heli-mj.lock"]


def test_two_runs_started_together_on_one_folder(tmp_path):
    # "both exit 0 with only one run's files, or one fails while the other reports
    # success over its files"
    out = tmp_path / "x"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "heli_mj.cli",
                "run",
                "--plant",
                "analytic",
                "--duration",
                "0.5",
                "--seed",
                str(seed),
                "--out",
                str(out),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
            cwd=tmp_path,
        )
        for seed in (1, 2)
    ]
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(r[0] for r in results)
    assert codes == [0, 2], results
    loser = next(r for r in results if r[0] == 2)
    assert "Traceback" not in loser[2] and len(loser[2].strip().splitlines()) == 1, loser[2]
    winner_seed = (1, 2)[[r[0] for r in results].index(0)]
    config = json.loads((out / "config.json").read_text())
    assert config["config"]["seed"] == winner_seed  # the files are the winner's, whole
    assert not [p.name for p in out.iterdir() if "partial" in p.name]


# -- full disks ------------------------------------------------------------------------


def test_a_disk_that_fills_in_the_simulation_leaves_no_partial_log(tmp_path):
    # "after ENOSPC in the simulate phase a 3 MB `run.mcap.partial` is left holding the
    # disk"; "the full-disk message does not name the file"
    with tmpfs(tmp_path / "disk", "1m") as disk:
        proc = _cli(
            "run",
            "--plant",
            "analytic",
            "--duration",
            "5",
            "--no-plots",
            "--out",
            disk / "r",
            cwd=tmp_path,
            env=dict(ENV, HELI_MJ_NO_RESOURCE_CHECK="1"),
        )
        assert proc.returncode == 1, proc.stderr
        last = proc.stderr.strip().splitlines()[-1]
        assert "the disk is full" in last and "run.mcap.partial" in last, last
        assert "Traceback" not in proc.stderr
        names = sorted(p.name for p in (disk / "r").iterdir())
        assert not [n for n in names if "partial" in n or n == "run.mcap"], names
        metrics = json.loads((disk / "r" / "metrics.json").read_text())
        assert metrics["failed_in"] == "simulate" and "No space left" in metrics["error"]
        assert metrics["interrupted"] is False
        # and the size check now refuses the same run up front, with its size
        proc = _cli(
            "run",
            "--plant",
            "analytic",
            "--duration",
            "5",
            "--no-plots",
            "--out",
            disk / "r2",
            cwd=tmp_path,
        )
        assert proc.returncode == 2 and "writes about" in proc.stderr, proc.stderr


def test_a_failure_in_a_later_phase_finalises_the_run(capsys, tmp_path, monkeypatch):
    # "a failure in any phase": the MCAP closed under its final name, metrics.json says
    # what failed, the message names the file, nothing under a temporary name
    import heli_mj.jobs.run as run

    def full(*a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")  # PyAV and mcap name no file

    monkeypatch.setattr(run, "_plots", full)
    out = tmp_path / "r"
    one_line(
        capsys,
        ["run", "--plant", "analytic", "--duration", "0.2", "--out", out],
        1,
        f"the disk is full (writing {out / 'angles.png'})",
    )
    from heli_mj.records.mcap import read_summary

    info = read_summary(out / "run.mcap")
    assert not info["recovered"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["failed_in"] == "plots" and metrics["interrupted"] is False
    assert not [p.name for p in out.iterdir() if "partial" in p.name]


def test_log_runs_on_a_full_disk_are_redone_on_resume(tmp_path):
    # "`--log-runs` on a disk that fills turns runs into permanent `error` rows: the study
    # exits 0 ("ok 2, error 6") and a rerun after freeing space never redoes them"
    study = _study(tmp_path, 4, 1.0)
    out = tmp_path / "O"
    env = dict(ENV, HELI_MJ_NO_RESOURCE_CHECK="1")
    out.mkdir()
    (out / ".heli-mj.json").write_text('{"command": "study"}\n')  # the study's own folder
    with tmpfs(out / "runs", "1200k"):
        proc = _cli(
            "study", study, "--out", out, "--jobs", "1", "--log-runs", cwd=tmp_path, env=env
        )
        assert proc.returncode == 1, proc.stdout + proc.stderr
        assert "failed for lack of disk" in proc.stderr, proc.stderr
        conn = sqlite3.connect(out / "study.sqlite")
        statuses = [r[0] for r in conn.execute("SELECT status FROM runs")]
        conn.close()
        assert 0 < len(statuses) < 4 and "error" not in statuses, statuses
    # space freed (the small disk is gone): the rerun makes exactly the missing runs
    proc = _cli("study", study, "--out", out, "--jobs", "1", "--log-runs", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"({4 - len(statuses)} run now, {len(statuses)} already stored)" in proc.stdout
    assert "error 0" in proc.stdout


# -- honest sizes ------------------------------------------------------------------------

_WIDE = """
import numpy as np

class Wide:
    signal_shapes = {"big": (2000,)}

    def __init__(self, Ts):
        self.Ts = Ts
        self.rng = np.random.default_rng(0)

    def reset(self):
        pass

    def step(self, t, y, r):
        return np.array([1.5, 1.5])

    def signals(self):
        return {"big": self.rng.standard_normal(2000)}  # doubles that do not compress


def make(params, Ts):
    return Wide(Ts)
"""


@pytest.mark.parametrize(
    ("name", "argv"),
    [
        ("analytic with plots", ["--plant", "analytic", "--duration", "2"]),
        ("short, plots only", ["--plant", "analytic", "--duration", "0.05"]),
        (
            "2000-wide controller signal",
            [
                "--plant",
                "analytic",
                "--duration",
                "0.3",
                "--no-plots",
                "--controller",
                "wide.py:make",
            ],
        ),
    ],
)
def test_the_size_estimate_covers_what_a_run_writes(tmp_path, monkeypatch, name, argv):
    # "it estimates 1.32 MB for a 2 s MuJoCo run that needs 1.73 MB (plots, video and
    # controller signals are not counted; a 2 s run with a 2000-wide controller signal
    # needs about 32 MB against an estimate of 1.3 MB)". Measured here: the folder's bytes
    # against the estimate, which must cover them with at most a factor 2.5 to spare.
    # (MuJoCo with video, measured by hand: 2 s 1.74 MB against 2.5 MB, 6 s 4.35 MB against
    # 6.1 MB; docs/testing.md.)
    from heli_mj.jobs import resources

    (tmp_path / "wide.py").write_text(_WIDE)
    monkeypatch.chdir(tmp_path)
    seen: list[float] = []
    real = resources.check

    def spy(needs, out, **kw):
        seen.append(needs.disk_b)
        return real(needs, out, **kw)

    import heli_mj.jobs.run as run

    monkeypatch.setattr(run, "check_resources", spy)
    out = tmp_path / "r"
    assert main(["run", *argv, "--out", str(out)]) == 0
    used = sum(p.stat().st_size for p in out.iterdir())
    assert len(seen) == 1
    assert used <= seen[0] <= 2.5 * used, (name, used, seen[0])


# -- interrupted reports -----------------------------------------------------------------


def _stop_after(polls: int):
    count = [0]

    def stop() -> bool:
        count[0] += 1
        return count[0] > polls

    return stop


@pytest.mark.parametrize("polls", [0, 2])
def test_an_interrupted_compare_writes_nothing(tmp_path, polls):
    # "`compare` interrupted at about 1.3 s gives `unexpected error: ValueError: zero-size
    # array`; at about 1.6 s it exits 130 but writes `compare.json` and `compare.png` from
    # a truncated run without saying so"
    from heli_mj.jobs.compare import compare_plants
    from heli_mj.settings import RunConfig

    cfg = RunConfig(plant="mujoco", duration=2.0)
    out = tmp_path / "c"
    assert compare_plants(cfg, out, stop_requested=_stop_after(polls)) is None
    assert not out.exists() or not any(out.iterdir())


def test_an_interrupted_lab_rerun_keeps_the_complete_report(tmp_path):
    # "An interrupted `lab` rerun over a complete report rewrites `results.json` (16 of 18
    # rows), `lab.md` and `lab.png` with no interrupted mark"
    from heli_mj.jobs.lab import lab_report

    out = tmp_path / "lab"
    paths = lab_report(out, duration=0.5)
    before = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
    assert {"results.json", "lab.md", "lab.png"} <= set(before)
    assert lab_report(out, duration=0.5, stop_requested=_stop_after(3)) == {}
    after = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
    assert after == before
    assert paths["report"] == out / "lab.md"


# -- replays -----------------------------------------------------------------------------


def test_a_run_with_a_relative_controller_replays_from_its_copy(capsys, tmp_path, monkeypatch):
    # "Replay of a run made with a relative `--controller` fails ... 'no such file:
    # r/pid.py'"; "an edited controller file replays silently although its sha256 was
    # recorded"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pid.py").write_text((ROOT / "examples" / "controllers" / "pid.py").read_text())
    base = ["--plant", "analytic", "--duration", "0.3", "--no-plots"]
    assert main(["run", *base, "--controller", "pid.py:make", "--out", "r"]) == 0
    assert (tmp_path / "r" / "controller.py").read_bytes() == (tmp_path / "pid.py").read_bytes()
    config = json.loads((tmp_path / "r" / "config.json").read_text())
    assert config["replay"]["controller"] == "controller.py:make"
    (tmp_path / "pid.py").write_text("raise SystemExit('the original moved on')\n")
    assert main(["run", "--config", "r/config.json", "--no-plots", "--out", "r2"]) == 0
    m1, m2 = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("r", "r2"))
    for m in (m1, m2):
        m.pop("wall_s")
        m.pop("design")  # the controller's label: the spec it was loaded by
    assert m1 == m2  # the same run, bit for bit
    capsys.readouterr()
    with open(tmp_path / "r" / "controller.py", "a") as f:
        f.write("\n# edited\n")
    one_line(
        capsys, ["run", "--config", "r/config.json", "--out", "r3"], 2, "is not the one that ran"
    )
    assert not (tmp_path / "r3").exists()


# -- tampered stores ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("sql", "match"),
    [
        (
            "UPDATE runs SET rms_elev_last10_deg = 'abc' WHERE ordinal = 1",
            "rms_elev_last10_deg holds 'abc' where a number belongs",
        ),
        (
            'INSERT INTO runs (ordinal, run_id, design, gains, "case", status, config) '
            "VALUES (99, 'zzz', 'alien', 'paper', 'case3', 'ok', '{}')",
            "run zzz: design 'alien' is not one of the study's designs",
        ),
        (
            "CREATE TEMP TABLE t AS SELECT * FROM runs WHERE ordinal = 1; UPDATE t SET run_id = "
            "'copied'; INSERT INTO runs SELECT * FROM t",  # a valid row under a new run_id
            "5 runs stored for a study of 4",
        ),
        (
            "ALTER TABLE runs DROP COLUMN rms_pitch_last10_deg",
            "the runs table has no column 'rms_pitch_last10_deg'",
        ),
        (
            "UPDATE runs SET config = '{not json' WHERE ordinal = 2",
            "its config is not a JSON table",
        ),
        ("UPDATE study SET value = '{garbage' WHERE key = 'info'", "'info' of table 'study'"),
    ],
)
def test_a_tampered_store_is_one_line_naming_it(capsys, tmp_path, sql, match):
    # "A tampered store (a text metric, a foreign row, a dropped column, a garbage config)
    # gives `unexpected error: ArrowTypeError/KeyError/TypeError`, exit 1, without naming
    # the file"
    out = tmp_path / "st"
    assert main(["study", str(_study(tmp_path, 4, 0.1)), "--out", str(out), "--jobs", "1"]) == 0
    capsys.readouterr()
    conn = sqlite3.connect(out / "study.sqlite")
    conn.executescript(sql)
    conn.commit()
    conn.close()
    text = one_line(capsys, ["study", "--report", out], 2, match)
    assert str(out / "study.sqlite") in text


def test_rows_of_unknown_status_are_counted(capsys, tmp_path):
    # "rows with a NULL or unknown status silently drop out of the counts ("ok 295" of 300)"
    study = _study(tmp_path, 4, 0.1)
    out = tmp_path / "st"
    assert main(["study", str(study), "--out", str(out), "--jobs", "1"]) == 0
    conn = sqlite3.connect(out / "study.sqlite")
    conn.execute("UPDATE runs SET status = NULL WHERE ordinal = 1")
    conn.execute("UPDATE runs SET status = 'weird' WHERE ordinal = 2")
    conn.commit()
    conn.close()
    capsys.readouterr()
    assert main(["study", str(study), "--out", str(out), "--jobs", "1"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "ok " in ln)
    assert "ok 2, diverged 0, error 0, unknown status 2" in line, line


# -- inspect -----------------------------------------------------------------------------


def test_inspect_finds_a_flipped_bit_in_a_chunk(capsys, tmp_path):
    # "`inspect` reports a bit-flipped MCAP as healthy (chunk CRCs not checked)"
    from mcap.reader import make_reader

    out = tmp_path / "r"
    assert (
        main(["run", "--plant", "analytic", "--duration", "0.3", "--no-plots", "--out", str(out)])
        == 0
    )
    capsys.readouterr()
    assert main(["inspect", str(out)]) == 0
    capsys.readouterr()
    path = out / "run.mcap"
    with open(path, "rb") as f:
        index = make_reader(f).get_summary().chunk_indexes[0]
    data = bytearray(path.read_bytes())
    data[index.chunk_start_offset + index.chunk_length // 2] ^= 0x10
    path.write_bytes(bytes(data))
    rc = main(["inspect", str(path)])
    err = capsys.readouterr().err
    assert rc == 2 and "DAMAGED" in err and "chunk 1" in err, err
    assert "Traceback" not in err


def test_inspect_of_a_fifo_says_what_it_is(capsys, tmp_path):
    # "says "no such file" for a FIFO"
    fifo = tmp_path / "run.mcap"
    os.mkfifo(fifo)
    one_line(capsys, ["inspect", fifo], 2, "is a FIFO (named pipe), not an MCAP file")
    one_line(capsys, ["inspect", tmp_path / "nothing.mcap"], 2, "no such file")


def test_probe_helpers_leave_no_mount(tmp_path):
    """Plumbing: the tmpfs helper unmounts what it mounted."""
    with tmpfs(tmp_path / "m", "1m") as m:
        assert os.path.ismount(m)
    time.sleep(0.1)
    assert not os.path.ismount(tmp_path / "m")
