"""Every bad input found by the adversarial pass of issue 13, reproduced and refused.

One row per reported defect (the comment quotes it): the command exits 2 (bad input)
or 1 (the work failed), prints exactly one line on stderr that names the file or the
option and the field, and never a traceback or "unexpected error". These are
behaviour tests of the input layer (plumbing, no physics); the fuzz test beside them
(``test_fuzz.py``) generates inputs of the same families at random.
"""

from __future__ import annotations

import errno
import json
import os
import sqlite3
import stat
from pathlib import Path

import pytest

from heli_mj.cli import main

ROOT = Path(__file__).resolve().parent.parent
BASE_CONFIG = {
    "plant": "analytic",
    "case": "case3",
    "design": "integrated",
    "gains": "paper",
    "duration": 0.2,
    "seed": 0,
}
STUDY = (
    'name = "bad"\nplant = "analytic"\ndesigns = ["integrated"]\ngains = ["paper"]\n'
    'cases = ["case3"]\nduration = 0.2\n'
)


def one_line(capsys, argv, code=2, match=""):
    """Run the CLI in this process; the exit code, one line on stderr, ``match`` in it."""
    rc = main([str(a) for a in argv])
    # a progress bar ends with a carriage return and is cleared: the terminal shows what
    # follows the last one on each line
    err = "\n".join(ln.rsplit("\r", 1)[-1] for ln in capsys.readouterr().err.split("\n"))
    lines = [ln for ln in err.splitlines() if ln.strip()]
    err = err.strip()
    assert rc == code, err
    assert len(lines) == 1, err
    assert "Traceback" not in err and "unexpected error" not in err, err
    assert match in err, err
    return err


def _gains(tmp_path: Path, **change) -> Path:
    from heli_mj_controllers.gains import corrected_gains

    d = corrected_gains("integrated").to_dict()
    d.update(change)
    path = tmp_path / "g.json"
    path.write_text(json.dumps(d))
    return path


def _config(tmp_path: Path, **change) -> Path:
    path = tmp_path / "replay.json"
    path.write_text(json.dumps({**BASE_CONFIG, **change}))
    return path


def _study(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(STUDY + text)
    return path


# -- command-line arguments -------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        # "`--duration 1e12` asks for 28 PiB"
        (["run", "--duration", "1e12"], "duration: must be <= 86400"),
        (["run", "--duration", "inf"], "--duration"),
        # "`--lambda nan`"
        (["synth", "--lambda", "nan"], "--lambda"),
        (["synth", "--lambda", "1e308"], "--lambda"),
        # "a MuJoCo compile error from `--set J_p=1e-7` on two lines"
        (["run", "--plant", "mujoco", "--set", "J_p=1e-7"], "the inertias J_eps, J_p, J_lambda"),
        (["run", "--set", "J_p=1e-7", "--set", "J_p=2e-7"], "--set J_p: given twice"),
        # "overflow values (1e308, inf) that pass validation"
        (["run", "--set", "K_f=1e308"], "HeliParams.K_f: must be <= 100"),
        (["run", "--set", "K_f=inf"], "--set K_f: expected a finite number"),
        (["run", "--set", "K_f=true"], "--set K_f: expected a number"),
        # "`--out \"\"` writing into the current folder"
        (["run", "--out", ""], "--out: expected a folder, got an empty string"),
        # "an initial pose of 720 deg clamped to the stop as if it were 31.75"
        (["run", "--x0-deg", "720,0,0,0"], "x0_deg: the pose (720, 0) deg is past the stops"),
        (["run", "--x0-deg", "0,-40"], "past the stops"),
    ],
)
def test_bad_arguments(capsys, tmp_path, monkeypatch, argv, match):
    monkeypatch.chdir(tmp_path)
    one_line(
        capsys,
        argv + ([] if "--out" in argv or argv[0] == "synth" else ["--out", tmp_path / "o"]),
        2,
        match,
    )
    assert not (tmp_path / "o").exists()  # refused before anything is written


