"""Tests for heli_mj.records.plots: the drawing helpers against brute force, and the figures."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from heli_mj.records import plots
from heli_mj.records.figures import pyplot
from heli_mj.records.plots import FaultMarker
from heli_mj.records.trajectory import Trajectory
from heli_mj_controllers.faults import FaultComponent, Scenario, builtin_scenario

# --------------------------------------------------------------------------- envelope


def brute_envelope(y: np.ndarray, bins: int) -> list[tuple[float, float]]:
    """(min, max) of each bin, the bins cut as the docstring says, NaN ignored."""
    edges = np.linspace(0, len(y), bins + 1).astype(int)
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        part = y[a:b]
        finite = part[~np.isnan(part)]
        out.append((finite.min(), finite.max()) if finite.size else (math.nan, math.nan))
    return out


@pytest.mark.parametrize("n, bins", [(20000, 1000), (20001, 997), (5003, 40), (2001, 1000)])
def test_envelope_keeps_min_and_max_of_every_bin(n: int, bins: int) -> None:
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    y = np.cumsum(rng.normal(size=n))
    y[rng.integers(0, n, 5)] += rng.choice([-1, 1], 5) * 1e3  # one-sample spikes
    y[100:140] = np.nan  # a gap inside a bin, or across several
    td, yd = plots.envelope(t, y, bins)
    assert len(td) == len(yd) == 2 * bins
    assert np.all(np.diff(td) >= 0)  # in time order
    keep = np.searchsorted(t, td)  # a subsequence of the input
    np.testing.assert_array_equal(t[keep], td)
    np.testing.assert_array_equal(y[keep], yd)
    for k, (lo, hi) in enumerate(brute_envelope(y, bins)):
        got = yd[2 * k : 2 * k + 2]
        if math.isnan(lo):
            assert np.isnan(got).all()
        else:
            assert np.nanmin(got) == lo and np.nanmax(got) == hi
    # the spikes survive: the envelope spans the same range as the series
    assert np.nanmax(yd) == np.nanmax(y) and np.nanmin(yd) == np.nanmin(y)


def test_envelope_leaves_short_series_alone() -> None:
    t = np.linspace(0, 1, 50)
    td, yd = plots.envelope(t, np.sin(t), bins=25)
    assert td is t and len(yd) == 50
    with pytest.raises(ValueError, match="same shape"):
        plots.envelope(t, np.zeros((50, 2)))


# --------------------------------------------------------------------------- markers


def test_markers_of_the_papers_cases() -> None:
    case3 = builtin_scenario("case3")
    # front: drift 0-10 s then oscillation 10-20 s; back: two oscillations 0-20 s
    assert plots.fault_markers(case3, t_end=20.0) == [
        FaultMarker(0.0, "onset", ("front", "back")),
        FaultMarker(10.0, "switch", ("front",)),
    ]
    assert plots.fault_markers(case3)[-1] == FaultMarker(20.0, "end", ("front", "back"))
    assert plots.fault_markers(builtin_scenario("case2"), 20.0) == [
        FaultMarker(0.0, "onset", ("front",)),
        FaultMarker(10.0, "switch", ("front",)),
    ]
    assert plots.fault_markers(builtin_scenario("case1")) == []
    assert plots.fault_episodes(case3) == {"front": [(0.0, 20.0)], "back": [(0.0, 20.0)]}


def test_markers_of_a_scenario_with_gaps() -> None:
    sc = Scenario(
        "gaps",
        (
            FaultComponent.stuck(1, 2.0, onset=2.0, end=5.0),
            FaultComponent.drift(0, (1.0,), onset=3.0),
            FaultComponent.oscillation(1, 1.0, 2.0, onset=4.0, end=6.0),  # overlaps: a switch
            FaultComponent.loe(1, 0.5, onset=8.0, end=9.0),
        ),
    )
    assert plots.fault_markers(sc, t_end=8.5) == [
        FaultMarker(2.0, "onset", ("back",)),
        FaultMarker(3.0, "onset", ("front",)),
        FaultMarker(4.0, "switch", ("back",)),
        FaultMarker(5.0, "switch", ("back",)),
        FaultMarker(6.0, "end", ("back",)),
        FaultMarker(8.0, "onset", ("back",)),
    ]
    assert plots.fault_episodes(sc) == {
        "front": [(3.0, math.inf)],
        "back": [(2.0, 6.0), (8.0, 9.0)],
    }
    assert FaultMarker(2.0, "onset", ("back",)).label == "fault onset"


def test_markers_from_a_recorded_fault() -> None:
    t = np.arange(1000) * 0.01
    fa = np.zeros((1000, 2))
    fa[200:500, 0] = 1.5
    fa[300:, 1] = np.nan_to_num(np.sin(t[300:]) + 2.0)
    assert plots.markers_from_faults(t, fa) == [
        FaultMarker(2.0, "onset", ("front",)),
        FaultMarker(3.0, "onset", ("back",)),
        FaultMarker(5.0, "end", ("front",)),
    ]
    fa[:, 0] = 1.0  # faulty from the first row
    assert plots.markers_from_faults(t, fa)[0] == FaultMarker(0.0, "onset", ("front",))


# --------------------------------------------------------------------------- figures


def run(
    seconds: float = 8.0, dt: float = 1e-3, *, fhat: bool = True, command_path: bool = False
) -> Trajectory:
    """A regulation run with a front fault from 2 s that the command compensates."""
    n = int(round(seconds / dt))
    traj = Trajectory.empty(n, signals={"fhat": (2,)} if fhat else None, Ts=dt)
    t = traj.t
    decay = np.exp(-2.0 * t)
    traj.x[:] = np.column_stack(
        [
            0.5 * decay * np.cos(5 * t) + 1e-3 * np.sin(3 * t),
            0.3 * decay,
            np.zeros(n),
            np.zeros(n),
            0.1 * t,
            np.zeros(n),
        ]
    )
    fault = np.where(t >= 2.0, 9.0, 0.0)
    traj.u_ctrl[:] = np.column_stack([-fault + 14.0 * decay, 2.0 * decay])
    traj.u0[:] = traj.u_ctrl + (0.3 if command_path else 0.0)
    traj.v[:] = traj.u0 + np.column_stack([fault, np.zeros(n)])
    traj.u[:] = np.clip(traj.v, -12.0, 12.0)
    if fhat:
        traj.signals["fhat"][:] = traj.f0 + 0.05 * np.sin(7 * t)[:, None]
    return traj


def not_blank(path: Path) -> None:
    assert path.exists() and path.stat().st_size > 10_000
    image = np.asarray(Image.open(path).convert("L"), dtype=float)
    assert image.shape[0] > 400 and image.shape[1] > 800
    assert image.std() > 10.0  # drawn, not an empty canvas


def test_plot_run_writes_the_three_figures(tmp_path: Path) -> None:
    sc = Scenario("front", (FaultComponent.stuck(0, 9.0, onset=2.0),))
    files = plots.plot_run(
        run(), tmp_path / "out", "analytic", title="a run", scenario=sc, u_max=12.0
    )
    assert sorted(files) == ["angles", "efforts", "fault_estimates"]
    for name, path in files.items():
        assert path == tmp_path / "out" / f"{name}.png"
        not_blank(path)
    # no fault estimate (a nominal controller): no fault figure
    files = plots.plot_run(run(fhat=False), tmp_path / "nominal", "analytic")
    assert sorted(files) == ["angles", "efforts"]
    assert not (tmp_path / "nominal" / "fault_estimates.png").exists()


def test_a_run_with_a_travel_reference_gets_a_travel_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Plumbing: ``plot_run`` adds ``travel.png`` when the reference moves travel, and
    its panels draw travel, the reference and their difference (deg) as given."""
    traj = run()
    traj.r[:, 4] = np.radians(np.minimum(traj.t, 4.0) * 15.0)  # a ramp to 60 deg
    files = plots.plot_run(traj, tmp_path / "out", "mujoco")
    assert sorted(files) == ["angles", "efforts", "fault_estimates", "travel"]
    not_blank(files["travel"])
    made: list = []
    monkeypatch.setattr(plots, "save_png", lambda fig, path: made.append(fig) or Path(path))
    plots.plot_travel({"mujoco": traj}, tmp_path / "t.png")
    top, bottom = made[0].axes[:2]
    lines = {line.get_label(): line for line in top.get_lines()}
    # decimated to min/max envelopes: compare the extremes with the signals'
    np.testing.assert_allclose(max(lines["travel reference"].get_ydata()), 60.0, atol=1e-9)
    np.testing.assert_allclose(
        max(lines["mujoco"].get_ydata()), np.degrees(traj.x[:, 4]).max(), atol=1e-9
    )
    err = np.degrees(traj.x[:, 4] - traj.r[:, 4])
    np.testing.assert_allclose(min(bottom.get_lines()[0].get_ydata()), err.min(), atol=1e-9)
    pyplot().close(made[0])


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list:
    """The figures the plot functions make, kept instead of closed."""
    made: list = []

    def keep(fig, path: Path) -> Path:
        made.append(fig)
        return Path(path)

    monkeypatch.setattr(plots, "save_png", keep)
    yield made
    for fig in made:
        pyplot().close(fig)


