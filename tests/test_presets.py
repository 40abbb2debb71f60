"""Rig presets (heli_mj.plants.presets): ``paper`` changes nothing, ``quanser`` is Quanser's rig.

Independent truths: the published figures written out again here (1.15 kg, 1.87 kg,
7 / 26 / 18.5 in, 0.1188 N/V), the closed forms of the gravity torque and of Quanser's
point-mass inertias, the entries of Quanser's own compiled linear model and trim
voltage (``q_heli3d_skeleton_data.c``, assets/README.md), and MuJoCo's mass matrix,
bias forces and motion. The preset keeps Quanser's J_e and the magnitude of its arm
moment, nose heavy as the lab's rig, with the arm's own mass and the counterweight
fitted to both (assets/README.md, "Where the published figures disagree", item 3).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from helpers import oracles

from heli_mj.plants import rig
from heli_mj.plants.presets import PAPER, QUANSER, PresetError, get_preset
from heli_mj.settings import ConfigError, RunConfig
from heli_mj_controllers.params import NOMINAL

ROOT = Path(__file__).resolve().parent.parent

# The published figures (Quanser's setup_heli_3d_configuration.m), written out again.
IN = 0.0254
M_H, M_W, K_F, G = 1.15, 1.87, 0.1188, 9.81
L_H, L_A, L_W = 7.0 * IN, 26.0 * IN, 18.5 * IN
#: Quanser's compiled model (q_heli3d_skeleton_data.c): B(4,1), B(5,1), A(6,2), Vo.
QUANSER_B41, QUANSER_B51 = 0.085794874947817359, 0.58101432973052292
QUANSER_A62, QUANSER_VO = -1.2303958542095543, 7.4556381118881161
#: Own inertias the point-mass model leaves out, as a fraction of J_eps and J_travel:
#: the helicopter's 0.002 kg m^2 and the counterweight cylinder's (assets/README.md).
OWN_INERTIA_TOL = 0.005
#: Quanser's point-mass J_e and its arm moment in magnitude, from the published masses;
#: the lab's rig is nose heavy, so the preset's M_x is +|M_X_PUB|.
J_E_PUB = M_W * L_W**2 + 2 * (M_H / 2) * L_A**2
M_X_PUB = M_H * L_A - M_W * L_W  # -0.119253 kg m: the published point masses, tail heavy


@pytest.fixture(scope="module")
def quanser() -> mujoco.MjModel:
    return rig.build_model(QUANSER.params, preset="quanser")


# -- the paper preset is today's rig ------------------------------------------------------


def test_paper_preset_is_table_2_and_the_default():
    assert get_preset("paper") is PAPER and PAPER.params is NOMINAL
    assert RunConfig().rig == "paper" and RunConfig().plant_heli_params() == NOMINAL
    assert PAPER.arm_moment == 0.0 and PAPER.trim_voltage() == 0.0
    assert rig.build_spec().to_xml() == rig.build_spec(preset="paper").to_xml()


def test_rig_paper_changes_no_metric(tmp_path):
    """A short main job with and without --rig paper: metrics.json equal bit for bit but
    the wall time (the baseline against the code before presets: assets/README.md)."""
    from heli_mj.cli import main

    args = ["run", "--duration", "1", "--no-video", "--no-mcap", "--no-overlay-run"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--rig", "paper", "--out", str(tmp_path / "b")]) == 0
    a, b = (json.loads((tmp_path / x / "metrics.json").read_text()) for x in "ab")
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b and "trim_V" not in a


# -- the quanser preset: published geometry ----------------------------------------------


def test_quanser_parameters_are_the_published_figures():
    p = QUANSER.params
    assert (p.K_f, p.L_a, p.L_h, p.g, p.u_max) == (K_F, L_A, L_H, G, 24.0)
    assert p.m_h == 0.0  # no pendulum: every mass on the arm line
    assert (QUANSER.layout.m_heli, QUANSER.layout.L_w) == (M_H, L_W)
    assert QUANSER.encoder_counts == (4096, 4096, 8192) and QUANSER.command_limit_V == 24.0
    assert QUANSER.sample_rate_hz == 500.0


def test_quanser_masses_solve_both_equations():
    """The fitted arm mass m_arm (at L_a, on the pitch axis) and counterweight m_cw keep
    Quanser's J_e and give its arm moment in magnitude, nose heavy:
    (m_h + m_arm) L_a^2 + m_cw L_w^2 = J_e and (m_h + m_arm) L_a - m_cw L_w = +|M_x|."""
    lay = QUANSER.layout
    front = M_H + lay.m_arm
    assert front * L_A**2 + lay.m_cw * L_W**2 == pytest.approx(J_E_PUB, rel=1e-12, abs=0)
    assert front * L_A - lay.m_cw * L_W == pytest.approx(-M_X_PUB, rel=1e-12, abs=0)
    assert QUANSER.arm_moment == pytest.approx(-M_X_PUB, rel=1e-12, abs=0)
    assert QUANSER.arm_moment > 0.0  # nose heavy
    # the closed-form solution, written out again (Cramer's rule on the 2 x 2 system)
    det = -(L_A**2) * L_W - L_W**2 * L_A
    assert front == pytest.approx((-J_E_PUB * L_W + M_X_PUB * L_W**2) / det, rel=1e-12)
    assert lay.m_cw == pytest.approx((-(L_A**2) * M_X_PUB - L_A * J_E_PUB) / det, rel=1e-12)
    # about 0.150 kg of arm on the helicopter side and a 1.573 kg counterweight
    assert round(lay.m_arm, 4) == 0.1501 and round(lay.m_cw, 4) == 1.5734


def test_fit_arm_refuses_what_no_layout_gives():
    from heli_mj.plants.presets import fit_arm

    # the published point masses are the layout with no arm mass, and tail heavy
    lay = fit_arm(M_H, L_A, L_W, J_E_PUB, M_X_PUB)
    assert lay.m_arm == pytest.approx(0.0, abs=1e-14) and lay.m_cw == pytest.approx(M_W, rel=1e-14)
    with pytest.raises(PresetError, match=r"^fit_arm: .* no layout with a non-negative arm"):
        fit_arm(M_H, L_A, L_W, J_E_PUB, M_X_PUB - 0.01)  # less than 1.15 kg at L_a
    with pytest.raises(PresetError, match=r"^fit_arm: .* -0.0\d+ kg at L_w: no layout"):
        fit_arm(M_H, L_A, L_W, J_E_PUB, J_E_PUB / L_A + 0.01)  # more than all of it at L_a
    with pytest.raises(PresetError, match=r"^fit_arm: L_a=0.0 m and L_w=.* must be positive$"):
        fit_arm(M_H, 0.0, L_W, J_E_PUB, 0.1)
    with pytest.raises(PresetError, match=r"^fit_arm: expected finite numbers"):
        fit_arm(M_H, L_A, L_W, float("nan"), 0.1)


def test_quanser_inertias_are_the_point_mass_closed_forms():
    """The preset's model is Quanser's point-mass model at the published 1.15 / 1.87 kg,
    and the fitted layout's inertias equal it: the arm mass is on the pitch axis (J_p
    unchanged) and its travel inertia is J_eps + J_p as in Quanser's formula."""
    J = QUANSER.inertias()
    J_p = 2 * (M_H / 2) * L_H**2
    J_t = M_W * L_W**2 + 2 * (M_H / 2) * (L_A**2 + L_H**2)  # Quanser's J_t
    assert QUANSER.params.J_eps == J_E_PUB and QUANSER.params.J_p == pytest.approx(J_p, rel=1e-14)
    assert J["J_eps"] == pytest.approx(J_E_PUB, rel=1e-14)
    assert J["J_p"] == pytest.approx(J_p, rel=1e-14)
    assert J["J_travel"] == pytest.approx(J_t, rel=1e-14)
    # ... which are Quanser's own compiled linear model: B(4,1), B(5,1) and, with the
    # nose-heavy trim thrust 2 K_f Vo = g M_x / L_a tilted by p, A(6,2) = -g M_x / J_t
    assert K_F * L_A / J_E_PUB == pytest.approx(QUANSER_B41, rel=1e-14)
    assert K_F * L_H / J_p == pytest.approx(QUANSER_B51, rel=1e-14)
    assert -QUANSER.arm_moment * G / J["J_travel"] == pytest.approx(QUANSER_A62, rel=1e-13)
    # the paper's J_eps = 0.91 and J_p = 0.0364 are these, rounded
    assert round(J_E_PUB, 2) == NOMINAL.J_eps and round(J_p, 4) == NOMINAL.J_p


