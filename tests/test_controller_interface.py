"""The controller interface a porting user reads (docs/controllers.md): the rig description,
the conventions table checked on the rig, extended and callable references, travel runaway.

Physics checks compare with independent truths: MuJoCo's own mass matrix, the equations of
motion written here (thrust K_f v at L_a, L_h), finite differences of the references.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from heli_mj.jobs.experiment import RunConfig, make_plant, rig_info
from heli_mj.loop.controller import ControllerError
from heli_mj.loop.factory import load_controller, wants_rig
from heli_mj.loop.rig_info import RigInfo
from heli_mj.loop.simulate import simulate
from heli_mj.plants.analytic import AnalyticPlant
from heli_mj.plants.base import (
    TRAVEL_RATE_LIMIT,
    TRAVEL_RUNAWAY,
    TRAVEL_TURNS,
    TRAVEL_TURNS_LIMIT,
    divergence_code,
    divergence_reason,
)
from heli_mj.plants.presets import get_preset
from heli_mj.plants.rig import RigIndex, build_model
from heli_mj.tasks.derivatives import SmoothProfile, index, width
from heli_mj.tasks.reference import builtin_profile, reference_at
from heli_mj_controllers.faults import builtin_scenario
from heli_mj_controllers.params import HeliParams

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "controllers.md").read_text()
RIGS = ("paper", "quanser")


# -- the factory -----------------------------------------------------------------


def _write(tmp_path: Path, body: str) -> str:
    path = tmp_path / "ctrl.py"
    path.write_text(
        "import numpy as np\n\n"
        "class C:\n"
        "    def __init__(self, Ts, rig=None):\n"
        "        self.Ts, self.rig = Ts, rig\n"
        "    def reset(self):\n"
        "        pass\n"
        "    def step(self, t, y, r):\n"
        "        return np.zeros(2)\n\n" + body
    )
    return str(path)


@pytest.mark.parametrize(
    ("factory", "gets_rig"),
    [
        ("def make(params, Ts):\n    return C(Ts)\n", False),
        ("def make(params, Ts, rig):\n    return C(Ts, rig)\n", True),
        ("def make(params, Ts, *, rig=None):\n    return C(Ts, rig)\n", True),
        ("def make(params, Ts, info):\n    return C(Ts, info)\n", True),
        ("def make(params, Ts, **kw):\n    return C(Ts, kw.get('rig'))\n", False),
    ],
)
def test_plumbing_a_factory_gets_the_rig_when_it_declares_it(tmp_path, factory, gets_rig):
    """Plumbing: today's (params, Ts) factories keep working; a third parameter or
    ``rig=`` gets the run's description."""
    path = _write(tmp_path, factory)
    rig = rig_info(RunConfig(rig="quanser"))
    ctrl = load_controller(f"{path}:make", rig.params, 1e-3, rig=rig)
    assert (ctrl.rig is rig) is gets_rig


def test_a_factory_asking_for_the_rig_that_raises_is_one_line(tmp_path):
    path = _write(tmp_path, "def make(params, Ts, rig):\n    raise ValueError('no trim')\n")
    with pytest.raises(
        ControllerError,
        match=r"make\(params, Ts, rig\) raised ValueError: "
        "no trim",
    ):
        load_controller(f"{path}:make", get_preset("paper").params, 1e-3)


def test_plumbing_wants_rig_reads_signatures():
    assert wants_rig(print) is None or wants_rig(print) in ("keyword", "positional")
    assert wants_rig(lambda params, Ts: None) is None
    assert wants_rig(lambda params, Ts, rig=None: None) == "keyword"
    assert wants_rig(lambda *a: None) is None


def test_the_run_hands_the_resolved_rig_to_the_factory(tmp_path):
    path = _write(
        tmp_path,
        "SEEN = []\ndef make(params, Ts, rig):\n    SEEN.append(rig)\n    return C(Ts, rig)\n",
    )
    from heli_mj.jobs.experiment import make_run_controller

    cfg = RunConfig(
        plant="mujoco",
        rig="quanser",
        controller=f"{path}:make",
        sensor={"encoder_counts": [4096, 4096, 8192]},
        command={"limit_V": 10.0},
    )
    ctrl, _ = make_run_controller(cfg)
    rig = ctrl.rig
    assert isinstance(rig, RigInfo) and rig.preset == "quanser" and rig.plant == "mujoco"
    assert rig.encoder_counts == (4096, 4096, 8192) and rig.command_limit_V == 10.0
    assert rig.encoder_resolution_rad()[2] == pytest.approx(2 * math.pi / 8192, rel=1e-15)
    # the trim of the issue (+7.46 V), from Quanser's compiled model
    assert rig.trim_voltage_V == pytest.approx(7.4556, abs=5e-4)
    assert rig.Ts_s == 1e-3 and rig.params is get_preset("quanser").params


