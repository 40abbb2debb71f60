"""Studies: file validation, samples, run ids, kill-safe resume, executors and the report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.stores import stored_runs as _count

from heli_mj.cli import main
from heli_mj.jobs import study as st
from heli_mj.jobs.experiment import RunConfig
from heli_mj.jobs.study import (
    TIMING_FIELDS,
    Store,
    Study,
    StudyError,
    load_study,
    run_id,
    run_study,
)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "studies"

# 3 grid values x 2 random draws x 2 designs = 12 runs of 2 s (paper gains: no synthesis).
SMALL = """
name = "small"
plant = "analytic"
designs = ["integrated", "nominal"]
gains = ["paper"]
cases = ["case3"]
duration = 2.0
seed = 3
samples = 2

[vary.params.K_f]
values = [0.9, 1.0, 1.1]
relative = true

[vary.noise_std]
dist = "uniform"
low = 0.0005
high = 0.002
"""

# 400 runs of 10 s: long enough (a few seconds) to be killed mid-way.
KILLABLE = """
name = "killable"
plant = "analytic"
designs = ["integrated"]
gains = ["paper"]
cases = ["case3"]
duration = 10.0
seed = 7
samples = 400

[vary.params.K_f]
dist = "uniform"
low = 0.8
high = 1.2
relative = true
"""


def _write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _rows(out: Path) -> list[dict]:
    with Store.open_existing(out) as store:
        return [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in store.rows()]


# -- samples and run ids -------------------------------------------------------------


def test_grid_and_random_samples(tmp_path):
    study = load_study(_write(tmp_path, SMALL))
    assert study.n_samples == 6 and study.n_runs == 12
    runs = study.runs()
    assert len(runs) == 12 and [r.ordinal for r in runs] == list(range(12))
    samples = study.sample_values()
    # Grid values in file order, each with the same two draws and the same noise seeds.
    assert [v["params.K_f"] for _, v in samples] == [0.9, 0.9, 1.0, 1.0, 1.1, 1.1]
    noise = [v["noise_std"] for _, v in samples]
    assert noise[0:2] == noise[2:4] == noise[4:6] and noise[0] != noise[1]
    assert all(0.0005 <= x <= 0.002 for x in noise)
    seeds = {r.sample: r.seed for r in runs}
    assert seeds[0] == seeds[2] == seeds[4] != seeds[1]
    # The plant sees the multiplier times nominal; the controller keeps its design.
    assert runs[0].config["plant_params"]["K_f"] == pytest.approx(0.45)
    assert runs[0].config["noise_std"] == noise[0]
    # Same seed: same draws; another seed: other draws; another variable does not move them.
    again = load_study(_write(tmp_path, SMALL, "again.toml"))
    assert [r.config for r in again.runs()] == [r.config for r in runs]
    other = load_study(_write(tmp_path, SMALL.replace("seed = 3", "seed = 4"), "other.toml"))
    assert [v["noise_std"] for _, v in other.sample_values()] != noise
    more = load_study(
        _write(
            tmp_path,
            SMALL + '\n[vary.fault.scale]\ndist = "uniform"\nlow = 0.5\nhigh = 1.5\n',
            "more.toml",
        )
    )
    assert [v["noise_std"] for _, v in more.sample_values()] == noise


def test_distributions_and_log_grid():
    d = {
        "plant": "analytic",
        "designs": ["integrated"],
        "gains": ["paper"],
        "cases": ["case1"],
        "samples": 500,
        "vary": {
            "x0": {"pitch_deg": {"dist": "normal", "mean": 10.0, "std": 2.0}},
            "noise_std": {"dist": "loguniform", "low": 1e-4, "high": 1e-2},
            "fault": {"scale": {"start": 0.1, "stop": 10.0, "num": 3, "log": True}},
        },
    }
    study = Study.from_dict(d)
    values = study.sample_values()
    assert len(values) == 1500
    noise = np.array([v["noise_std"] for _, v in values[:500]])
    assert noise.min() >= 1e-4 and noise.max() <= 1e-2
    assert abs(np.median(np.log10(noise)) + 3.0) < 0.15  # log-uniform: median at 1e-3
    pitch = np.array([v["x0.pitch_deg"] for _, v in values[:500]])
    assert abs(pitch.mean() - 10.0) < 0.3 and abs(pitch.std() - 2.0) < 0.3
    assert sorted({v["fault.scale"] for _, v in values}) == pytest.approx([0.1, 1.0, 10.0])
    run = study.runs()[0]
    assert run.config["x0_deg"][1] == values[0][1]["x0.pitch_deg"]


def test_run_id_stable_and_input_dependent(tmp_path):
    study = load_study(_write(tmp_path, SMALL))
    ids = [r.run_id for r in study.runs()]
    assert len(set(ids)) == len(ids)
    assert all(len(i) == 16 and int(i, 16) >= 0 for i in ids)
    cfg = study.runs()[0].config
    assert run_id(cfg) == ids[0]
    assert run_id(dict(reversed(list(cfg.items())))) == ids[0]  # key order does not matter
    assert run_id(RunConfig.from_dict(cfg).to_dict()) == ids[0]
    for change in (
        {"seed": cfg["seed"] + 1},
        {"duration": 2.5},
        {"design": "separated"},
        {"plant_params": {"K_f": 0.46}},
        {"noise_std": 0.003},
    ):
        assert run_id({**cfg, **change}) != ids[0], change
    # A gains file enters by its content, not by where it lies.
    from heli_mj_controllers.gains import paper_gains

    ids_by_place = []
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        paper_gains().save(tmp_path / sub / "g.json")
        text = SMALL.replace('gains = ["paper"]', 'gains = ["g.json"]')
        ids_by_place.append([r.run_id for r in load_study(_write(tmp_path / sub, text)).runs()])
    assert ids_by_place[0] == ids_by_place[1]
    assert ids_by_place[0] != ids


def test_examples_parse():
    counts = {}
    for path in sorted(EXAMPLES.glob("*.toml")):
        counts[path.stem] = load_study(path).n_runs
    assert counts == {
        "controllers-case3": 40,
        "fault-magnitude-command-limit": 297,
        "fault-magnitude-onset": 297,
        "mismatch-monte-carlo": 80,
        "realism": 160,
        "trento-uncertainty": 36,
        "thrust-inertia-grid": 351,
        "uncertainty-box": 120,
    }


# -- bad study files -----------------------------------------------------------------

BASE = 'plant = "analytic"\ndesigns = ["integrated"]\ngains = ["paper"]\ncases = ["case3"]\n'


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (BASE + 'desings = ["nominal"]\n', "desings: unknown key (allowed: name, description"),
        (
            BASE + "[vary.params.K_x]\nvalues = [1.0]\n",
            "vary.params.K_x: unknown variable; valid: params.J_eps",
        ),
        (
            BASE + '[vary.noise_std]\ndist = "gauss"\nlow = 0\nhigh = 1\n',
            "vary.noise_std.dist: must be one of 'uniform', 'normal' or 'loguniform', got the string 'gauss'",
        ),
        (
            BASE + 'samples = 3\n[vary.noise_std]\ndist = "uniform"\nlow = 0.01\nhigh = 0.001\n',
            "uniform needs low < high",
        ),
        (
            BASE + 'samples = 3\n[vary.noise_std]\ndist = "uniform"\nlow = 0.0\n',
            "uniform needs low and high (missing: high)",
        ),
        (
            BASE + 'samples = 3\n[vary.noise_std]\ndist = "normal"\nmean = 0.001\nstd = 0\n',
            "vary.noise_std.std: expected a positive number",
        ),
        (
            BASE + "[vary.params.K_f]\nstart = 0.4\nstop = 0.6\nnum = 0\n",
            "vary.params.K_f.num: must be >= 1, got 0",
        ),
        (BASE + "[vary.params.K_f]\nstart = 0.4\nstop = 0.6\n", "start/stop/num: missing num"),
        (
            BASE + '[vary.params.K_f]\nvalues = [0.4]\ndist = "uniform"\n',
            "give exactly one of values",
        ),
        (BASE + "[vary.params.K_f]\nvalues = [0.4, 0.4]\n", "duplicate values"),
        (
            BASE + "[vary.params.K_f]\nvalues = [-0.4]\n",
            "vary.params.K_f: HeliParams.K_f: must be > 0.0, got -0.4",
        ),
        (
            BASE + '[vary.params.K_f]\nvalues = ["big"]\n',
            "vary.params.K_f.values[1]: must be a number, got the string 'big'",
        ),
        (BASE + "[vary.fault.onset_shift]\nvalues = [-1.0]\n", "below 0"),
        (
            BASE + '[vary.noise_std]\ndist = "uniform"\nlow = 0\nhigh = 1\n',
            "samples: missing: random variables need samples = N",
        ),
        ('designs = ["integrated"]\ncases = ["case3"]\n', "plant: missing"),
        ('plant = "analytic"\ndesigns = ["integrated"]\n', "cases: missing"),
        (BASE + 'duration = "20"\n', "duration: must be a number, got the string '20'"),
        (BASE + "seed = 1.5\n", "seed: must be an integer, got 1.5"),
        (BASE + "samples = 0\n", "samples: must be >= 1, got 0"),
        (BASE + "[base]\nnoise_std = -1\n", "base.noise_std: must be >= 0.0, got -1"),
        (BASE + "[base]\nspeed = 2\n", "base.speed: unknown key (allowed: dt_control"),
        (
            BASE + "[vary.mismatch.motor_lag_s]\nvalues = [0.01]\n",
            'vary.mismatch.motor_lag_s: mismatch options need plant = "mujoco"',
        ),
        (
            BASE + "[base.mismatch]\nmotor_lag_s = 0.01\n",
            'base.mismatch: mismatch options need plant = "mujoco"',
        ),
        (
            BASE.replace('"analytic"', '"mujoco"') + "[vary.mismatch.lag]\nvalues = [0.01]\n",
            "vary.mismatch.lag: unknown variable; valid: params.J_eps",
        ),
        (
            BASE.replace('"analytic"', '"mujoco"')
            + "[vary.mismatch.motor_lag_s]\nvalues = [-1.0]\n",
            "Mismatch.motor_lag_s: must be >= 0.0, got -1.0",
        ),
        (BASE.replace('"analytic"', '"rig"'), "plant: must be one of 'analytic' or 'mujoco'"),
        (
            BASE.replace('["integrated"]', '["best"]'),
            "designs[1]: must be one of 'nominal', 'separated' or 'integrated', got the string 'best'",
        ),
        (BASE.replace('["paper"]', '["fancy"]'), "gains: unknown gain source 'fancy'"),
        (BASE.replace('["paper"]', '["missing.json"]'), "gains file 'missing.json' not found"),
        (
            BASE.replace('["integrated"]', '["separated"]'),
            "prints no gains for the separated design",
        ),
        (BASE.replace('["case3"]', '["case9"]'), "cases: unknown case 'case9'"),
        (BASE.replace('["case3"]', '["missing.toml"]'), "missing.toml: scenario file not found"),
        (
            BASE + '[vary.params.K_f]\nvalues = [1.0]\n[report]\nmap = ["params.K_f", "seed"]\n',
            "'seed' is not a varied quantity of this study",
        ),
        (BASE + '[report]\nmetric = "speed"\n', "report.metric: unknown metric 'speed'"),
        # issue 18: map and an empty maps were accepted silently (only a non-empty maps was caught)
        (
            BASE + "[vary.params.K_f]\nvalues = [1.0, 2.0]\n[vary.params.J_eps]\nvalues = [1.0]\n"
            '[report]\nmap = ["params.K_f", "params.J_eps"]\nmaps = []\n',
            "report: give map = [x, y] or maps = [[x, y], ...], not both",
        ),
        (BASE + "duration = \n", "TOML syntax error"),
    ],
)
def test_bad_study_file_one_line(tmp_path, capsys, text, match):
    path = _write(tmp_path, text)
    with pytest.raises(StudyError) as info:
        load_study(path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and match in msg and str(path) in msg, msg
    # The same line on the command line, exit 2, no traceback.
    assert main(["study", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err and "Traceback" not in err, err


def test_changed_study_file_is_refused_on_resume(tmp_path, capsys):
    path = _write(tmp_path, SMALL)
    out = tmp_path / "out"
    first = run_study(load_study(path), out, jobs=1)
    assert first.complete and first.ran == 12
    # Name and report options do not change results: it resumes and runs nothing.
    renamed = SMALL.replace('name = "small"', 'name = "renamed"') + "\n[report]\nworst = 2\n"
    again = run_study(load_study(_write(tmp_path, renamed)), out, jobs=1)
    assert (again.ran, again.resumed, again.stored) == (0, 12, 12)
    changed = _write(tmp_path, SMALL.replace("[0.9, 1.0, 1.1]", "[0.9, 1.0, 1.2]"))
    with pytest.raises(StudyError, match="different study.*use a new --out or restore"):
        run_study(load_study(changed), out, jobs=1)
    assert main(["study", str(changed), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "new --out" in err, err
    assert _count(out / "study.sqlite") == 12


# -- executors, kill safety ------------------------------------------------------


def test_process_pool_and_dask_give_identical_rows(tmp_path):
    pytest.importorskip("distributed")
    study = load_study(_write(tmp_path, SMALL))
    results = {}
    for name, kw in (
        ("inproc", {"jobs": 1}),
        ("pool", {"jobs": 2, "batch": 5}),
        ("dask", {"jobs": 2, "scheduler": "local"}),
    ):
        r = run_study(study, tmp_path / name, **kw)
        assert r.complete and r.ran == 12 and not r.interrupted, (name, r)
        results[name] = _rows(tmp_path / name)
    assert "LocalCluster" in r.executor
    assert results["pool"] == results["inproc"]
    assert results["dask"] == results["inproc"]
    statuses = {row["status"] for row in results["inproc"]}
    assert statuses <= {"ok", "diverged"}


def _start(study_file: Path, out: Path, jobs: int = 2) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "heli_mj.cli",
            "study",
            str(study_file),
            "--out",
            str(out),
            "--jobs",
            str(jobs),
        ],
        cwd=study_file.parent,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _wait_rows(proc: subprocess.Popen, db: Path, at_least: int, timeout: float = 60.0) -> int:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        n = _count(db)
        if n >= at_least:
            return n
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.01)
    raise AssertionError(f"no {at_least} rows after {timeout} s")


def _reap(proc: subprocess.Popen) -> None:
    with_group = proc.pid
    try:
        os.killpg(with_group, signal.SIGKILL)  # the study's own orphaned workers, if any
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


def test_sigkill_mid_way_then_resume_equals_uninterrupted(tmp_path):
    path = _write(tmp_path, KILLABLE)
    out = tmp_path / "killed"
    db = out / "study.sqlite"
    proc = _start(path, out)
    try:
        _wait_rows(proc, db, 1)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        _reap(proc)
    stored = _count(db)
    assert 0 < stored < 400, stored
    with Store.open_existing(out) as s:
        before = {r["run_id"]: r["finished_at"] for r in s.rows()}
    proc = _start(path, out)
    try:
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        _reap(proc)
    assert proc.returncode == 0, stderr
    assert f"{400 - stored} run now, {stored} already stored" in stdout, stdout
    with Store.open_existing(out) as s:
        after = s.rows()
    ids = [r["run_id"] for r in after]
    assert len(ids) == len(set(ids)) == 400
    assert {r["run_id"]: r["finished_at"] for r in after if r["run_id"] in before} == before
    reference = run_study(load_study(path), tmp_path / "reference", jobs=1)
    assert reference.complete
    assert _rows(out) == _rows(tmp_path / "reference")


def test_a_study_with_user_controllers_resumes_after_kill_9(tmp_path):
    """Issue 7: the example controllers beside a built-in design, killed and resumed,
    give the rows of an uninterrupted study and a summary that ranks every arm."""
    ctl = Path(__file__).resolve().parent.parent / "examples" / "controllers"
    text = (
        f'name = "mixed"\nplant = "analytic"\ndesigns = ["integrated"]\n'
        f'controllers = ["{ctl / "pid.py"}:make", "{ctl / "lqr.py"}:make"]\n'
        f'gains = ["corrected"]\ncases = ["case3"]\nduration = 4.0\nseed = 5\n'
        f'samples = 30\n[vary.noise_std]\ndist = "uniform"\nlow = 0.0005\n'
        f"high = 0.002\n"
    )
    path = _write(tmp_path, text)
    out = tmp_path / "killed"
    db = out / "study.sqlite"
    proc = _start(path, out)
    try:
        _wait_rows(proc, db, 1, timeout=120)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        _reap(proc)
    stored = _count(db)
    assert 0 < stored < 90, stored
    proc = _start(path, out)
    try:
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        _reap(proc)
    assert proc.returncode == 0, stderr
    assert f"{90 - stored} run now, {stored} already stored" in stdout, stdout
    reference = run_study(load_study(path), tmp_path / "reference", jobs=1)
    assert reference.complete
    assert _rows(out) == _rows(tmp_path / "reference")
    summary = (out / "summary.md").read_text()
    ranking = summary.split("## Ranking", 1)[1].split("##", 1)[0]
    for arm in ("integrated", "pid.py:make", "lqr.py:make"):
        assert f"| {arm} |" in ranking, ranking


def test_sigterm_stores_finished_runs_and_says_how_to_resume(tmp_path):
    path = _write(tmp_path, KILLABLE)
    out = tmp_path / "terminated"
    proc = _start(path, out, jobs=1)
    try:
        _wait_rows(proc, out / "study.sqlite", 1)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        _reap(proc)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    last = stderr.strip().splitlines()[-1]
    stored = _count(out / "study.sqlite")
    assert f"interrupted by SIGTERM: {stored} of 400 runs stored" in last
    assert "rerun the same command to resume" in last
    assert 0 < stored < 400


# -- report --------------------------------------------------------------------------


def test_report_rebuilds_without_rerunning(tmp_path, monkeypatch, capsys):
    path = _write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out), "--jobs", "1"]) == 0
    summary = (out / "summary.md").read_text()
    for f in (
        "summary.md",
        "distributions.png",
        "map_params.K_f__noise_std.png",
        "results.parquet",
    ):
        assert (out / f).stat().st_size > 0, f
        (out / f).unlink()

    def boom(*a, **k):
        raise AssertionError("the report must not run anything")

    from heli_mj.jobs.study import executors, runner

    monkeypatch.setattr(executors, "run_batch", boom)
    monkeypatch.setattr(executors, "run_one", boom)
    monkeypatch.setattr(runner, "run_study", boom)
    monkeypatch.setattr(st, "run_study", boom)
    assert main(["study", "--report", str(out)]) == 0
    assert (out / "summary.md").read_text() == summary
    assert (out / "map_params.K_f__noise_std.png").is_file()
    assert "| integrated | paper | case3 | 6 |" in summary
    assert "heli-mj run --config" in summary
    import pyarrow.parquet as pq

    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == 12 and "params.K_f" in table.column_names
    assert table.column("ordinal").to_pylist() == list(range(12))
    assert main(["study", "--report", str(tmp_path / "nothing")]) == 2
    assert "no study results here" in capsys.readouterr().err


def test_failed_runs_are_rows_not_crashes(tmp_path):
    text = BASE + (
        'duration = 0.5\nsamples = 30\n[vary.params.K_f]\ndist = "normal"\nmean = 0.5\nstd = 0.5\n'
    )
    out = tmp_path / "out"
    r = run_study(load_study(_write(tmp_path, text)), out, jobs=1)
    assert r.complete and r.status["error"] > 0 and r.status["ok"] > 0
    rows = _rows(out)
    errors = [x for x in rows if x["status"] == "error"]
    assert all("HeliParams.K_f: must be > 0.0" in x["error"] for x in errors)
    assert all(x["params.K_f"] <= 0 for x in errors)
    assert all(len(x["error"].splitlines()) == 1 for x in errors)
    from heli_mj.jobs.study.report import write_report

    assert "## Errors" in write_report(out)["summary"].read_text()


def test_replay_command_reproduces_the_run(tmp_path):
    import shlex

    from heli_mj.jobs.experiment import run_experiment
    from heli_mj.jobs.study.summary import replay_command

    cfg = RunConfig(
        plant="analytic",
        case="case3",
        design="integrated",
        gains="paper",
        duration=0.5,
        seed=12345,
        plant_params={"K_f": 0.45},
        fault_scale=1.5,
        noise_std=0.002,
        x0_deg=(20.0, -10.0, 0.0, 0.0),
    )
    cfg_path = tmp_path / "run.json"
    cfg_path.write_text(json.dumps(cfg.to_dict()))
    argv = shlex.split(replay_command("abc", cfg_path))
    assert argv[:3] == ["heli-mj", "run", "--config"]
    argv[argv.index("--out") + 1] = str(tmp_path / "r")
    # The exact replay: the same metrics as the study's own run of this configuration.
    ref = run_experiment(RunConfig.from_dict(cfg.to_dict())).metrics
    assert main([*argv[1:], "--no-video"]) == 0
    got = json.loads((tmp_path / "r" / "metrics.json").read_text())
    for k in ("rms_elev_last10_deg", "rms_pitch_last10_deg", "fe_rms_V"):
        assert got[k] == pytest.approx(ref[k], abs=1e-9)


def test_example_study_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "grid"
    assert (
        main(
            ["study", str(EXAMPLES / "thrust-inertia-grid.toml"), "--out", str(out), "--jobs", "2"]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "351 runs (351 run now, 0 already stored)" in text
    assert "integrated:" in text and "% success" in text
    assert (out / "map_params.K_f__params.J_eps.png").stat().st_size > 10_000
    summary = (out / "summary.md").read_text()
    assert "![map_params.K_f__params.J_eps](map_params.K_f__params.J_eps.png)" in summary
    assert "heli-mj run --config " in summary


def test_mujoco_study(tmp_path):
    text = (
        'plant = "mujoco"\ndesigns = ["integrated"]\ngains = ["paper"]\ncases = ["case3"]\n'
        "duration = 0.3\n[vary.mismatch.motor_lag_s]\nvalues = [0.0, 0.02]\n"
        "[vary.params.J_p]\nvalues = [1.0, 1.2]\nrelative = true\n"
    )
    out = tmp_path / "mj"
    r = run_study(load_study(_write(tmp_path, text)), out, jobs=1)
    assert r.complete and r.status["ok"] == 4, r
    rows = _rows(out)
    cfg = json.loads(rows[-1]["config"])
    assert cfg["mismatch"] == {"motor_lag_s": 0.02} and cfg["plant"] == "mujoco"
    assert cfg["plant_params"]["J_p"] == pytest.approx(1.2 * 0.0364)
    from heli_mj.jobs.study.report import write_report

    summary = write_report(out)["summary"].read_text()
    assert "heli-mj run --config " in summary
    replays = sorted((out / "replay").glob("*.json"))
    assert replays and any(
        json.loads(p.read_text())["mismatch"] == {"motor_lag_s": 0.02} for p in replays
    )


def test_cli_needs_a_file_or_a_report_folder(tmp_path, capsys):
    for argv, match in (
        (["study"], "a study FILE.toml is required"),
        (["study", str(_write(tmp_path, SMALL)), "--report", str(tmp_path)], "not both"),
        (["study", str(tmp_path / "none.toml")], "study file not found"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and match in err, err


def test_log_runs_writes_one_record_per_run(tmp_path, capsys):
    text = BASE + "duration = 0.5\n[vary.params.K_f]\nvalues = [0.9, 1.1]\nrelative = true\n"
    out = tmp_path / "logged"
    assert (
        main(["study", str(_write(tmp_path, text)), "--out", str(out), "--jobs", "1", "--log-runs"])
        == 0
    )
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    for r in rows:
        record = out / "runs" / r["run_id"]
        assert (record / "run.mcap").stat().st_size > 0
        logged = json.loads((record / "metrics.json").read_text())
        assert logged["rms_pitch_last10_deg"] == pytest.approx(r["rms_pitch_last10_deg"], abs=1e-9)


def test_changed_gains_or_version_refuse_to_resume(tmp_path, monkeypatch):
    import heli_mj

    study = load_study(_write(tmp_path, SMALL))
    out = tmp_path / "out"
    run_study(study, out, jobs=1)
    monkeypatch.setattr(heli_mj, "__version__", "999")
    with pytest.raises(StudyError, match="heli-mj version changed"):
        run_study(study, out, jobs=1)


def test_a_junk_store_or_a_bad_out_folder_give_one_line(tmp_path, capsys):
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "study.sqlite").write_bytes(b"this is not sqlite" * 100)
    assert main(["study", "--report", str(junk)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a heli-mj study store" in err
    study = _write(tmp_path, SMALL)
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert main(["study", str(study), "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_realism_switches_and_chain_variables_set_the_run(tmp_path):
    text = BASE.replace('"analytic"', '"mujoco"') + (
        "duration = 0.5\n[vary.realism]\nencoders = [0, 1]\ncommand_limit = [0, 1]\n"
        "[vary.command.delay_periods]\nvalues = [0, 2]\n"
    )
    study = load_study(_write(tmp_path, text))
    cfgs = [RunConfig.from_dict(s.config) for s in study.runs()]
    assert len(cfgs) == 8
    on = [c for c in cfgs if c.sensor.encoder_counts == [4096, 4096, 8192]]
    assert len(on) == 4
    assert {c.command.limit_V for c in cfgs} == {None, 12.0}
    assert {c.command.delay_periods for c in cfgs} == {0, 2}
    bad = BASE + "[vary.realism]\nencoders = [0, 0.5]\n"
    with pytest.raises(StudyError, match="realism.encoders is a switch"):
        load_study(_write(tmp_path, bad, "bad.toml"))
    bad = BASE + "[vary.sensor.delay_periods]\nvalues = [1.5]\n"
    with pytest.raises(StudyError, match="takes whole numbers of periods"):
        load_study(_write(tmp_path, bad, "bad2.toml"))


@pytest.mark.parametrize("arg", ["progress", "stop_requested"])
def test_run_study_refuses_a_callback_that_is_not_callable_before_writing(tmp_path, arg):
    """docs/studies.md's "From Python" snippet passed ``progress=True``: the study folder
    and its study.sqlite were written, then the first batch raised "'bool' object is not
    callable". Now a TypeError names the argument and nothing is written."""
    study = Study.from_dict(
        {"plant": "analytic", "designs": ["integrated"], "cases": ["case1"], "duration": 0.1}
    )
    out = tmp_path / "s"
    with pytest.raises(
        TypeError,
        match=rf"^run_study: {arg} must be a callable or None, "
        r"got bool True$",
    ):
        st.run_study(study, out, jobs=1, **{arg: True})
    assert not out.exists()
