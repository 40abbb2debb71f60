"""Progress when stderr is not a terminal (issue 18): whole lines at a low rate, no bars.

``heli-mj paper`` wrote 114 carriage-return lines of tqdm bars into a log. With stderr
captured (not a terminal, as under pytest's capsys, CI or ``2> log``) a phase shorter
than a minute now writes nothing, a longer one a line a minute and one when it ends.
"""

from __future__ import annotations

import itertools

import pytest

from heli_mj.cli import main, progress
from heli_mj.cli.progress import LazyBar, PhaseBars


@pytest.fixture
def clock(monkeypatch):
    """time.monotonic advancing 1 s per call."""
    ticks = itertools.count()
    monkeypatch.setattr(progress.time, "monotonic", lambda: float(next(ticks)))


def test_a_long_phase_on_a_log_is_a_line_a_minute_and_one_at_the_end(capsys, clock):
    bar = LazyBar(unit="step", desc="mujoco case3: simulate")
    for k in range(0, 20001, 100):  # 201 calls: 201 s on the fake clock
        bar(k, 20000)
    bar.close()
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.splitlines()
    assert lines[:3] == [
        "mujoco case3: simulate: 5900/20000 step",
        "mujoco case3: simulate: 11900/20000 step",
        "mujoco case3: simulate: 17900/20000 step",
    ]
    assert lines[3:] == ["mujoco case3: simulate: done, 20000 step in 201 s"]


def test_a_short_phase_on_a_log_is_silent(capsys):
    bar = LazyBar(unit="part", desc="loading")
    for k in range(4):
        bar(k, 3)
    bar.close()
    assert capsys.readouterr().err == ""


def test_an_unfinished_long_phase_says_where_it_stopped(capsys, clock):
    bars = PhaseBars("analytic case3")
    for k in range(100):
        bars("simulate", k, 1000)
    bars.close()
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        "analytic case3: simulate: 59/1000 step",
        "analytic case3: simulate: left at 99/1000 step",
    ]


def test_a_run_into_a_log_writes_no_carriage_returns(tmp_path, capsys):
    rc = main(
        [
            "run",
            "--plant",
            "analytic",
            "--duration",
            "2",
            "--no-video",
            "--no-plots",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert rc == 0
    err = capsys.readouterr().err
    assert "\r" not in err and "%|" not in err, err