def test_quanser_mass_matrix_at_level(quanser):
    """mj_fullM at eps = p = 0: the closed forms within the own inertias they leave out
    (< 0.5 %), and the closed forms plus those to 1e-9 (the arm mass is a point)."""
    index = rig.RigIndex.of(quanser)
    data = mujoco.MjData(quanser)
    rig.set_state(quanser, data, index, 0.0, 0.0)
    M = np.zeros((quanser.nv, quanser.nv))
    mujoco.mj_fullM(quanser, data, M)
    J = QUANSER.inertias()
    e, p, t = index.elevation, index.pitch, index.travel
    assert M[p, p] == pytest.approx(J["J_p"], rel=1e-12)
    assert M[e, e] == pytest.approx(J["J_eps"], rel=OWN_INERTIA_TOL)
    assert M[t, t] == pytest.approx(J["J_travel"], rel=OWN_INERTIA_TOL)
    own_e = QUANSER.layout.heli_iyy + QUANSER.layout.m_cw * 0.00080625  # heli iyy + cylinder
    assert M[e, e] == pytest.approx(J["J_eps"] + own_e, rel=1e-9)
    off = M - np.diag(np.diag(M))
    assert np.abs(off).max() < 1e-12


@pytest.mark.parametrize("p_deg", [0.0, 20.0])
def test_quanser_gravity_torque_is_the_nose_heavy_cosine(quanser, p_deg):
    """tau_g(eps) = -g |M_x| cos(eps), |M_x| = m_w L_w - m_h L_a of the published figures:
    nose heavy, it pulls the helicopter down (-1.170 N m at level). The helicopter's and
    the arm mass's CoM are on the pitch axis, so pitch changes nothing."""
    eps = np.radians(np.linspace(-31.75, 31.75, 13))
    closed = -G * abs(M_X_PUB) * np.cos(eps)
    assert closed.min() == pytest.approx(-1.170, abs=5e-4)
    mj = np.array([oracles.gravity_torque_elevation(quanser, e, math.radians(p_deg)) for e in eps])
    np.testing.assert_allclose(mj, closed, rtol=0, atol=1e-12 * np.abs(closed).max())
    np.testing.assert_allclose([QUANSER.gravity_torque(e) for e in eps], closed, rtol=1e-13)
    index = rig.RigIndex.of(quanser)
    data = mujoco.MjData(quanser)
    rig.set_state(quanser, data, index, 0.3, math.radians(p_deg))
    assert abs(data.qfrc_bias[index.pitch]) < 1e-12