def legend_texts(fig) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_efforts_show_command_and_applied_input_with_limits_and_markers(
    tmp_path: Path, figures: list
) -> None:
    plots.plot_efforts({"mujoco": run(command_path=True)}, tmp_path / "e.png", u_max=12.0)
    texts = legend_texts(figures[0])
    for expected in (
        "controller command u_ctrl",
        "command after command path u0",
        "applied input u = sat(v)",
        "saturation ±12 V",
        "fault onset: 2 s front",
    ):
        assert any(text.startswith(expected) for text in texts), (expected, texts)
    assert any(text.startswith("actuator input v = u0 + fa") for text in texts)
    # the command (-9 V after 2 s) is on the plot, not only the applied input (0 V)
    front = figures[0].axes[0]
    lines = {line.get_label(): line for line in front.get_lines()}
    command = lines["controller command u_ctrl"].get_ydata()
    applied = lines["applied input u = sat(v)"].get_ydata()
    assert command.min() < -8.5 and abs(applied[-10:]).max() < 0.5
    assert len(command) <= 2 * plots.BINS  # decimated for drawing
    # without a command path u0 is not drawn twice
    plots.plot_efforts({"mujoco": run()}, tmp_path / "e2.png")
    assert not any("command path" in text for text in legend_texts(figures[1]))


