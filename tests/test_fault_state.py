"""One rule for when a motor is faulty (issue 18): plots, the paper's figures, the video.

The paper's figures read the onset off the recorded fault (``0.001 s``: case 3's faults
start at 0 s with the value 0) and drew no switch line, run plots said ``0 s`` (from the
scenario), and the video said "no fault" at t = 0. The rule of
``heli_mj.records.fault_state``: faulty from a component's onset (included) to its end
(excluded), whatever the value. Truths: the case definitions of Section 6 (case 3: both
motors faulty over [0, 20) s, the front fault switching at 10 s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from heli_mj.jobs import paper_report
from heli_mj.jobs.paper_results import PaperRun
from heli_mj.records import plots
from heli_mj.records.fault_state import faulty_at
from heli_mj.records.trajectory import Trajectory
from heli_mj.records.video import render as video_render
from heli_mj.records.video.overlay import Overlay
from heli_mj_controllers.designs import SIGNAL_SHAPES
from heli_mj_controllers.faults import builtin_scenario


def test_the_rule_on_the_papers_cases():
    case3, case2, case1 = (builtin_scenario(c) for c in ("case3", "case2", "case1"))
    assert faulty_at(case3, 0.0) == (True, True)  # the fault's value is 0 here
    assert faulty_at(case3, 10.0) == (True, True) and faulty_at(case3, 19.999) == (True, True)
    assert faulty_at(case3, 20.0) == (False, False)
    assert faulty_at(case2, 0.0) == (True, False)
    assert faulty_at(case1, 0.0) == (False, False)


def test_the_video_says_fault_active_at_the_onset_of_a_fault_that_starts_at_zero():
    text = Overlay(640, 480, 12.0)
    zeros = np.zeros(2)
    first = text.lines(
        0.0, zeros, zeros, zeros, zeros, faulty=faulty_at(builtin_scenario("case3"), 0.0)
    )
    assert "fault active" in "".join(s for s, _ in first[0])
    # without a scenario the recorded value is all there is
    first = text.lines(0.0, zeros, zeros, zeros, zeros)
    assert "no fault" in "".join(s for s, _ in first[0])


def test_render_video_passes_the_scenario_to_the_overlay(monkeypatch):
    """Plumbing: the overlay lines of frame 0 follow the scenario given to render_video."""
    seen = {}

    class Stop(Exception):
        pass

    def job(**kw):
        seen.update(kw)
        raise Stop

    monkeypatch.setattr(video_render, "FrameJob", job)
    monkeypatch.setattr(video_render, "qpos_addresses", lambda model: None)
    monkeypatch.setattr(video_render, "frame_qpos", lambda model, traj, rows: None)
    monkeypatch.setattr(video_render, "cheap_floor", lambda model, size: None)
    traj = Trajectory.empty(200, signals=SIGNAL_SHAPES)  # all zero: no recorded fault
    model = video_render.mujoco.MjModel.from_xml_string("<mujoco/>")
    with pytest.raises(Stop):
        video_render.render_video(
            model, traj, "unused.mp4", camera=-1, scenario=builtin_scenario("case3")
        )
    assert "fault active" in "".join(s for s, _ in seen["lines"][0][0])


def test_the_papers_figures_take_the_markers_from_the_case(monkeypatch, tmp_path):
    """The paper's figures get the case's scenario, so their markers are those of run
    plots: onset at 0 s on both motors and the front switch at 10 s for case 3."""
    got = {}

    def capture(kind):
        def plot(trajs, path, title="", *a, scenario=None, **kw):
            got[(Path(path).name, kind)] = scenario
            return Path(path)

        return plot

    for name in ("plot_angles", "plot_efforts", "plot_fault_estimates"):
        monkeypatch.setattr(paper_report, name, capture(name))
    runs = [
        PaperRun(case, "corrected", "integrated", {}, Trajectory.empty(10))
        for case in ("case1", "case2", "case3")
    ]
    paper_report.case_figures(runs, tmp_path, tmp_path / "figures")
    assert len(got) == 9
    for (name, _), scenario in got.items():
        assert scenario is not None and scenario.name == builtin_scenario(name.split("-")[0]).name
    case3 = got[("case3-corrected-angles.png", "plot_angles")]
    assert plots.fault_markers(case3, t_end=20.0) == [
        plots.FaultMarker(0.0, "onset", ("front", "back")),
        plots.FaultMarker(10.0, "switch", ("front",)),
    ]