def test_quanser_trim_voltage(quanser):
    """The trim per motor is Quanser's own V_o, sign included (+7.4556 V: the rig is nose
    heavy), and holds the rig at level."""
    trim = QUANSER.trim_voltage()
    assert trim == pytest.approx(G * abs(M_X_PUB) / (2 * K_F * L_A), rel=1e-14)
    assert trim == pytest.approx(QUANSER_VO, rel=1e-12, abs=0) and trim > 0.0
    index = rig.RigIndex.of(quanser)
    data = mujoco.MjData(quanser)
    index.set_ctrl(data, (trim, trim))
    rig.set_state(quanser, data, index, 0.0, 0.0)
    assert abs(data.qacc[index.elevation]) < 1e-12 and abs(data.qacc[index.pitch]) < 1e-12
    index.set_ctrl(data, (0.0, 0.0))  # no thrust: the helicopter side falls
    mujoco.mj_forward(quanser, data)
    # the closed form: eps'' = -g |M_x| / J_eps at level, J_eps with the own inertias
    assert data.qacc[index.elevation] == pytest.approx(
        -G * abs(M_X_PUB) / oracles.joint_inertia(quanser)[0], rel=1e-12
    )


@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_quanser_rig_falls_to_its_helicopter_side_stop(plant):
    """With the motors off the rig falls onto its helicopter side, as the lab's rests on
    it (elev_0 = -27.5 deg): from level it reaches the lower stop, -31.75 deg, and stays
    there (MuJoCo's stop is soft: within 0.01 deg, pressed by g |M_x| cos(31.75 deg))."""
    from heli_mj.plants.analytic import AnalyticPlant, TravelModel

    lo = -QUANSER.params.elev_limit_deg
    if plant == "mujoco":
        model = rig.build_model(QUANSER.params, preset="quanser")
        index = rig.RigIndex.of(model)
        data = mujoco.MjData(model)
        rig.set_state(model, data, index, 0.0, 0.0)
        for _ in range(round(3.0 / model.opt.timestep)):
            mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        eps = math.degrees(index.state(data)[0])
        assert eps == pytest.approx(lo, abs=0.01)
        assert index.limit_force(data)[0] == pytest.approx(
            G * abs(M_X_PUB) * math.cos(math.radians(eps)), rel=1e-6
        )
        return
    an = AnalyticPlant(
        QUANSER.params,
        dt_control=1e-3,
        disturbance_scale=0.0,
        travel=TravelModel(*QUANSER.travel_inertia()),
        arm_moment=QUANSER.arm_moment,
    )
    an.reset(np.zeros(4))
    for k in range(3000):
        an.step(k * 1e-3, np.zeros(2))
    assert math.degrees(an.state()[0]) == pytest.approx(lo, abs=1e-9)
    assert an.contact()[0] and an.state()[2] == 0.0  # inelastic: on the stop, at rest