# -- the rig description against the rig ----------------------------------------


def _mass_matrix(model: mujoco.MjModel, eps: float) -> tuple[np.ndarray, RigIndex]:
    idx = RigIndex.of(model)
    data = mujoco.MjData(model)
    # the elevation hinge's axis is -y: qpos = eps (docs/controllers.md, conventions)
    data.qpos[idx.qpos["elevation"]] = eps
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return M, idx


@pytest.mark.parametrize("rig", RIGS)
@pytest.mark.parametrize("eps_deg", [-25.0, 0.0, 20.0])
def test_travel_inertia_is_mujocos_mass_matrix(rig, eps_deg):
    """J_lambda(eps) of the description is the travel entry of MuJoCo's mass matrix
    (pitch 0), within 1 % (the fit of assets/README.md)."""
    info = rig_info(RunConfig(rig=rig))
    M, idx = _mass_matrix(build_model(info.params, preset=rig), math.radians(eps_deg))
    j = idx.qvel["travel"]
    assert info.J_lambda(math.radians(eps_deg)) == pytest.approx(M[j, j], rel=0.01)


@pytest.mark.parametrize("rig", RIGS)
def test_elevation_and_pitch_inertias_are_mujocos(rig):
    info = rig_info(RunConfig(rig=rig))
    M, idx = _mass_matrix(build_model(info.params, preset=rig), 0.0)
    e, p = idx.qvel["elevation"], idx.qvel["pitch"]
    assert M[e, e] == pytest.approx(info.J_eps_kg_m2, rel=0.01)
    assert M[p, p] == pytest.approx(info.J_p_kg_m2, rel=0.01)


# -- the conventions table, on the rig --------------------------------------------


def _accelerations(plant, x0, v, n=10):
    """Mean accelerations [eps'', p'', lambda''] over n periods from rest, rad/s^2
    (x = x0 + a T^2 / 2)."""
    plant.reset(np.asarray(x0, dtype=float))
    for k in range(n):
        plant.step(k * 1e-3, np.asarray(v, dtype=float))
    x, T = plant.state(), n * 1e-3
    return 2.0 * (x[[0, 1, 4]] - np.asarray(x0)[[0, 1, 4]]) / T**2


def _plant(kind, rig):
    cfg = RunConfig(plant=kind, rig=rig, disturbance_scale=0.0)
    return make_plant(cfg, cfg.plant_heli_params()), rig_info(cfg)


@pytest.mark.parametrize("rig", RIGS)
@pytest.mark.parametrize("kind", ["mujoco", "analytic"])
def test_conventions_inputs_are_volts_per_motor_front_raises_elevation_and_pitch(kind, rig):
    """The table's input rows: u = [front, back] volts; each volt of either motor raises
    elevation by b1 = K_f L_a / J_eps; the front one raises pitch by b2 = K_f L_h / J_p,
    the back one lowers it; the trim voltage holds the rig level. Within 8 %: on MuJoCo
    the helicopter's own inertia couples pitch and elevation (5 % on pitch)."""
    plant, info = _plant(kind, rig)
    p, vt = info.params, info.trim_voltage_V
    rest = np.zeros(6)
    at_trim = _accelerations(plant, rest, [vt, vt])
    assert np.abs(at_trim[:2]).max() < 0.02 * p.b1  # trim: level and at rest
    for motor, pitch_sign in ((0, +1), (1, -1)):
        v = [vt, vt]
        v[motor] += 1.0
        a = _accelerations(plant, rest, v) - at_trim
        assert a[0] == pytest.approx(p.K_f * p.L_a / p.J_eps, rel=0.08)
        assert a[1] == pytest.approx(pitch_sign * p.K_f * p.L_h / p.J_p, rel=0.08)
    if info.arm_moment_kg_m > 0:  # nose heavy: with no input the arm falls
        assert _accelerations(plant, rest, [0.0, 0.0])[0] < -0.5 * vt * 2 * p.b1


