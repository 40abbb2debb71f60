"""``heli-mj bench --quick`` runs from the command line and fills every row (plumbing: the
figures themselves are timings, which no test asserts; the bench prints them as ratios).

A row that measured a run shorter than the others would read as fast: the profile rows of
the Python controller (the LQR example's commands replayed, with and without its signals)
must simulate the example's whole trajectory, or the bench says they are not comparable.
This test holds that they are."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

pytest.importorskip("control")  # the LQR example's design


def test_quick_bench_fills_every_row_and_its_profile_rows_ran_the_whole_trajectory(tmp_path):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run(
        [sys.executable, "-m", "heli_mj.cli", "bench", "--quick"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    table = proc.stdout
    assert "not comparable" not in table, table
    for name in (
        "MuJoCo plain loop, the LQR example's commands replayed",
        "MuJoCo plain loop, replayed with the LQR example's signals",
        "Python controller (LQR example) in the plain loop / bare mj_step",
    ):
        (line,) = [ln for ln in table.splitlines() if ln.startswith(name)]
        numbers = re.findall(r"\s(\d+\.\d+)\s", line[len(name) :])
        assert len(numbers) >= 3, line  # wall, x real time, ratio
        assert float(numbers[2]) > 0.0, line
    # every row with a target says met or NOT met
    for line in table.splitlines():
        if re.search(r"\s(>=|<=) \d", line):
            assert re.search(r"\smet(\s|$)", line), line  # "met" or "NOT met"