def test_quanser_counterweight_offset_moves_the_fitted_counterweight(quanser):
    """``counterweight_offset`` moves the preset's (fitted) counterweight towards the pivot:
    the arm grows more nose heavy by m_cw delta, -m_cw g delta cos(eps) more torque."""
    delta = 0.01
    moved = rig.build_model(
        QUANSER.params, rig.Mismatch(counterweight_offset=delta), preset="quanser"
    )
    np.testing.assert_allclose(moved.body("counterweight").pos, [-L_W + delta, 0.0, 0.0])
    eps = np.radians(np.linspace(-31.75, 31.75, 9))
    extra = np.array(
        [
            oracles.gravity_torque_elevation(moved, e)
            - oracles.gravity_torque_elevation(quanser, e)
            for e in eps
        ]
    )
    np.testing.assert_allclose(extra, -QUANSER.layout.m_cw * G * delta * np.cos(eps), rtol=1e-9)


def test_quanser_analytic_torques_equal_mujoco(quanser):
    """The analytic plant's elevation and pitch torques at rest (its gravity form) equal
    MuJoCo's, over the range and for unequal inputs, at pitch 0."""
    from heli_mj.plants.analytic import accelerations, pack_params

    p = QUANSER.params
    from heli_mj.plants.analytic import TravelModel

    pf = pack_params(p, TravelModel(*QUANSER.travel_inertia()), 1e-3, 1, 0.0, QUANSER.arm_moment)
    index = rig.RigIndex.of(quanser)
    data = mujoco.MjData(quanser)
    M = np.zeros((quanser.nv, quanser.nv))
    for eps in np.radians([-30.0, -10.0, 0.0, 15.0, 31.0]):
        for u in ((0.0, 0.0), (7.0, 8.0), (-7.0, -8.0), (12.0, 3.0)):
            index.set_ctrl(data, u)
            rig.set_state(quanser, data, index, eps, 0.0)
            mujoco.mj_fullM(quanser, data, M)
            a_e, a_p, _ = accelerations(eps, 0.0, 0.0, 0.0, u[0], u[1], 0.0, pf)
            e, pi = index.elevation, index.pitch
            assert p.J_eps * a_e == pytest.approx(M[e, e] * data.qacc[e], abs=1e-12)
            assert p.J_p * a_p == pytest.approx(M[pi, pi] * data.qacc[pi], abs=1e-12)


def test_quanser_travel_inertia_matches_mujoco(quanser):
    index = rig.RigIndex.of(quanser)
    data = mujoco.MjData(quanser)
    M = np.zeros((quanser.nv, quanser.nv))
    from heli_mj.plants.analytic import TravelModel

    travel = TravelModel(*QUANSER.travel_inertia())
    assert PAPER.travel_inertia() is None  # the analytic plant's default, fitted to the XML
    for eps in np.radians([-31.0, -12.0, 0.0, 20.0, 31.0]):
        rig.set_state(quanser, data, index, eps, 0.0)
        mujoco.mj_fullM(quanser, data, M)
        assert M[index.travel, index.travel] == pytest.approx(travel.inertia(eps), rel=1e-9)