def test_angles_zoom_and_stops(tmp_path: Path, figures: list) -> None:
    traj = run()
    plots.plot_angles({"analytic": traj}, tmp_path / "a.png", zoom_from=5.0)
    fig = figures[0]
    texts = legend_texts(fig)
    assert any(text.startswith("mechanical stops") and "31.75" in text for text in texts)
    assert any(text.startswith("fault onset: 2 s front") for text in texts)  # from the record
    left = [ax for ax in fig.axes if ax.get_position().x0 < 0.4]
    right = [ax for ax in fig.axes if ax.get_position().x0 > 0.4]
    assert len(left) == len(right) == 2  # elevation and pitch, full and zoomed
    full, zoom = left[0], right[0]
    assert full.get_ylim()[1] > 30.0  # the stops are on the full panel
    assert zoom.get_ylim()[1] < 0.5  # the zoom has its own, small scale
    assert (
        min(line.get_xdata().min() for line in zoom.get_lines() if line.get_label() == "analytic")
        >= 5.0
    )


def test_overlay_has_the_residual(tmp_path: Path, figures: list) -> None:
    analytic = run()
    mujoco = run()
    mujoco.x[:, 0] += 2e-4 * np.sin(analytic.t)  # 0.011 deg of mismatch
    plots.plot_angles(
        {"mujoco": mujoco, "analytic": analytic},
        tmp_path / "o.png",
        title="MuJoCo rig vs analytic model",
    )
    fig = figures[0]
    texts = legend_texts(fig)
    assert "elevation: mujoco − analytic" in texts and "pitch: mujoco − analytic" in texts
    residuals = [
        line
        for ax in fig.axes
        for line in ax.get_lines()
        if line.get_label() == "elevation: mujoco − analytic"
    ]
    assert len(residuals) == 2  # full time, and zoomed on t >= 5 s
    full, zoom = sorted(residuals, key=lambda line: line.get_xdata().min())
    assert np.nanmax(np.abs(full.get_ydata())) == pytest.approx(np.degrees(2e-4), rel=0.05)
    assert zoom.get_xdata().min() >= 5.0
    assert zoom.axes.get_ylabel() == "(deg)"  # 0.011 deg: still degrees
    pitch = [line for line in zoom.axes.get_lines() if line.get_label().startswith("pitch")]
    assert np.abs(pitch[0].get_ydata()).max() == 0.0  # no pitch mismatch here
    assert len(fig.axes) == 4  # elevation, pitch, their differences; the zoom beside
    # a difference of microdegrees is drawn in microdegrees
    mujoco.x[:, 0] = analytic.x[:, 0] + 3e-9 * np.sin(analytic.t)
    plots.plot_angles({"mujoco": mujoco, "analytic": analytic}, tmp_path / "u.png")
    assert {ax.get_ylabel() for ax in figures[1].axes} >= {"(µdeg)"}
    # several designs (the paper's figures) have no residual and no zoom
    plots.plot_angles({"nominal": analytic, "integrated": mujoco}, tmp_path / "p.png")
    assert len(figures[2].axes) == 2
    with pytest.raises(ValueError, match="residual"):
        plots.plot_angles({"a": analytic, "b": mujoco}, tmp_path / "x.png", residual="c")


