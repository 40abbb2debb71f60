"""Progress when stderr is not a terminal (issue 18): whole lines at a low rate, no bars.

``heli-mj paper`` wrote 114 carriage-return lines of tqdm bars into a log. With stderr
captured (not a terminal, as under pytest's capsys, CI or ``2> log``) each phase now
writes at most one line when it ends, plus one line a minute while it runs.
"""

from __future__ import annotations

from heli_mj.cli import main
from heli_mj.cli.commands import LazyBar, PhaseBars


def test_a_bar_on_a_log_is_one_line_per_phase(capsys):
    bar = LazyBar(unit="step", desc="mujoco case3: simulate")
    for k in range(0, 20001, 7):
        bar(k, 20000)
    bar(20000, 20000)
    bar.close()
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mujoco case3: simulate: done, 20000 step")


def test_an_unfinished_phase_says_where_it_stopped(capsys):
    bars = PhaseBars("analytic case3")
    for k in range(50):
        bars("simulate", k, 1000)
    bars.close()
    lines = capsys.readouterr().err.splitlines()
    assert lines == ["analytic case3: simulate: left at 49/1000 step"]


def test_a_run_into_a_log_writes_no_carriage_returns(tmp_path, capsys):
    rc = main(["run", "--plant", "analytic", "--duration", "2", "--no-video", "--no-plots",
               "--out", str(tmp_path / "run")])
    assert rc == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    assert len(err.splitlines()) <= 6, err