def test_quanser_rig_structure(quanser):
    assert (quanser.nq, quanser.nv, quanser.nu) == (3, 3, 2)
    np.testing.assert_allclose(quanser.actuator_ctrlrange, [[-24.0, 24.0]] * 2)
    np.testing.assert_allclose(quanser.actuator_gear[:, 2], K_F)
    assert quanser.body("arm").mass[0] == QUANSER.layout.m_arm
    np.testing.assert_allclose(quanser.body("arm").ipos, [L_A, 0.0, 0.0])
    np.testing.assert_allclose(quanser.body("arm").inertia, 0.0)
    assert quanser.body("helicopter").mass[0] == M_H
    assert quanser.body("counterweight").mass[0] == QUANSER.layout.m_cw
    np.testing.assert_allclose(quanser.body("counterweight").pos, [-L_W, 0.0, 0.0])
    np.testing.assert_allclose(quanser.body("helicopter").pos, [L_A, 0.0, 0.0])
    np.testing.assert_allclose(np.abs(quanser.site("front_rotor").pos[1]), L_H)


def test_quanser_rig_visual_parts_reach_what_they_join():
    """Plumbing: the quanser rig's visual parts (assets/README.md, "The quanser preset"):
    the frame's half-width is L_h and its other sizes the XML's; the tube runs along the
    arm line from the far face of the counterweight (its centre minus its radius) to the
    near end of the pitch clamp (L_a plus the clamp's start); the counterweight has the
    XML's shape (inertia per unit mass). 1e-12."""
    spec = rig.build_spec(QUANSER.params, preset="quanser")
    xml = mujoco.MjSpec.from_file(str(rig.MODEL_XML))
    size = np.array(spec.geom("frame").size)
    np.testing.assert_allclose(
        size, [xml.geom("frame").size[0], L_H, xml.geom("frame").size[2]], rtol=0, atol=1e-12
    )
    cw = spec.body("counterweight")
    radius = float(xml.geom("counterweight_mass").size[0])
    clamp = np.array(spec.geom("pitch_clamp").fromto)
    np.testing.assert_allclose(
        spec.geom("arm_tube").fromto,
        [cw.pos[0] - radius, 0.0, 0.0, L_A + clamp[0], 0.0, 0.0],
        rtol=0,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        np.array(cw.inertia) / cw.mass,
        np.array(xml.body("counterweight").inertia) / xml.body("counterweight").mass,
        rtol=1e-12,
    )


def test_quanser_rig_runs_under_random_controls(quanser):
    data = mujoco.MjData(quanser)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        data.ctrl[:] = rng.uniform(-24.0, 24.0, 2)
        mujoco.mj_step(quanser, data)
    assert not any(w.number for w in data.warning)


# -- what a preset takes and refuses --------------------------------------------------


