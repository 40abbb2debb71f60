"""Searches over a study's box: falsification (CMA-ES), failure boundaries, sensitivity."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.stores import stored_runs as _count

pytest.importorskip("rtamt")
pytest.importorskip("cma")

from heli_mj.cli import main  # noqa: E402
from heli_mj.jobs.falsify import falsify, minimise  # noqa: E402
from heli_mj.jobs.falsify.boundary import trace, trace_boundary  # noqa: E402
from heli_mj.jobs.falsify.optimise import CMASearch  # noqa: E402
from heli_mj.jobs.study import TIMING_FIELDS, Store, StudyError, load_study  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "studies"

# -- the search on plain Python objectives -------------------------------------------------

CENTRE = np.array([0.85, 0.15])


def _sloped(batch):
    """Robustness falling towards a planted failure disc of radius 0.08 (2 % of the box)."""
    return [float(np.linalg.norm(u - CENTRE) / 0.08 - 1.0) for u in batch]


@pytest.mark.parametrize("seed", range(6))
def test_a_planted_failure_region_is_found_within_the_budget(seed):
    calls = []

    def objective(batch):
        calls.append(len(batch))
        return _sloped(batch)

    m = minimise(objective, 2, 60, seed=seed)
    assert m.stopped_by == "counterexample" and m.counterexamples, m.spent
    assert m.spent <= 60 and sum(calls) <= 60
    for e in m.counterexamples:  # every counterexample lies in the planted disc
        assert np.linalg.norm(e.u - CENTRE) < 0.08
    assert m.best.value < 0


@pytest.mark.parametrize("seed", range(4))
def test_a_flat_plateau_with_a_hole_is_found_by_restarts(seed):
    # No slope to follow: +1 everywhere but a disc of radius 0.12 (4.5 % of the box).
    def objective(batch):
        return [-1.0 if np.linalg.norm(u - CENTRE) < 0.12 else 1.0 for u in batch]

    m = minimise(objective, 2, 150, seed=seed)
    assert m.counterexamples and m.spent <= 150


def test_none_found_spends_exactly_the_budget_and_the_search_is_deterministic():
    def safe(batch):
        return [1.0 + float(np.sum(u)) for u in batch]

    m = minimise(safe, 3, 37, seed=5)
    assert m.stopped_by == "budget" and m.spent == 37 and not m.counterexamples
    again = minimise(safe, 3, 37, seed=5)
    assert [e.u.tolist() for e in again.evaluations] == [e.u.tolist() for e in m.evaluations]
    other = minimise(safe, 3, 37, seed=6)
    assert [e.u.tolist() for e in other.evaluations] != [e.u.tolist() for e in m.evaluations]
    # A missing value (NaN) does not stop the search; it is ranked worst.
    holes = minimise(lambda b: [math.nan if u[0] > 0.5 else 1.0 for u in b], 2, 20, seed=1)
    assert holes.spent == 20 and holes.best.value == 1.0
    with pytest.raises(ValueError):
        CMASearch(2, 0)


def test_ray_bisection_traces_a_planted_boundary():
    # Works inside x + y < 1.3 (nominal (0.5, 0.4) inside): the boundary is a line.
    def works(batch):
        return [bool(u[0] + u[1] < 1.3) for u in batch]

    s = trace(works, [0.5, 0.4], 40)
    assert s.spent <= 40 and s.nominal_passes
    grid = [(x, y) for x in np.linspace(0, 1, 21) for y in np.linspace(0, 1, 21)]
    wrong = [(x, y) for x, y in grid if s.predicts_pass((x, y)) != (x + y < 1.3)]
    assert len(wrong) <= 0.03 * len(grid)
    assert all(abs(x + y - 1.3) < 0.1 for x, y in wrong)  # only near the line
    fails = [r for r in s.ray_list if r.fails]
    assert fails and all(abs((s.point(r, r.hi)).sum() - 1.3) <= 0.02 + r.hi - r.lo for r in fails)
    # Nominal on an edge of the box (a fault onset shift of 0): the rays that would leave
    # the box are not traced, and the edge itself lies inside the traced region.
    edge = trace(lambda b: [bool(u[0] < 0.7) for u in b], [0.5, 0.0], 30)
    assert edge.nominal_passes and edge.outward
    assert all(edge.predicts_pass((x, 0.0)) == (x < 0.7) for x in (0.0, 0.3, 0.6, 0.8, 1.0))
    # Fails at nominal: one run, no margin.
    none = trace(lambda b: [False] * len(b), [0.5, 0.5], 40)
    assert none.spent == 1 and none.nominal_passes is False
    # One variable: two rays, the whole budget on them.
    one = trace(lambda b: [bool(u[0] > 0.2) for u in b], [0.6], 12)
    (left,) = [r for r in one.ray_list if r.fails]
    assert 0.6 - left.hi <= 0.2 <= 0.6 - left.lo and left.hi - left.lo <= 0.01


# -- on studies ---------------------------------------------------------------------------

BOX = """
name = "box"
plant = "analytic"
designs = ["integrated"]
gains = ["paper"]
cases = ["case3"]
duration = {duration}
seed = 4
samples = 10