@pytest.mark.parametrize("rig", RIGS)
@pytest.mark.parametrize("kind", ["mujoco", "analytic"])
def test_conventions_positive_pitch_gives_negative_travel_acceleration(kind, rig):
    """lambda'' = -K_f L_a (v_f + v_b) sin p / J_lambda(eps) (the table's travel row), within
    12 %: J_lambda is the description's at pitch 0, the rig is at 10 deg."""
    plant, info = _plant(kind, rig)
    p = info.params
    pitch = math.radians(10.0)
    v = 3.0 + info.trim_voltage_V / math.cos(pitch)
    a = _accelerations(plant, [0.0, pitch, 0, 0, 0, 0], [v, v])
    expected = -p.K_f * p.L_a * 2 * v * math.sin(pitch) / info.J_lambda(0.0)
    assert a[2] < 0
    assert a[2] == pytest.approx(expected, rel=0.12)


def test_conventions_positive_angles_on_the_mjcf():
    """Positive elevation lifts the helicopter, positive pitch lifts the front motor,
    positive travel turns the arm counter-clockwise seen from above (MJCF kinematics)."""
    model = build_model()
    data = mujoco.MjData(model)
    idx = RigIndex.of(model)
    heli = model.body("helicopter").id
    front = model.site("front_rotor").id
    mujoco.mj_kinematics(model, data)
    h0, f0 = data.xpos[heli].copy(), data.site_xpos[front].copy()
    assert h0[0] > 0.5  # the helicopter sits on +x at rest; the front motor on +y of it
    assert f0[1] - h0[1] > 0.1
    for joint, check in (
        ("elevation", lambda h, f: h[2] - h0[2] > 0.05),
        ("pitch", lambda h, f: (f[2] - h[2]) - (f0[2] - h0[2]) > 0.02),
        ("travel", lambda h, f: h[1] - h0[1] > 0.05),
    ):
        data.qpos[:] = 0.0
        data.qpos[idx.qpos[joint]] = math.radians(10.0)
        mujoco.mj_kinematics(model, data)
        assert check(data.xpos[heli], data.site_xpos[front]), joint


def test_the_heliparams_fields_listed_in_the_docs_are_the_dataclass():
    """docs/controllers.md lists every HeliParams field with its unit, and no other."""
    section = DOC.split("### HeliParams fields", 1)[1].split("\n## ", 1)[0]
    listed = re.findall(r"^\| `(\w+)` \|", section, flags=re.M)
    assert listed == [f.name for f in dataclasses.fields(HeliParams)]


def test_the_rig_fields_listed_in_the_docs_are_the_dataclass():
    section = DOC.split("### RigInfo fields", 1)[1].split("\n### ", 1)[0]
    listed = re.findall(r"^\| `(\w+)` \|", section, flags=re.M)
    assert listed == [f.name for f in dataclasses.fields(RigInfo)]


# -- references ------------------------------------------------------------------


def test_smooth_profile_derivatives_are_finite_differences_and_rest_at_knots():
    prof = SmoothProfile.from_degrees(
        {"elevation": [[1, 0], [3, 10]], "travel": [[0, 0], [2, 60], [4, 30]]}
    )
    h = 1e-4
    for t in (1.3, 2.1, 2.7, 3.5):
        r = prof(t)
        for axis in (0, 2):
            for k in range(4):
                fd = (prof(t + h)[index(axis, k)] - prof(t - h)[index(axis, k)]) / (2 * h)
                scale = max(1.0, abs(r[index(axis, k + 1)]))
                assert r[index(axis, k + 1)] == pytest.approx(fd, abs=1e-5 * scale)
    for t in (1.0, 3.0):  # at rest at its knots: every derivative 0
        r = prof(t)
        assert all(abs(r[index(0, k)]) < 1e-9 for k in range(1, 5))
    assert prof(3.0)[0] == pytest.approx(math.radians(10.0), abs=1e-15)
    assert prof(5.0)[4] == pytest.approx(math.radians(30.0), abs=1e-15)
    # the closed form in the middle of a transition: s'(1/2) = 315/128, times dv / T
    assert prof(2.0)[index(0, 1)] == pytest.approx(math.radians(10) / 2 * 315 / 128, rel=1e-12)


def test_piecewise_linear_rates_are_finite_differences():
    table = builtin_profile("lab").table()
    r, rp, rm = np.zeros(6), np.zeros(6), np.zeros(6)
    h = 1e-5
    for t in (5.0, 17.3, 22.0, 40.0, 50.0):
        reference_at(t, table, r)
        reference_at(t + h, table, rp)
        reference_at(t - h, table, rm)
        for v, d in ((0, 2), (1, 3), (4, 5)):
            assert r[d] == pytest.approx((rp[v] - rm[v]) / (2 * h), abs=1e-8)