def test_out_onto_a_file_is_refused(capsys, tmp_path):
    # "`--out` onto a file"
    (tmp_path / "f").write_text("x")
    one_line(
        capsys,
        ["run", "--duration", "0.1", "--out", tmp_path / "f"],
        2,
        "exists and is not a folder",
    )
    one_line(
        capsys,
        ["run", "--duration", "0.1", "--out", tmp_path / "f" / "sub"],
        2,
        "cannot write there",
    )


def test_a_reused_run_folder_is_refused(capsys, tmp_path):
    # "a reused `--out` mixing one run's MCAP and video with another run's metrics"
    out = tmp_path / "run"
    assert main(["run", "--duration", "0.1", "--out", str(out)]) == 0
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    capsys.readouterr()
    one_line(capsys, ["run", "--duration", "0.2", "--out", out], 2, "exists and is not empty")
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_out_folder_is_refused(capsys, tmp_path):
    # "a read-only place"
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        one_line(capsys, ["run", "--duration", "0.1", "--out", ro / "run"], 2, "cannot write")
    finally:
        ro.chmod(stat.S_IRWXU)


@pytest.mark.parametrize(
    ("err", "code", "match"),
    [
        (errno.ENOSPC, 1, "the disk is full"),  # "a full disk"
        (errno.EROFS, 2, "cannot write"),  # "a read-only place" (as any user)
    ],
)
def test_a_full_disk_or_read_only_file_system_is_one_line(
    capsys, tmp_path, monkeypatch, err, code, match
):
    """Plumbing: the OS error is injected where the run writes its files."""
    import heli_mj.records.files as files

    real = files.os.replace

    def failing_replace(src, dst):
        if str(dst).endswith("metrics.json"):
            raise OSError(err, os.strerror(err), str(dst))
        return real(src, dst)

    monkeypatch.setattr(files.os, "replace", failing_replace)
    out = tmp_path / "run"
    one_line(capsys, ["run", "--duration", "0.1", "--out", out], code, match)
    # what was open is closed and readable; no temporary file is left
    from mcap.reader import make_reader

    with open(out / "run.mcap", "rb") as f:
        assert make_reader(f).get_summary() is not None
    assert not [p.name for p in out.iterdir() if p.name.endswith(".partial")]


def test_a_run_bigger_than_the_memory_is_refused_with_its_size(capsys, tmp_path, monkeypatch):
    # "No bounds: ... prints nothing while memory grows until the machine kills it"
    from heli_mj.jobs import resources

    monkeypatch.setattr(resources, "available_memory_b", lambda: 8e9)
    err = one_line(
        capsys, ["run", "--duration", "20000", "--out", tmp_path / "o"], 2, "needs about"
    )
    assert "20,000,000 periods" in err and "8 GB is available" in err
    assert "HELI_MJ_NO_RESOURCE_CHECK=1" in err and "--duration" in err
    assert not (tmp_path / "o").exists()
    monkeypatch.setattr(resources, "free_disk_b", lambda path: 1e6)
    err = one_line(capsys, ["run", "--duration", "100", "--out", tmp_path / "o"], 2, "writes about")
    assert "1 MB free" in err


def test_resource_needs_scale_with_the_run():
    """The estimate (independent of the check): linear in periods, doubled by the overlay."""
    from heli_mj.jobs.resources import (
        BASE_MEMORY_B,
        MCAP_PER_PERIOD_B,
        MEMORY_PER_PERIOD_B,
        RUN_FILES_B,
        run_needs,
        study_needs,
    )

    one = run_needs(20.0, 1e-3)
    assert one.memory_b == pytest.approx(BASE_MEMORY_B + 20_000 * MEMORY_PER_PERIOD_B)
    assert one.disk_b == pytest.approx(20_000 * MCAP_PER_PERIOD_B + RUN_FILES_B)
    two = run_needs(20.0, 1e-3, runs_in_memory=2)
    assert two.memory_b - BASE_MEMORY_B == pytest.approx(2 * (one.memory_b - BASE_MEMORY_B))
    s = study_needs(1000, 20.0, 1e-3, workers=4, log_runs=True)
    assert s.disk_b > 1000 * one.disk_b and s.memory_b > 4 * one.memory_b


