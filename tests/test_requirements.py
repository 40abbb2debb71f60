"""Requirements: STL robustness against hand-computed values and against rtamt, the signal
vocabulary of a run, requirement checks in study files, and robustness stored per run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("rtamt")

from heli_mj.jobs.study import Store, Study, StudyError, load_study, run_study  # noqa: E402
from heli_mj.records import requirements as rq  # noqa: E402
from heli_mj.records import stl  # noqa: E402
from heli_mj.records.trajectory import Trajectory  # noqa: E402

XY = {"x", "y"}


def _rho(text: str, env: dict, dt: float = 1.0) -> np.ndarray:
    n = len(next(iter(env.values())))
    return stl.robustness_signal(stl.parse(text, set(env)), env, dt, n)


# -- hand-computed robustness on short signals ------------------------------------------


def test_bounded_always_by_hand():
    # always[0:2](x <= 1) at sample k: min over samples k..k+2 of 1 - x (+inf past the end)
    x = np.array([0.0, 0.5, 2.0, 0.2, -1.0, 0.7])
    rho = _rho("always[0:2](x <= 1)", {"x": x})
    # k=0: min(1, .5, -1) = -1; k=1: min(.5, -1, .8) = -1; k=2: min(-1, .8, 2) = -1;
    # k=3: min(.8, 2, .3) = .3; k=4: min(2, .3) = .3; k=5: .3 (the window runs off the end)
    np.testing.assert_allclose(rho, [-1.0, -1.0, -1.0, 0.3, 0.3, 0.3], rtol=0, atol=1e-15)
    assert rho[0] == -1.0  # the requirement's value: violated by 1 (x reaches 2 at t = 2)
    # in seconds: the same bounds on a 0.5 s period are samples 0..4
    rho_half = _rho("always[0:2](x <= 1)", {"x": x}, dt=0.5)
    assert rho_half[0] == -1.0 and rho_half[3] == pytest.approx(0.3)  # min(.8, 2, .3)


def test_implication_with_eventually_by_hand():
    # always((x >= 1.5) -> eventually[0:1](y >= 1)): the antecedent holds only at k = 2,
    # where y reaches 1.5 at k = 3 (margin 0.5); elsewhere -(x - 1.5) >= 0.5 dominates.
    x = np.array([0.0, 0.5, 2.0, 0.2, -1.0, 0.7])
    y = np.array([0.0, 0.0, 0.0, 1.5, 0.0, 0.0])
    text = "always((x >= 1.5) -> eventually[0:1](y >= 1))"
    node = stl.parse(text, XY)
    # at k = 2: max(-(2 - 1.5), max(y[2], y[3]) - 1) = max(-0.5, 0.5) = 0.5
    # at k = 4: max(-(-1 - 1.5), ...) = 2.5; the min over all k is 0.5
    assert stl.robustness(node, {"x": x, "y": y}, 1.0, 6) == pytest.approx(0.5)
    # until: (x <= 1) until[0:3] (y >= 1) needs y >= 1 at k = 3 with x <= 1 on 0..2; x[2] = 2
    # breaks it by 1: max_m min(y[m] - 1, min(1 - x[0..m-1])) = -1
    u = stl.robustness(stl.parse("(x <= 1) until[0:3] (y >= 1)", XY), {"x": x, "y": y}, 1.0, 6)
    assert u == pytest.approx(-1.0)


def test_requirement_on_a_hand_made_trajectory():
    n = 10
    traj = Trajectory.empty(n, Ts=0.1)
    elev = np.array([5.0, 3.0, 1.5, 0.9, 0.4, -0.2, 0.3, -0.5, 0.1, 0.0])  # deg
    traj.x[:] = 0.0
    traj.x[:, 0] = np.radians(elev)
    traj.r[:] = 0.0
    traj.contact[:] = False
    for name in ("u_ctrl", "u0", "v", "u", "y"):
        getattr(traj, name)[:] = 0.0
    sig = rq.run_signals(traj, dt=0.1, duration=1.0)
    req = rq.compile_requirement(
        "settle", "always[0.4:0.9](abs(elev_err_deg) <= 1)", dt=0.1, duration=1.0
    )
    # samples 4..9: max |elev| = 0.5 -> margin 1 - 0.5
    assert req.robustness(sig) == pytest.approx(0.5)
    early = rq.compile_requirement(
        "early", "always[0.2:0.4](abs(elev_deg) <= 1)", dt=0.1, duration=1.0
    )
    assert early.robustness(sig) == pytest.approx(1.0 - 1.5)
    # A record that ended early (divergence) is held at its last sample to the duration.
    short = traj.truncate(3)
    held = rq.run_signals(short, dt=0.1, duration=1.0)
    assert held["elev_deg"].shape == (10,)
    assert held["elev_deg"][-1] == pytest.approx(1.5)
    assert req.robustness(held) == pytest.approx(1.0 - 1.5)
    # No fault estimate: the fault-estimate signals and what reads them are NaN (n/a).
    fe = rq.compile_requirement("fe", "always(abs(fe_front) <= 1)", dt=0.1, duration=1.0)
    assert math.isnan(fe.robustness(sig))
    # No fault in the scenario: the time since onset is -inf, the implication vacuous.
    vac = rq.compile_requirement(
        "v", "always((since_fault_s >= 0) -> (elev_deg <= 1))", dt=0.1, duration=1.0
    )
    assert vac.robustness(sig) == math.inf
    onset = rq.run_signals(traj, dt=0.1, duration=1.0, fault_onset_s=0.25)
    # k: max(-(t - 0.25), 1 - elev): 0.25, 0.15, 0.05 (elev 1.5 at 0.2 s, 0.05 s before the
    # onset), 0.1 (elev 0.9 after it), then larger: the minimum is 0.05
    assert vac.robustness(onset) == pytest.approx(0.05)


# -- numpy against rtamt ------------------------------------------------------------------

FORMULAS = [
    "always[{a}:{b}](x <= 0.5)",
    "eventually[{a}:{b}](y >= 0.5)",
    "(x <= 1.0) until[{a}:{b}] (y >= 0.5)",
    "always((x >= 1.0) -> eventually[{a}:{b}](y >= 0.5))",
    "once[{a}:{b}](x > 0)",
    "historically[{a}:{b}](abs(x - y) < 1)",
    "(x <= 1) since[{a}:{b}] (y > 0)",
    "(x <= 1) since (y > 0)",
    "(x <= 1) until (y > 0)",
    "prev(x <= 0) and next(y >= 0)",
    "rise(x > 0) or fall(y > 0)",
    "once(x > 1) iff historically(y < 1)",
    "not (x == 0.3) xor (y !== 0.2)",
    "eventually(x * 2 - y / 3 + 1 > abs(y))",
    "always[{a}:{b}](eventually[{a}:{b}](x > 0))",
]


def test_numpy_equals_rtamt_on_random_signals():
    """Whole robustness signals, +-inf tails included, bit for bit."""
    rng = np.random.default_rng(2)
    checked = 0
    for trial in range(40):
        n = int(rng.integers(2, 30))
        env = {"x": rng.normal(size=n), "y": rng.normal(size=n)}
        dt = (1.0, 0.001, 0.25)[trial % 3]
        a = int(rng.integers(0, 4))
        b = a + int(rng.integers(0, 6))
        for f in FORMULAS:
            text = f.format(a=f"{a * dt:g}", b=f"{b * dt:g}")
            node = stl.parse(text, XY)
            mine = stl.robustness_signal(node, env, dt, n)
            ref = stl.rtamt_robustness(text, env, dt)
            assert np.array_equal(mine, ref), (text, n, dt, mine, ref)
            assert stl.robustness(node, env, dt, n) == ref[0], text
            checked += 1
    assert checked == 40 * len(FORMULAS)


def test_numpy_equals_rtamt_on_a_run():
    from heli_mj.jobs.experiment import run_experiment
    from heli_mj.settings import RunConfig

    exp = run_experiment(RunConfig(plant="analytic", case="case3", gains="paper", duration=3.0))
    sig = rq.experiment_signals(exp)
    for text in (
        "always[1:3](abs(elev_err_deg) <= 5 and abs(pitch_err_deg) <= 5)",
        "always((since_fault_s >= 1) -> (abs(fe_front) <= 0.5))",
        "eventually[0:2](abs(pitch_rate_deg_s) < 1)",
    ):
        req = rq.compile_requirement("r", text, dt=exp.config.dt_control, duration=3.0)
        env = {k: sig[k] for k in req.node.signals()}
        assert req.robustness(sig) == stl.rtamt_robustness(text, env, exp.config.dt_control)[0]


# -- checks ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("always(elv_deg < 1)", "unknown signal 'elv_deg'; signals: at_stop"),
        ("always(elev_deg < 1", "not a formula rtamt can parse (1:19: Syntax ERROR"),
        ("elev_deg", "expected a formula where 'elev_deg' stands"),
        ("always[0.0005:1](elev_deg < 1)", "0.0005 s is not a whole number of control periods"),
        ("always[1:0.5](elev_deg < 1)", "bounds must satisfy 0 <= lower <= upper"),
        ("always[2:6](elev_deg < 1)", "looks 6 s ahead but a run lasts 5 s"),
        ("", "expected a formula"),
    ],
)
def test_bad_requirements_are_one_line(tmp_path, text, match):
    body = (
        'plant = "analytic"\ndesigns = ["integrated"]\ngains = ["paper"]\n'
        f'cases = ["case3"]\nduration = 5.0\n[requirements]\nr = {json.dumps(text)}\n'
    )
    path = tmp_path / "s.toml"
    path.write_text(body)
    with pytest.raises(StudyError) as info:
        load_study(path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and "requirements.r: " in msg and match in msg, msg


def test_requirements_file_and_name_checks(tmp_path):
    (tmp_path / "reqs.toml").write_text(
        '[requirements]\nsettle = "always[1:2](abs(elev_deg) <= 30)"\n'
    )
    base = (
        'plant = "analytic"\ndesigns = ["integrated"]\ngains = ["paper"]\n'
        'cases = ["case3"]\nduration = 2.0\n'
    )
    (tmp_path / "s.toml").write_text(base + 'requirements = "reqs.toml"\n')
    study = load_study(tmp_path / "s.toml")
    assert [r.name for r in study.requirements] == ["settle"]
    assert study.requirement("settle").horizon_s == 2.0
    with pytest.raises(StudyError, match="no requirement 'other'; the study has: settle"):
        study.requirement("other")
    (tmp_path / "b.toml").write_text(base + '[requirements]\n"bad name" = "always(t >= 0)"\n')
    with pytest.raises(StudyError, match="must be letters, digits and _"):
        load_study(tmp_path / "b.toml")
    (tmp_path / "c.toml").write_text(base + 'requirements = "none.toml"\n')
    with pytest.raises(StudyError, match="requirements file 'none.toml' not found"):
        load_study(tmp_path / "c.toml")


# -- stored per run, shown in the summary ------------------------------------------------


def test_robustness_is_stored_per_run_and_summarised(tmp_path):
    study = Study.from_dict(
        {
            "plant": "analytic",
            "designs": ["integrated", "nominal"],
            "gains": ["corrected"],
            "cases": ["case3", "case1"],
            "duration": 4.0,
            "vary": {"params": {"K_f": {"values": [0.9, 1.1], "relative": True}}},
            "requirements": {
                "settle": "always[2:4](abs(elev_err_deg) <= 2 and abs(pitch_err_deg) <= 2)",
                "tracked": "always((since_fault_s >= 1) -> (abs(fe_front) <= 0.5))",
            },
        }
    )
    out = tmp_path / "out"
    assert run_study(study, out, jobs=1).complete
    with Store.open_existing(out) as s:
        rows = s.rows()
    assert {"rho.settle", "rho.tracked"} <= set(rows[0])
    from heli_mj.jobs.experiment import run_experiment
    from heli_mj.settings import RunConfig

    for row in rows[:2]:  # the stored value is the value of the run, replayed
        exp = run_experiment(RunConfig.from_dict(json.loads(row["config"])))
        vals = rq.evaluate(study.requirements, rq.experiment_signals(exp))
        assert row["rho.settle"] == vals["settle"] and row["rho.tracked"] == vals["tracked"]
    case1 = [r for r in rows if r["case"] == "case1"]
    assert all(r["rho.tracked"] == math.inf for r in case1)  # no fault: vacuously true
    from heli_mj.jobs.study.report import write_report

    summary = write_report(out)["summary"].read_text()
    assert "## Requirements" in summary and "`always[2:4](abs(elev_err_deg) <= 2" in summary
    assert (
        "| integrated | corrected | case1 | `tracked` | 2 | 2 | 100.0 % | 34.2-100.0 % | +inf |"
        in summary
    )
    assert "| design | gains | case | runs | successes | rate | 95 % CI |" in summary


def test_every_signal_is_documented():
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "falsify.md").read_text()
    for name, (unit, meaning, _) in rq.SIGNALS.items():
        assert f"| `{name}` | {unit} | {meaning} |" in doc, name