class _Recorder:
    Ts = 1e-3
    name = "recorder"

    def __init__(self, order=1):
        self.reference_order = order
        self.seen = []

    def reset(self):
        self.seen = []

    def step(self, t, y, r):
        self.seen.append(np.array(r))
        return np.zeros(2)


def test_a_controller_asking_for_order_4_gets_15_entries_first_6_unchanged():
    plant = AnalyticPlant()
    lab = builtin_profile("lab")
    plain, ext = _Recorder(1), _Recorder(4)
    for ctrl in (plain, ext):
        simulate(
            plant, ctrl, builtin_scenario("case1"), np.zeros(4), 20.0, reference_table=lab.table()
        )
    a, b = np.array(plain.seen), np.array(ext.seen)
    assert a.shape == (20000, 6) and b.shape == (20000, width(4)) == (20000, 15)
    np.testing.assert_array_equal(b[:, :6], a)
    assert not b[:, 6:].any()  # piecewise linear: higher derivatives 0 between knots


def test_a_callable_reference_reaches_the_controller_and_the_record():
    prof = SmoothProfile.from_degrees({"elevation": [[0, 0], [1, 8]]})
    ctrl = _Recorder(4)
    tr = simulate(
        AnalyticPlant(), ctrl, builtin_scenario("case1"), np.zeros(4), 1.5, reference=prof
    )
    seen = np.array(ctrl.seen)
    t = np.arange(1500) * 1e-3
    expected = np.array([prof(ti) for ti in t])
    np.testing.assert_array_equal(seen, expected)
    np.testing.assert_array_equal(tr.r, expected[:, :6])
    with pytest.raises(ValueError, match="compiled"):
        simulate(
            AnalyticPlant(),
            ctrl,
            builtin_scenario("case1"),
            np.zeros(4),
            0.1,
            reference=prof,
            loop="compiled",
        )
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        simulate(
            AnalyticPlant(),
            ctrl,
            builtin_scenario("case1"),
            np.zeros(4),
            0.1,
            reference=lambda t: np.zeros(3),
        )


def test_a_bad_reference_order_is_one_line():
    with pytest.raises(ControllerError, match="reference_order must be an integer from 1 to 4"):
        simulate(AnalyticPlant(), _Recorder(7), builtin_scenario("case1"), np.zeros(4), 0.1)


# -- travel runaway ---------------------------------------------------------------


def test_travel_runaway_codes_at_their_thresholds():
    x = np.zeros(6)
    x[4] = 0.999 * TRAVEL_TURNS_LIMIT * 2 * math.pi
    assert divergence_code(x, 0.0, 0.0, True) == 0
    x[4] = 1.001 * TRAVEL_TURNS_LIMIT * 2 * math.pi
    assert divergence_code(x, 0.0, 0.0, True) == TRAVEL_TURNS
    assert divergence_reason(TRAVEL_TURNS) == "runaway: travel exceeded 3 turns (1080 deg)"
    x[4], x[5] = 0.0, -1.001 * TRAVEL_RATE_LIMIT
    assert divergence_code(x, 0.0, 0.0, True) == TRAVEL_RUNAWAY
    assert "2 turns/s" in divergence_reason(TRAVEL_RUNAWAY)


def test_a_travel_loop_of_the_wrong_sign_is_a_divergence():
    """The issue's defect: an outside PID without the travel flip spun the arm 2207 deg in
    20 s and the run was not diverged. Here a travel PD that believes positive pitch gives
    positive travel acceleration (the flip missing) chases a 30 deg travel step."""

    class WrongTravelSign:
        Ts = 1e-3

        def __init__(self, info):
            self.p, self.vt = info.params, info.trim_voltage_V

        def reset(self):
            pass

        def step(self, t, y, r):
            eps, p, deps, dp, lam, dlam = y
            # travel PD: pitch reference with the wrong sign (no flip)
            p_ref = max(-0.5, min(0.5, 1.0 * (math.radians(30) - lam) - 0.8 * dlam))
            common = self.vt - 20.0 * eps - 8.0 * deps
            diff = 8.0 * (p_ref - p) - 2.0 * dp
            return np.array([common + diff, common - diff])

    cfg = RunConfig(plant="analytic", rig="quanser")
    plant = make_plant(cfg, cfg.plant_heli_params())
    tr = simulate(
        plant, WrongTravelSign(rig_info(cfg)), builtin_scenario("case1"), np.zeros(4), 20.0
    )
    assert tr.diverged
    assert tr.meta["diverged_reason"] in (
        divergence_reason(TRAVEL_TURNS),
        divergence_reason(TRAVEL_RUNAWAY),
    )
    assert tr.n < 20000