# -- gains files ------------------------------------------------------------------------


def test_gains_that_are_not_a_file_of_numbers(capsys, tmp_path):
    # "a directory or binary bytes as a gains file"
    d = tmp_path / "dir.json"
    d.mkdir()
    one_line(capsys, ["run", "--gains", d, "--out", tmp_path / "o"], 2, "is a folder")
    b = tmp_path / "bin.json"
    b.write_bytes(bytes(range(256)) * 4)
    one_line(capsys, ["run", "--gains", b, "--out", tmp_path / "o"], 2, "not UTF-8")
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)  # "a FIFO ... given as a file hangs"
    one_line(capsys, ["run", "--gains", fifo, "--out", tmp_path / "o"], 2, "not a regular file")
    # "2,000-deep nesting"
    deep = tmp_path / "deep.json"
    deep.write_text('{"Kx": ' + "[" * 2000 + "]" * 2000 + "}")
    one_line(capsys, ["run", "--gains", deep, "--out", tmp_path / "o"], 2, "nested deeper")
    # "gains scalars as strings"
    one_line(
        capsys,
        ["run", "--gains", _gains(tmp_path, phi="1.0"), "--out", tmp_path / "o"],
        2,
        "phi: must be a number, got the string '1.0'",
    )
    one_line(
        capsys,
        ["run", "--gains", _gains(tmp_path, theta0=True), "--out", tmp_path / "o"],
        2,
        "theta0: must be a number, got true (a boolean)",
    )
    one_line(
        capsys,
        ["run", "--gains", _gains(tmp_path, sigma=1e308), "--out", tmp_path / "o"],
        2,
        "sigma",
    )


def test_dev_zero_as_a_file_is_refused(capsys, tmp_path):
    # "`/dev/zero` given as a file ... reads until memory runs out"
    one_line(
        capsys, ["run", "--case", "/dev/zero", "--out", tmp_path / "o"], 2, "not a regular file"
    )
    one_line(
        capsys, ["run", "--config", "/dev/zero", "--out", tmp_path / "o"], 2, "not a regular file"
    )
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(64 << 20)  # sparse: 64 MiB of zeros
    one_line(
        capsys,
        ["run", "--case", big, "--out", tmp_path / "o"],
        2,
        "67108864 bytes is too large for a scenario file",
    )


# -- scenario files ---------------------------------------------------------------------

FAULT = 'name = "x"\n[[fault]]\nmotor = "front"\nkind = "drift"\n'


@pytest.mark.parametrize(
    ("body", "match"),
    [
        (
            "onset = 0.0\nend = 1.0\ncoeffs = [1e308, 0, 0]\n",
            "fault[1].coeffs[1]: must be a finite",
        ),
        ("onset = 0.0\nend = 1.0\ncoeffs = [nan, 0, 0]\n", "fault[1].coeffs[1]: must be a finite"),
        (
            "onset = true\nend = 1.0\ncoeffs = [1, 0, 0]\n",
            "fault[1].onset: must be a number, got true",
        ),
        ('onset = "0"\nend = 1.0\ncoeffs = [1, 0, 0]\n', "got the string '0'"),
        (
            "onset = 0.0\nend = 1.0\ncoeffs = [1, 0, 0]\nx = " + "[" * 2000 + "]" * 2000 + "\n",
            "nested deeper",
        ),
    ],
)
def test_bad_scenario_values(capsys, tmp_path, body, match):
    path = tmp_path / "f.toml"
    path.write_text(FAULT + body)
    err = one_line(capsys, ["run", "--case", path, "--out", tmp_path / "o"], 2, match)
    assert "f.toml" in err