def test_fault_estimates_explain_f0(tmp_path: Path, figures: list) -> None:
    plots.plot_fault_estimates({"integrated": run()}, tmp_path / "f.png")
    texts = legend_texts(figures[0])
    assert "composite fault f0 = u - u0\n(fault + saturation)" in texts
    assert "estimate f_hat" in texts


def test_paper_style_calls_still_work(tmp_path: Path) -> None:
    """The paper report's calls: several designs per figure, positional title."""
    sel = {"nominal": run(fhat=False), "separated": run(), "integrated": run()}
    fe = {k: v for k, v in sel.items() if k != "nominal"}
    for path in (
        plots.plot_angles(sel, tmp_path / "a.png", "case 3"),
        plots.plot_efforts(sel, tmp_path / "e.png", "case 3"),
        plots.plot_fault_estimates(fe, tmp_path / "f.png", "case 3"),
    ):
        not_blank(path)


def test_a_fault_touching_zero_is_not_ended() -> None:
    """Case 3's back fault sin(t/2) + sin(t)/2 has a double zero at 2 pi (|fa| ~ 1e-11)."""
    t = np.arange(20000) * 1e-3
    fa = np.zeros((20000, 2))
    fa[:, 1] = np.sin(0.5 * t) + 0.5 * np.sin(t)
    assert np.abs(fa[6280:6286, 1]).min() < 1e-9
    assert plots.markers_from_faults(t, fa) == [FaultMarker(0.001, "onset", ("back",))]


def test_a_plot_that_fails_midway_leaves_nothing_under_its_final_name(
    tmp_path: Path, monkeypatch
) -> None:
    """Issue 18: ``plots._save`` (now ``figures.save_png``) wrote the PNG in place, so a
    failure (a full disk, a kill) left a partial file under the final name. Now it writes a temporary name and renames."""
    from matplotlib.figure import Figure

    def broken(self, fname, **kw):
        data = b"\x89PNG partial"
        if hasattr(fname, "write"):
            fname.write(data)
        else:
            Path(fname).write_bytes(data)
        raise OSError("No space left on device")

    monkeypatch.setattr(Figure, "savefig", broken)
    target = tmp_path / "angles.png"
    with pytest.raises(OSError, match="No space"):
        plots.plot_angles({"run": run(2.0)}, target)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    plots.plot_angles({"run": run(2.0)}, target)
    assert [p.name for p in tmp_path.iterdir()] == ["angles.png"]
    not_blank(target)