def test_bad_rig_names_give_one_line(capsys, tmp_path):
    from heli_mj.cli import main
    from heli_mj.envs.core import run_config
    from heli_mj.jobs.study import Study, StudyError

    known = r"unknown rig 'lab'; expected one of paper, quanser, trento or a rig file \(\.toml\)"
    with pytest.raises(PresetError, match=rf"^{known}$"):
        get_preset("lab")
    with pytest.raises(ValueError, match="unknown rig"):
        rig.build_spec(preset="lab")
    with pytest.raises(ConfigError, match=rf"^config: rig: {known}"):
        RunConfig.from_dict({"rig": "lab"})
    with pytest.raises(ConfigError, match=rf"environment options: rig: {known}"):
        run_config({"rig": "lab"})
    with pytest.raises(StudyError, match=rf"^s.toml: rig: {known}"):
        Study.from_dict(
            {"plant": "analytic", "rig": "lab", "designs": ["integrated"], "cases": ["case1"]},
            source="s.toml",
        )
    for argv in (["run", "--rig", "lab"], ["compare", "--rig", "lab"], ["synth", "--rig", "lab"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and (
            "invalid choice: 'lab'" in err or "unknown rig 'lab'" in err
        ), err


def test_quanser_refuses_what_its_masses_fix():
    with pytest.raises(
        ConfigError,
        match=r"plant_params: J_eps: the quanser rig's value follows "
        r"from its masses .* it takes J_p, K_f",
    ):
        RunConfig.from_dict({"rig": "quanser", "plant_params": {"J_eps": 1.0}})
    cfg = RunConfig.from_dict({"rig": "quanser", "plant_params": {"K_f": 0.2}})
    assert (
        cfg.plant_heli_params().K_f == 0.2 and cfg.plant_heli_params().J_eps == QUANSER.params.J_eps
    )
    with pytest.raises(
        ValueError,
        match=r"^HeliParams\.m_h=0: the paper rig's helicopter is its "
        r"pendulum and needs a mass \(a rig with no pendulum "
        r"term: --rig quanser\)$",
    ):
        rig.build_spec(NOMINAL.replace(m_h=0.0))
    with pytest.raises(
        ValueError,
        match=rf"^HeliParams\.m_h={NOMINAL.m_h}: a rig with its masses "
        r"on the arm line has no pendulum term \(m_h = 0\)$",
    ):
        rig.build_spec(NOMINAL, preset="quanser")


def test_hardware_is_exposed_not_applied():
    from heli_mj.settings import CommandSettings, SensorSettings

    assert QUANSER.sensor_settings() == {"encoder_counts": [4096, 4096, 8192]}
    assert QUANSER.command_settings() == {"limit_V": 24.0}
    cfg = RunConfig(rig="quanser")
    assert cfg.sensor.encoder_counts == [0, 0, 0] and cfg.command.limit_V is None
    applied = RunConfig(
        rig="quanser", sensor=QUANSER.sensor_settings(), command=QUANSER.command_settings()
    )
    assert applied.sensor_chain().encoder_counts == (4096, 4096, 8192)
    assert applied.command_path().limit_V == 24.0
    lab = RunConfig.from_dict(json.loads((ROOT / "examples/rigs/quanser-lab.json").read_text()))
    assert lab.rig == "quanser" and lab.gains == "corrected-quanser"
    assert lab.sensor == SensorSettings(**QUANSER.sensor_settings())
    assert lab.command == CommandSettings(**QUANSER.command_settings())


# -- runs -----------------------------------------------------------------------------


@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_quanser_run_holds_the_trim(plant):
    """The quanser design on the quanser rig: stabilised, and over the last 5 s the motors
    give the closed-form trim on average."""
    from heli_mj.jobs.experiment import run_experiment

    exp = run_experiment(
        RunConfig(plant=plant, rig="quanser", gains="corrected-quanser", duration=8.0)
    )
    m = exp.metrics
    assert not m["diverged"] and m["rig"] == "quanser"
    assert m["trim_V"] == pytest.approx(QUANSER.trim_voltage(), rel=1e-12)
    np.testing.assert_allclose(m["mean_input_last5_V"], m["trim_V"], atol=0.02)
    assert m["max_abs_elev_after5_deg"] < 0.2 and m["max_abs_pitch_after5_deg"] < 0.5


def test_quanser_plants_agree_as_the_paper_ones_do():
    """The analytic quanser plant (eq. (1) with the cos term) follows the MuJoCo rig from
    the paper's initial pose about as closely as the paper rig's two plants agree (what
    differs is what the analytic model leaves out: couplings, own inertias, soft stops)."""
    from heli_mj.jobs.experiment import run_experiment

    def worst(rig_name: str, gains: str) -> np.ndarray:
        cfg = RunConfig(plant="mujoco", rig=rig_name, gains=gains, duration=3.0)
        mj, an = (run_experiment(c).trajectory for c in (cfg, cfg.reference()))
        return np.degrees(np.abs(mj.x[:, :2] - an.x[:, :2])).max(axis=0)

    paper, quanser = worst("paper", "corrected"), worst("quanser", "corrected-quanser")
    assert np.all(quanser < 2.0 * paper), (quanser, paper)  # measured: 1.7x, 1.2x
    assert quanser[0] < 0.05 and quanser[1] < 0.3


def test_the_paper_design_on_the_quanser_rig_runs():
    from heli_mj.jobs.experiment import run_experiment

    exp = run_experiment(RunConfig(plant="mujoco", rig="quanser", duration=2.0))
    assert exp.trajectory.n == 2000 and exp.metrics["trim_V"] == QUANSER.trim_voltage() > 0.0
    assert exp.controller.design_params == NOMINAL  # designed on Table 2


# -- the design on the preset's model -------------------------------------------------


@pytest.mark.parametrize("design", ["integrated", "separated"])
def test_shipped_quanser_gains_are_the_synthesis(design):
    """controllers/data/corrected_*_quanser.json (--gains corrected-quanser) = a fresh
    corrected synthesis on the quanser preset's model, which the file records."""
    from heli_mj_controllers import synthesis as S
    from heli_mj_controllers.gains import MATRIX_KEYS, SCALAR_KEYS, corrected_gains

    shipped = corrected_gains(design, "quanser")
    assert shipped.design_params() == QUANSER.params
    fresh = (S.corrected_gains if design == "integrated" else S.corrected_separated_gains)(
        QUANSER.params
    )
    for key in MATRIX_KEYS:
        a, b = getattr(shipped, key), getattr(fresh, key)
        assert np.abs(a - b).max() <= 1e-6 * max(1.0, np.abs(b).max()), key
    for key in SCALAR_KEYS:
        assert getattr(shipped, key) == pytest.approx(getattr(fresh, key), rel=1e-6), key


def test_quanser_design_meets_the_corrected_specification():
    from heli_mj_controllers.gains import corrected_gains
    from heli_mj_controllers.model import design_model, theta_matrix

    g = corrected_gains("integrated", "quanser")
    model = design_model(QUANSER.params)
    lam_c = np.linalg.eigvals(theta_matrix(model.B, g.N1) @ model.A - model.B @ g.Kx)
    lam_o = np.linalg.eigvals(g.M)
    assert lam_c.real.max() < -0.5 and np.abs(lam_c).max() < 10.0
    assert lam_o.real.max() < -20.0 and np.abs(lam_o).max() < 40.0
    assert g.provenance["corrected_design"]["eps1"] == pytest.approx(
        500.0 * (NOMINAL.b1 / QUANSER.params.b1) ** 2
    )


def test_gains_check_eq11_against_their_own_model():
    from heli_mj_controllers.gains import Gains, GainsError, corrected_gains

    data = corrected_gains("integrated", "quanser").to_dict()
    Gains.from_dict(data)  # consistent with the quanser model it records
    bare = {**data, "provenance": {}}
    with pytest.raises(GainsError, match="does not follow from H and L1|N1 B differs"):
        Gains.from_dict(bare)  # ... and not with Table 2
    bad = {**data, "provenance": {"design_params": {"K_f": -1.0}}}
    with pytest.raises(GainsError, match=r"^gains: provenance.design_params: HeliParams.K_f"):
        Gains.from_dict(bad)


def test_synth_on_the_quanser_model_writes_what_corrected_quanser_runs(capsys, tmp_path):
    from heli_mj.cli import main
    from heli_mj_controllers.gains import Gains, corrected_gains

    out = tmp_path / "q.json"
    assert main(["synth", "--rig", "quanser", "--corrected", "--out", str(out)]) == 0
    assert "designed on the quanser rig's nominal model" in capsys.readouterr().out
    g = Gains.load(out)
    assert g.design_params() == QUANSER.params
    np.testing.assert_allclose(g.Kx, corrected_gains("integrated", "quanser").Kx, rtol=1e-6)


# -- studies and environments ---------------------------------------------------------


def test_a_study_on_the_quanser_rig():
    from heli_mj.jobs.study import Study, run_id

    d = {
        "plant": "analytic",
        "designs": ["integrated"],
        "cases": ["case1"],
        "gains": ["corrected", "corrected-quanser"],
        "duration": 1.0,
    }
    paper, quanser = Study.from_dict(d), Study.from_dict({**d, "rig": "quanser"})
    assert {r.config["rig"] for r in quanser.runs()} == {"quanser"}
    assert quanser.base_config().plant_heli_params() == QUANSER.params
    assert "rig" not in paper.semantic() and quanser.semantic()["rig"] == "quanser"
    assert paper.semantic_hash() != quanser.semantic_hash()
    cfg = paper.runs()[0].config
    assert run_id(cfg) == run_id({k: v for k, v in cfg.items() if k != "rig"})
    assert run_id(cfg) != run_id({**cfg, "rig": "quanser"})


def test_a_study_refuses_a_fixed_quanser_parameter():
    from heli_mj.jobs.study import Study, StudyError

    d = {
        "plant": "analytic",
        "rig": "quanser",
        "designs": ["integrated"],
        "cases": ["case1"],
        "vary": {"params": {"J_eps": {"values": [0.9, 1.0]}}},
    }
    with pytest.raises(StudyError, match=r"vary.params.J_eps: J_eps: the quanser rig's value"):
        Study.from_dict(d, source="s.toml")


def test_environments_take_a_rig():
    from heli_mj.envs.core import run_config

    assert run_config({"rig": "quanser"}).plant_heli_params() == QUANSER.params
    assert run_config({}).rig == "paper"