# -- replay configurations --------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "match"),
    [
        # "`fault_shift_s = -100` in a replay config"
        ({"fault_shift_s": -100}, "fault_shift_s: shift by -100.0 s moves onset 0.0 s below 0"),
        # "`true` taken as 1.0 for K_f (twice nominal)"
        ({"plant_params": {"K_f": True}}, "plant_params.K_f: must be a number, got true"),
        ({"plant_params": {"K_f": "0.5"}}, "plant_params.K_f: must be a number, got the string"),
        ({"x0_deg": [720, 0, 0, 0]}, "x0_deg: the pose (720, 0) deg is past the stops"),
        ({"noise_std": 1e308}, "noise_std: must be <= 10"),
        ({"seed": True}, "seed: must be an integer, got true"),
        ({"duration": float("inf")}, "duration"),
    ],
)
def test_bad_replay_configs(capsys, tmp_path, change, match):
    path = _config(tmp_path, **change)
    err = one_line(capsys, ["run", "--config", path, "--out", tmp_path / "o"], 2, match)
    assert "replay.json" in err


# -- study files ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "match"),
    [
        # "`samples = 1000000000` ... prints nothing while memory grows"
        (
            'samples = 1000000000\n[vary.noise_std]\ndist = "uniform"\nlow = 0.0\nhigh = 0.01\n',
            "1000000000 runs is more than the limit of 1000000",
        ),
        # "a 3000 x 3000 grid"
        (
            "[vary.params.K_f]\nstart = 0.9\nstop = 1.1\nnum = 3000\n"
            "[vary.params.J_eps]\nstart = 0.9\nstop = 1.1\nnum = 3000\n",
            "9000000 runs",
        ),
        # "one study variable spelled two ways ([vary.params.K_f] and [vary.\"params.K_f\"])"
        (
            '[vary.params.K_f]\nvalues = [1.0]\n[vary."params.K_f"]\nvalues = [1.1]\n',
            "one canonical name per variable",
        ),
        ("[vary.params.K_f]\nvalues = [1e308]\n", "must be a finite number of magnitude"),
        ("[vary.params.K_f]\nvalues = [true]\n", "got true (a boolean)"),
        ('samples = 2\n[vary.params.K_f]\ndist = "uniform"\nlow = 0.5\nhigh = inf\n', "high"),
        ("[report]\nsuccess_deg = 1e308\n", "report.success_deg"),
    ],
)
def test_bad_study_files(capsys, tmp_path, text, match):
    one_line(capsys, ["study", _study(tmp_path, text), "--out", tmp_path / "o"], 2, match)
    assert not (tmp_path / "o").exists()


def test_a_study_with_no_successful_run_exits_1(capsys, tmp_path):
    # "a study whose every run failed exiting 0"
    ctl = tmp_path / "nan_controller.py"
    ctl.write_text(
        "import numpy as np\n\n\nclass NaN:\n    Ts = 1e-3\n\n"
        "    def reset(self):\n        pass\n\n"
        "    def step(self, t, y, r):\n        return np.full(2, np.nan)\n\n\n"
        "def make(gains=None):\n    return NaN()\n"
    )
    path = tmp_path / "s.toml"
    path.write_text(
        'name = "all-fail"\nplant = "analytic"\ncontrollers = ["nan_controller.py:make"]'
        '\ncases = ["case3"]\nduration = 0.2\n[vary.noise_std]\nvalues = [0.001, 0.002]\n'
    )
    rc = main(["study", str(path), "--out", str(tmp_path / "o"), "--jobs", "1"])
    out, err = capsys.readouterr()
    assert rc == 1, err
    assert "no run of all-fail succeeded" in err and "Traceback" not in err, err


def test_a_folder_with_a_foreign_sqlite_file_is_not_adopted(capsys, tmp_path):
    # "a folder holding a foreign SQLite file adopted as a store"
    out = tmp_path / "o"
    out.mkdir()
    with sqlite3.connect(out / "study.sqlite") as db:
        db.execute("CREATE TABLE photos (id INTEGER PRIMARY KEY, name TEXT)")
        db.execute("INSERT INTO photos (name) VALUES ('holiday')")
    before = (out / "study.sqlite").read_bytes()
    one_line(capsys, ["study", _study(tmp_path, ""), "--out", out], 2, "not a heli-mj study store")
    assert (out / "study.sqlite").read_bytes() == before