[vary.x0.elevation_deg]
dist = "uniform"
low = -20.0
high = 20.0

[vary.noise_std]
dist = "loguniform"
low = 0.0001
high = 0.002

[requirements]
below_stops = "always(abs(elev_deg) <= 31)"
tight = "always[0:0.2](abs(elev_deg) <= 15)"
"""


def _write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_falsify_finds_what_the_grid_says_fails(tmp_path, capsys):
    """The thrust x inertia grid fails the separated design in a corner; so does falsify."""
    out = tmp_path / "f"
    code = main(
        [
            "falsify",
            str(EXAMPLES / "thrust-inertia-grid.toml"),
            "--requirement",
            "settle",
            "--budget",
            "30",
            "--design",
            "separated",
            "--out",
            str(out),
            "--jobs",
            "2",
        ]
    )
    text = capsys.readouterr().out
    assert code == 1, text  # a counterexample: the requirement is violated
    assert "separated: FALSIFIED:" in text and "heli-mj run --config" in text, text
    data = json.loads((out / "falsify-settle.json").read_text())
    (arm,) = data["designs"]
    assert arm["runs"] <= 30 and arm["counterexamples"]
    for c in arm["counterexamples"]:
        assert c["rho"] < 0
        # where the grid fails it too: low thrust and high inertia
        assert c["values"]["params.K_f"] < 0.9 and c["values"]["params.J_eps"] > 1.1
        replay = json.loads((out / "replay" / f"{c['run_id']}.json").read_text())
        assert replay["design"] == "separated"
    assert "FALSIFIED" in (out / "falsify-settle.md").read_text()


def test_none_found_says_so_in_n_runs(tmp_path, capsys):
    path = _write(tmp_path, BOX.format(duration=1.0))
    out = tmp_path / "f"
    assert (
        main(
            [
                "falsify",
                str(path),
                "--requirement",
                "below_stops",
                "--budget",
                "8",
                "--out",
                str(out),
                "--jobs",
                "1",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "integrated: none found in 8 runs; least robust: rho = " in text, text
    assert "safe" not in text.lower()
    report = (out / "falsify-below_stops.md").read_text()
    assert "none found in 8 runs" in report and "not a proof" in report
    with Store.open_existing(out) as s:
        rows = s.rows()
    assert len(rows) == 8 and all(r["origin"].startswith("falsify below_stops") for r in rows)
    # The tighter requirement is violated by starting poses beyond 15 deg: found.
    study = load_study(path)
    r = falsify(study, out, "tight", budget=40, jobs=1)
    (arm,) = r.arms
    assert arm.counterexamples and all(
        abs(p.values["x0.elevation_deg"]) > 14.9 for p in arm.counterexamples
    )


def test_search_errors_are_one_line(tmp_path, capsys, monkeypatch):
    """Bad names are the only line even on a machine whose loop cache is cold (the compile
    announces itself on stderr: the names are checked before it; CI's first search once
    printed both)."""
    from heli_mj.loop import prepare

    monkeypatch.setattr(prepare, "cache_is_warm", lambda: False)
    path = _write(tmp_path, BOX.format(duration=1.0))
    for argv, match in (
        (["falsify", str(path), "--requirement", "nope"], "no requirement 'nope'"),
        (["boundary", str(path), "--x", "params.K_f"], "'params.K_f' is not a varied"),
        (["sensitivity", str(path), "--requirement", "tight", "--samples", "6"], "power of 2"),
        (
            ["falsify", str(path), "--requirement", "tight", "--design", "separated"],
            "--design separated: not a design of the study",
        ),
    ):
        assert main([*argv, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and match in err, err
    # A search folder is not a study folder, and the other way round.
    falsify(load_study(path), tmp_path / "s", "below_stops", budget=2, jobs=1)
    assert main(["study", "--report", str(tmp_path / "s")]) == 2
    assert "holds the runs of a search" in capsys.readouterr().err
    with pytest.raises(StudyError, match="holds the runs of a search"):  # its folder's marker
        from heli_mj.jobs.study import run_study

        run_study(load_study(path), tmp_path / "s", jobs=1)


def _rows(out: Path) -> list[dict]:
    with Store.open_existing(out) as store:
        return [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in store.rows()]


def test_falsify_resumes_after_kill_9_losing_and_duplicating_nothing(tmp_path):
    path = _write(tmp_path, BOX.format(duration=4.0))
    out = tmp_path / "killed"
    argv = [
        sys.executable,
        "-m",
        "heli_mj.cli",
        "falsify",
        str(path),
        "--requirement",
        "below_stops",
        "--budget",
        "60",
        "--out",
        str(out),
        "--jobs",
        "2",
    ]
    proc = subprocess.Popen(
        argv,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        end = time.monotonic() + 120
        while _count(out / "study.sqlite") < 1:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < end
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    stored = _count(out / "study.sqlite")
    assert 0 < stored < 60, stored
    with Store.open_existing(out) as s:
        before = {r["run_id"]: r["finished_at"] for r in s.rows()}
    again = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"runs: 60 ({60 - stored} run now, {stored} already stored)" in again.stdout, (
        again.stdout
    )
    after = _rows(out)
    ids = [r["run_id"] for r in after]
    assert len(ids) == len(set(ids)) == 60
    with Store.open_existing(out) as s:  # the runs stored before the kill were not redone
        assert {r["run_id"]: r["finished_at"] for r in s.rows() if r["run_id"] in before} == before
    ref = falsify(load_study(path), tmp_path / "reference", "below_stops", budget=60, jobs=1)
    assert ref.runs == 60
    assert _rows(tmp_path / "reference") == after
    resumed = json.loads((out / "falsify-below_stops.json").read_text())
    reference = json.loads((tmp_path / "reference" / "falsify-below_stops.json").read_text())
    for key in ("ran", "reused"):
        resumed.pop(key), reference.pop(key)
    assert resumed == reference


def test_boundary_agrees_with_the_thrust_inertia_grid_at_a_quarter_of_its_runs(tmp_path, capsys):
    text = (EXAMPLES / "thrust-inertia-grid.toml").read_text()
    path = _write(
        tmp_path,
        text.replace('designs = ["integrated", "separated", "nominal"]', 'designs = ["separated"]'),
        "grid.toml",
    )
    grid = tmp_path / "grid"
    assert main(["study", str(path), "--out", str(grid), "--jobs", "2"]) == 0
    capsys.readouterr()
    out = tmp_path / "boundary"
    assert (
        main(
            [
                "boundary",
                str(path),
                "--x",
                "params.K_f",
                "--y",
                "params.J_eps",
                "--grid",
                str(grid),
                "--out",
                str(out),
                "--jobs",
                "2",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "the study's grid: 117 runs (117 per design)" in printed, printed
    data = json.loads((out / "boundary_params.K_f__params.J_eps.json").read_text())
    (arm,) = data["designs"]
    assert data["runs"] == arm["runs"] <= 117 / 4 and 351 / 4 >= data["runs"]
    g = arm["agreement"]
    assert g["points"] == 117 and g["grid_failures"] == 15
    # Every disagreement is a grid point next to one of the other verdict: the two differ
    # only in where, between grid points, the boundary runs.
    assert g["disagree"] <= 3 and g["disagree_at_boundary"] == g["disagree"], g
    assert arm["nominal_works"] is True
    nearest = arm["nearest_failure"]["values"]
    assert nearest["params.K_f"] < 0.8 and nearest["params.J_eps"] > 1.0
    report = (out / "boundary_params.K_f__params.J_eps.md").read_text()
    assert "## Margins" in report and "| separated | `params.K_f` |" in report
    assert (out / "boundary_params.K_f__params.J_eps.png").stat().st_size > 20_000


def test_one_variable_margin_in_units_and_fraction(tmp_path):
    # Nominal pose: level (the BOX file's base pose is the paper's 30 deg, outside the box).
    text = BOX.format(duration=0.3)
    with pytest.raises(StudyError, match="nominal value 30 lies outside the box"):
        trace_boundary(
            load_study(_write(tmp_path, text)),
            tmp_path / "x",
            "x0.elevation_deg",
            requirement="tight",
        )
    level = text.replace(
        "[vary.x0.elevation_deg]",
        "[base]\nx0_deg = [0.0, 0.0, 0.0, 0.0]\n\n[vary.x0.elevation_deg]",
    )
    study = load_study(_write(tmp_path, level, "level.toml"))
    r = trace_boundary(
        study, tmp_path / "b", "x0.elevation_deg", budget=15, jobs=1, requirement="tight"
    )
    (arm,) = r.arms
    assert arm.spent <= 15 and arm.search.nominal_passes
    down, up = arm.margins  # decreasing, then increasing the initial elevation
    for m in (down, up):  # works while |elevation| <= 15 deg over the first 0.2 s
        assert m.found and 14.0 < abs(m.units) < 16.0, m
        assert abs(m.value - m.last_pass) < 0.5 and math.isnan(m.fraction)  # nominal 0
    assert down.sign == -1 and down.units < 0 < up.units
    report = r.report.read_text()
    assert "| integrated | `x0.elevation_deg` | 0 deg | - |" in report, report


def test_sensitivity_ranks_the_variable_that_moves_the_robustness(tmp_path, capsys):
    path = _write(tmp_path, BOX.format(duration=0.3))
    out = tmp_path / "s"
    assert (
        main(
            [
                "sensitivity",
                str(path),
                "--requirement",
                "tight",
                "--samples",
                "8",
                "--out",
                str(out),
                "--jobs",
                "1",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "integrated: 1. x0.elevation_deg" in text, text
    data = json.loads((out / "sensitivity-tight.json").read_text())
    (arm,) = data["designs"]
    assert arm["runs"] == 8 * (2 + 2) and arm["ranking"][0] == "x0.elevation_deg"
    st = arm["indices"]["ST"]
    assert st[0] > 0.9 and st[1] < 0.1  # the pose, not the noise
    assert "| integrated | 1 | `x0.elevation_deg` |" in (out / "sensitivity-tight.md").read_text()


def test_sensitivity_functions_on_a_known_function():
    from heli_mj.jobs.falsify.sensitivity import analyse, design_matrix

    x = design_matrix(3, 256, "sobol", seed=1)
    y = 4.0 * x[:, 0] + 1.0 * x[:, 1]  # x2 does nothing; S1 = 16/17, 1/17, 0
    idx = analyse(x, y, "sobol", seed=1)
    assert idx["S1"][0] == pytest.approx(16 / 17, abs=0.05)
    assert idx["S1"][1] == pytest.approx(1 / 17, abs=0.03)
    assert abs(idx["ST"][2]) < 0.02
    xm = design_matrix(3, 20, "morris", seed=1)
    mi = analyse(xm, 4.0 * xm[:, 0] + xm[:, 1], "morris", seed=1)
    assert mi["mu_star"][0] > mi["mu_star"][1] > mi["mu_star"][2] - 1e-12


def test_dask_gives_the_same_search_as_the_process_pool(tmp_path):
    pytest.importorskip("distributed")
    study = load_study(_write(tmp_path, BOX.format(duration=0.5)))
    pool = falsify(study, tmp_path / "pool", "tight", budget=6, jobs=2)
    dask = falsify(study, tmp_path / "dask", "tight", budget=6, jobs=2, scheduler="local")
    assert "LocalCluster" in dask.executor and "process pool" in pool.executor
    assert _rows(tmp_path / "pool") == _rows(tmp_path / "dask")
    assert [p.run_id for p in pool.arms[0].points] == [p.run_id for p in dask.arms[0].points]