# -- the ported lab LQR (examples/controllers/lqr_lab.py) ---------------------------


def test_the_ported_lab_lqr_tracks_travel_on_the_quanser_rig():
    """Written from docs/controllers.md and the rig alone: on the analytic quanser rig it
    holds level on the trim and follows a 20 deg travel step within 2 deg after 15 s (the
    travel sign of the table; with it wrong the run would be a runaway)."""
    pytest.importorskip("control")
    from heli_mj.tasks.reference import Reference

    cfg = RunConfig(
        plant="analytic",
        rig="quanser",
        controller=str(ROOT / "examples/controllers/lqr_lab.py") + ":make",
    )
    from heli_mj.jobs.experiment import make_run_controller

    ctrl, _ = make_run_controller(cfg)
    assert ctrl.with_travel
    step = Reference.from_degrees({"travel": [[0, 0], [1, 0], [1, 20]]})
    tr = simulate(
        make_plant(cfg, cfg.plant_heli_params()),
        ctrl,
        builtin_scenario("case1"),
        np.zeros(4),
        20.0,
        reference=step,
    )
    assert not tr.diverged
    late = tr.t >= 15.0
    assert np.abs(np.degrees(tr.x[late, 4]) - 20.0).max() < 2.0
    assert np.abs(np.degrees(tr.x[late, 0])).max() < 1.0
    assert np.mean(tr.u[late]) == pytest.approx(ctrl.rig.trim_voltage_V, rel=0.05)


@pytest.mark.parametrize(
    ("signal", "match"),
    [
        ([1.0, 2.0, 3.0], r"signal 'e' has shape \(3,\), declared \(2,\)"),
        ("ab", "signal 'e' is not real numbers"),
        (np.zeros((2, 1)), r"signal 'e' has shape \(2, 1\), declared \(2,\)"),
    ],
)
def test_plumbing_the_fast_signal_copy_still_refuses_wrong_shapes(signal, match):
    """Plumbing: the plain loop's unchecked copy of lists and arrays falls back to the
    checked path, which names the signal."""

    class C:
        Ts = 1e-3
        signal_shapes = {"e": (2,)}

        def reset(self):
            pass

        def step(self, t, y, r):
            return [1.0, 1.0]  # a list of two numbers is an output too

        def signals(self):
            return {"e": signal}

    with pytest.raises(ControllerError, match=match):
        simulate(AnalyticPlant(), C(), builtin_scenario("case1"), np.zeros(4), 0.01)


def test_a_run_takes_a_callable_reference_from_the_python_api():
    """run_experiment(cfg, reference=f): the built-in design follows f in the plain loop."""
    from heli_mj.jobs.experiment import run_experiment

    prof = SmoothProfile.from_degrees({"elevation": [[0, 0], [1, 5]]})
    exp = run_experiment(RunConfig(plant="analytic", case="case1", duration=2.0), reference=prof)
    tr = exp.trajectory
    assert tr.meta["loop"] == "plain"
    np.testing.assert_array_equal(tr.r[-1], prof(1.999)[:6])
    assert abs(math.degrees(tr.x[-1, 0]) - 5.0) < 0.5


def test_a_controller_that_leaves_travel_free_is_not_a_runaway_in_a_task_without_travel():
    """The paper's printed gains on case 3 sit on the pitch stop and spin travel past 3
    turns (the paper judges elevation and pitch); the design declares travel_free, so the
    run goes its 20 s. The same spin under a controller that does not declare it is a
    runaway (the rule of the test above), and a travel reference holds every controller
    to it."""
    from heli_mj.jobs.experiment import run_experiment

    cfg = RunConfig(plant="analytic", case="case3", gains="paper", duration=20.0)
    exp = run_experiment(cfg)
    assert exp.controller.travel_free is True
    assert not exp.trajectory.diverged and exp.trajectory.n == 20000
    assert abs(exp.trajectory.x[-1, 4]) > TRAVEL_TURNS_LIMIT * 2 * math.pi  # it does spin
    exp.controller.travel_free = False  # the same controller, held to the rule
    again = run_experiment(cfg, controller=exp.controller)
    assert again.trajectory.diverged
    assert again.trajectory.meta["diverged_reason"] == divergence_reason(TRAVEL_TURNS)
