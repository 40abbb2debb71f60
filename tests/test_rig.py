"""The MuJoCo rig (heli_mj.plants.rig) against Table 2 and the analytic model, eq. (1).

Independent truths: Table 2 and its derived gains (b1, b2, m_h g L_a / J_eps),
finite differences of ``heli_mj_controllers.model.xdot``, closed forms (the first-order
step response, the full-thrust run across the range), and the XML compiled
without the builder.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from helpers import oracles

from heli_mj.plants import rig
from heli_mj_controllers.params import NOMINAL, HeliParams, initial_state

RTOL = 0.02  # the brief's 2 %


# Function-scoped (a build takes ~4 ms): mutation testing (docs/testing.md) credits the
# builder's code only to the tests that call it, and a module fixture calls it once.
@pytest.fixture
def nominal() -> mujoco.MjModel:
    return rig.build_model()


@pytest.fixture
def index(nominal: mujoco.MjModel) -> rig.RigIndex:
    return rig.RigIndex.of(nominal)


def _qacc(model, data, index, eps, p, u) -> np.ndarray:
    """[eps'', p'', travel''] at rest."""
    index.set_ctrl(data, u)
    rig.set_state(model, data, index, eps, p)
    return data.qacc[[index.elevation, index.pitch, index.travel]].copy()


# ---------------------------------------------------------------------------
# Structure
# ---------------------------------------------------------------------------


def test_counts_and_names(nominal: mujoco.MjModel) -> None:
    assert (nominal.nq, nominal.nv, nominal.nu, nominal.na) == (3, 3, 2, 0)
    assert [nominal.joint(i).name for i in range(nominal.njnt)] == ["travel", "elevation", "pitch"]
    assert [nominal.actuator(i).name for i in range(nominal.nu)] == ["front", "back"]
    for kind, n in (
        (mujoco.mjtObj.mjOBJ_BODY, nominal.nbody),
        (mujoco.mjtObj.mjOBJ_GEOM, nominal.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, nominal.nsite),
        (mujoco.mjtObj.mjOBJ_SENSOR, nominal.nsensor),
        (mujoco.mjtObj.mjOBJ_CAMERA, nominal.ncam),
    ):
        for i in range(1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0, n):
            assert mujoco.mj_id2name(nominal, kind, i), f"unnamed {kind} {i}"
    for name in ("track", "side", "front"):
        nominal.camera(name)
    for name in ("front_rotor", "back_rotor"):
        nominal.site(name)


def test_joint_ranges_and_axes(nominal: mujoco.MjModel) -> None:
    elev, pitch, travel = (
        nominal.joint("elevation"),
        nominal.joint("pitch"),
        nominal.joint("travel"),
    )
    np.testing.assert_allclose(elev.range, np.radians([-31.75, 31.75]), rtol=1e-12)
    np.testing.assert_allclose(pitch.range, np.radians([-32.0, 32.0]), rtol=1e-12)
    assert elev.limited[0] and pitch.limited[0] and not travel.limited[0]
    assert travel.damping[0] == pytest.approx(rig.Mismatch().travel_damping)
    for j in (elev, pitch):
        assert j.damping[0] == 0.0 and j.frictionloss[0] == 0.0


def test_actuators(nominal: mujoco.MjModel) -> None:
    for name in ("front", "back"):
        a = nominal.actuator(name)
        assert a.ctrllimited[0]
        np.testing.assert_array_equal(a.ctrlrange, [-12.0, 12.0])
        np.testing.assert_array_equal(a.gear, [0, 0, NOMINAL.K_f, 0, 0, 0])
        assert a.dyntype[0] == mujoco.mjtDyn.mjDYN_NONE


def test_keyframe_home(nominal: mujoco.MjModel, index: rig.RigIndex) -> None:
    key = nominal.key("home")
    eps0, p0, _, _ = initial_state()
    assert key.qpos[index.qpos["elevation"]] == pytest.approx(eps0, abs=1e-9)
    assert key.qpos[index.qpos["pitch"]] == pytest.approx(p0, abs=1e-9)
    assert key.qpos[index.qpos["travel"]] == 0.0
    assert key.qpos[index.qpos["elevation"]] == pytest.approx(math.radians(30.0), abs=1e-9)
    assert key.qpos[index.qpos["pitch"]] == pytest.approx(math.radians(18.0), abs=1e-9)


def test_options(nominal: mujoco.MjModel) -> None:
    assert nominal.opt.timestep == 0.0005
    assert nominal.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert nominal.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    np.testing.assert_array_equal(nominal.opt.gravity, [0, 0, -9.81])
    assert rig.build_model(timestep=0.001).opt.timestep == 0.001
    with pytest.raises(ValueError, match="timestep"):
        rig.build_model(timestep=-1.0)


def test_no_rig_contacts() -> None:
    m = rig.build_model(scene=True)
    assert np.all(m.geom_contype[m.geom_bodyid > 0] == 0)
    assert np.all(m.geom_conaffinity[m.geom_bodyid > 0] == 0)
    assert m.vis.global_.offwidth == 640 and m.vis.global_.offheight == 480
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0


def test_builder_nominal_equals_xml(nominal: mujoco.MjModel) -> None:
    direct = mujoco.MjModel.from_xml_path(str(rig.MODEL_XML))
    compared = 0
    for name in dir(direct):
        a = getattr(direct, name, None)
        if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiub":
            continue
        b = getattr(nominal, name)
        assert a.shape == b.shape, name
        np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-9, err_msg=name)
        compared += 1
    assert compared > 100


# ---------------------------------------------------------------------------
# Table 2 and eq. (1)
# ---------------------------------------------------------------------------


def test_joint_inertia_table2(nominal: mujoco.MjModel) -> None:
    J_eps, J_p = oracles.joint_inertia(nominal)
    assert J_eps == pytest.approx(NOMINAL.J_eps, rel=RTOL)
    assert J_p == pytest.approx(NOMINAL.J_p, rel=RTOL)
    # the same from the XML compiled directly
    direct = mujoco.MjModel.from_xml_path(str(rig.MODEL_XML))
    assert oracles.joint_inertia(direct) == pytest.approx((J_eps, J_p), rel=1e-6)


def test_mass_matrix_decoupled_at_zero(nominal: mujoco.MjModel, index: rig.RigIndex) -> None:
    d = mujoco.MjData(nominal)
    rig.set_state(nominal, d, index, 0.0, 0.0)
    M = np.zeros((nominal.nv, nominal.nv))
    mujoco.mj_fullM(nominal, d, M)
    off = M - np.diag(np.diag(M))
    assert np.max(np.abs(off)) < 1e-9


def test_gravity_torque_is_sine(nominal: mujoco.MjModel) -> None:
    lim = NOMINAL.elev_limit
    eps = np.linspace(-lim, lim, 41)
    torque = np.array([oracles.gravity_torque_elevation(nominal, e) for e in eps])
    expected = -NOMINAL.m_h * NOMINAL.g * NOMINAL.L_a * np.sin(eps)
    err = np.max(np.abs(torque - expected)) / np.max(np.abs(expected))
    assert err < RTOL
    assert abs(oracles.gravity_torque_elevation(nominal, 0.0)) < 1e-6  # balanced arm


def test_pitch_gravity_torque_zero(nominal: mujoco.MjModel, index: rig.RigIndex) -> None:
    d = mujoco.MjData(nominal)
    for e in np.radians([-31.75, 0.0, 20.0]):
        for p in np.radians([-32.0, 0.0, 18.0]):
            rig.set_state(nominal, d, index, e, p)
            assert abs(d.qfrc_bias[index.pitch]) < 1e-9


_H = np.array([1e-5, 1e-5, 1e-3, 1e-3])  # rad, rad, V, V


def _mujoco_jacobian(model: mujoco.MjModel) -> np.ndarray:
    """Central differences of MuJoCo's [eps'', p''] w.r.t. [eps, p, u1, u2] at 0."""
    index = rig.RigIndex.of(model)
    d = mujoco.MjData(model)
    J = np.zeros((2, 4))
    for k in range(4):
        z = np.zeros(4)
        z[k] = _H[k]
        plus = _qacc(model, d, index, z[0], z[1], z[2:])[:2]
        minus = _qacc(model, d, index, -z[0], -z[1], -z[2:])[:2]
        J[:, k] = (plus - minus) / (2 * _H[k])
    return J


def _analytic_jacobian(params: HeliParams) -> np.ndarray:
    """The same differences of eq. (1), ``heli_mj_controllers.model.xdot``."""
    pv = oracles.params_vector(params)
    J = np.zeros((2, 4))
    for k in range(4):
        z = np.zeros(4)
        z[k] = _H[k]
        fp = oracles.xdot(np.array([z[0], z[1], 0, 0]), z[2:], np.zeros(2), pv)[2:]
        fm = oracles.xdot(np.array([-z[0], -z[1], 0, 0]), -z[2:], np.zeros(2), pv)[2:]
        J[:, k] = (fp - fm) / (2 * _H[k])
    return J


def _assert_jacobians_match(model: mujoco.MjModel, params: HeliParams) -> None:
    J_mj, J_an = _mujoco_jacobian(model), _analytic_jacobian(params)
    # the analytic Jacobian is what Table 2 says it is
    b1, b2, gg = params.b1, params.b2, params.gravity_gain
    np.testing.assert_allclose(J_an, [[-gg, 0, b1, b1], [0, 0, b2, -b2]], rtol=1e-6, atol=1e-9)
    nonzero = J_an != 0
    np.testing.assert_allclose(J_mj[nonzero], J_an[nonzero], rtol=RTOL)
    assert np.max(np.abs(J_mj[~nonzero])) < 1e-6  # 1/s^2 or 1/(V s^2)


def test_jacobians_match_eq1(nominal: mujoco.MjModel) -> None:
    _assert_jacobians_match(nominal, NOMINAL)


def test_thrust_signs(nominal: mujoco.MjModel) -> None:
    d = mujoco.MjData(nominal)
    index = rig.RigIndex.of(nominal)
    up = _qacc(nominal, d, index, 0, 0, (5.0, 5.0))
    assert up[0] > 0 and abs(up[1]) < 1e-9
    nose = _qacc(nominal, d, index, 0, 0, (5.0, 0.0))
    assert nose[1] > 0
    # cos(p) of eq. (1): the elevation torque of the thrust is K_f L_a cos(p) (u1 + u2)
    for p in np.radians([-30.0, 12.0, 25.0]):
        _qacc(nominal, d, index, 0.0, p, (5.0, 3.0))
        expected = NOMINAL.K_f * NOMINAL.L_a * math.cos(p) * 8.0
        assert d.qfrc_actuator[index.elevation] == pytest.approx(expected, rel=1e-9)
        assert d.qfrc_actuator[index.pitch] == pytest.approx(NOMINAL.K_f * NOMINAL.L_h * 2.0)


def test_ctrl_saturates_in_mujoco(nominal: mujoco.MjModel, index: rig.RigIndex) -> None:
    d = mujoco.MjData(nominal)
    index.set_ctrl(d, (30.0, -50.0))
    rig.set_state(nominal, d, index, 0.0, 0.0)
    np.testing.assert_array_equal(index.applied_input(d), [12.0, -12.0])
    np.testing.assert_array_equal(index.thrust(d), [6.0, -6.0])
    np.testing.assert_array_equal(d.ctrl, [30.0, -50.0])  # the command stays raw
    assert index.read(d, "front_force")[0] == 12.0
    assert index.read(d, "back_force")[0] == -12.0


# ---------------------------------------------------------------------------
# Mechanical stops
# ---------------------------------------------------------------------------


def _full_thrust_run(model, joint: str, v0: float | None = None, T: float = 0.8):
    """Drive one hinge into its upper stop at full thrust.

    ``v0=None``: start at rest on the lower stop and accelerate across the whole
    range (the honest "full speed"); otherwise start just below the upper stop at
    ``v0`` rad/s. Returns (speed at the stop, max penetration rad, q, limit force)
    where ``limit force[k]`` is the sensor read for the state ``q[k]``.
    """
    index = rig.RigIndex.of(model)
    d = mujoco.MjData(model)
    k = 0 if joint == "elevation" else 1
    lim = model.joint(joint).range[1]
    if joint == "elevation":
        u = (12.0, 12.0)
        start = (-lim, 0.0, 0.0, 0.0) if v0 is None else (lim - 0.01, 0.0, v0, 0.0)
    else:
        u = (12.0, -12.0)
        start = (0.0, -lim, 0.0, 0.0) if v0 is None else (0.0, lim - 0.01, 0.0, v0)
    index.set_ctrl(d, u)
    rig.set_state(model, d, index, *start)
    q, frc = [], []
    v_hit, hit = 0.0, False
    for _ in range(int(T / model.opt.timestep)):
        x = index.state(d)
        hit = hit or x[k] >= lim
        if not hit:
            v_hit = x[2 + k]  # the last speed before the stop
        mujoco.mj_step(model, d)  # sensors of this step belong to x
        q.append(x[k])
        frc.append(index.limit_force(d)[k])
        assert sum(w.number for w in d.warning) == 0
    q, frc = np.array(q), np.array(frc)
    return v_hit, float(np.max(q) - lim), q, frc


@pytest.mark.parametrize("joint", ["elevation", "pitch"])
def test_stop_full_speed_hit(nominal: mujoco.MjModel, joint: str) -> None:
    lim = nominal.joint(joint).range[1]
    # full speed, closed form: thrust 2 * 12 V across the range 2 * lim; gravity does no
    # net work between symmetric stops and the pitch has none.
    b = NOMINAL.b1 if joint == "elevation" else NOMINAL.b2
    v_full = math.sqrt(2.0 * b * 2.0 * NOMINAL.u_max * 2.0 * lim)
    v_hit, pen, q, frc = _full_thrust_run(nominal, joint)
    assert v_hit == pytest.approx(v_full, rel=0.02)
    assert pen < math.radians(1.0)
    # the sensor sees the contact, and nothing before it
    assert np.all(frc[q <= lim] == 0.0)
    assert frc[np.argmax(q)] > 0.0
    # resting on the stop, the sensor holds the net torque that presses it there
    if joint == "elevation":
        press = NOMINAL.K_f * NOMINAL.L_a * 24.0 - NOMINAL.m_h * NOMINAL.g * NOMINAL.L_a * math.sin(
            lim
        )
    else:
        press = NOMINAL.K_f * NOMINAL.L_h * 24.0
    assert q[-1] > lim
    assert frc[-1] == pytest.approx(press, rel=0.01)
    # with 25 % margin on the speed, still < 1 deg
    _, pen_fast, _, _ = _full_thrust_run(nominal, joint, v0=1.25 * v_full, T=0.1)
    assert pen_fast < math.radians(1.0)


def test_limit_sensor_zero_away_from_stops(nominal: mujoco.MjModel, index: rig.RigIndex) -> None:
    d = mujoco.MjData(nominal)
    rig.set_state(nominal, d, index, math.radians(31.0), math.radians(-31.0), 0.5, -0.5)
    np.testing.assert_array_equal(index.limit_force(d), [0.0, 0.0])
    assert not index.at_stop(d).any()
    rig.set_state(nominal, d, index, math.radians(-31.9), math.radians(32.1))
    assert index.at_stop(d).all()


def test_stop_stiffness_is_a_knob() -> None:
    soft = rig.build_model(mismatch=rig.Mismatch(stop_timeconst=0.01))
    np.testing.assert_allclose(soft.jnt_solref[1:], [[0.01, 1.0], [0.01, 1.0]])
    _, pen_soft, _, _ = _full_thrust_run(soft, "elevation")
    _, pen_hard, _, _ = _full_thrust_run(rig.build_model(), "elevation")
    assert pen_soft > 2.0 * pen_hard


# ---------------------------------------------------------------------------
# Perturbed parameters
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_perturbed_inertias(scale: float) -> None:
    m = rig.build_model(NOMINAL.replace(J_eps=scale * NOMINAL.J_eps, J_p=scale * NOMINAL.J_p))
    J_eps, J_p = oracles.joint_inertia(m)
    assert J_eps == pytest.approx(scale * NOMINAL.J_eps, rel=RTOL)
    assert J_p == pytest.approx(scale * NOMINAL.J_p, rel=RTOL)
    # still a balanced pendulum of moment m_h L_a
    assert oracles.gravity_torque_elevation(m, 0.0) == pytest.approx(0.0, abs=1e-6)
    e = math.radians(20.0)
    assert oracles.gravity_torque_elevation(m, e) == pytest.approx(
        -NOMINAL.m_h * NOMINAL.g * NOMINAL.L_a * math.sin(e), rel=RTOL
    )


def test_too_small_inertia_raises() -> None:
    with pytest.raises(ValueError, match="J_eps"):
        rig.build_model(NOMINAL.replace(J_eps=0.3))


@pytest.mark.parametrize(
    "change",
    [
        {"K_f": 0.4},
        {"m_h": 1.2},
        {"L_a": 0.6},
        {"L_h": 0.2},
        {"g": 9.7},
        {"J_eps": 1.0, "J_p": 0.03, "K_f": 0.55, "m_h": 0.9, "L_a": 0.7, "L_h": 0.16},
    ],
)
def test_perturbed_params_follow_eq1(change: dict[str, float]) -> None:
    params = NOMINAL.replace(**change)
    m = rig.build_model(params)
    np.testing.assert_allclose(m.actuator_gear[:, 2], params.K_f)
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -params.g])
    np.testing.assert_allclose(np.abs(m.site("front_rotor").pos[1]), params.L_h)
    _assert_jacobians_match(m, params)


def test_perturbed_limits_and_voltage() -> None:
    params = NOMINAL.replace(elev_limit_deg=25.0, pitch_limit_deg=40.0, u_max=10.0)
    m = rig.build_model(params)
    np.testing.assert_allclose(m.joint("elevation").range, np.radians([-25, 25]))
    np.testing.assert_allclose(m.joint("pitch").range, np.radians([-40, 40]))
    np.testing.assert_array_equal(m.actuator_ctrlrange, [[-10, 10], [-10, 10]])


# ---------------------------------------------------------------------------
# Mismatch options
# ---------------------------------------------------------------------------


def test_mismatch_defaults_are_the_xml(nominal: mujoco.MjModel) -> None:
    spec = mujoco.MjSpec.from_file(str(rig.MODEL_XML))
    mm = rig.Mismatch()
    assert spec.joint("travel").damping[0] == mm.travel_damping
    for j in ("elevation", "pitch"):
        assert list(spec.joint(j).solref_limit) == [mm.stop_timeconst, mm.stop_dampratio]


def test_mismatch_validation() -> None:
    assert rig.Mismatch.fields()[:3] == ("motor_lag_s", "elev_friction", "pitch_friction")
    with pytest.raises(ValueError, match="motor_lag_s"):
        rig.Mismatch(motor_lag_s=-0.1)
    with pytest.raises(ValueError, match="stop_timeconst"):
        rig.Mismatch(stop_timeconst=0.0)
    with pytest.raises(ValueError, match="elev_damping"):
        rig.Mismatch(elev_damping=float("nan"))
    with pytest.raises(ValueError, match="pitch_friction"):
        rig.Mismatch(pitch_friction="0.1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"Mismatch.motor_lag: unknown key"):
        rig.Mismatch.from_dict({"motor_lag": 0.1})
    mm = rig.Mismatch.from_dict({"motor_lag_s": 0.05, "counterweight_offset": -0.01})
    assert mm == rig.Mismatch(motor_lag_s=0.05, counterweight_offset=-0.01)
    assert rig.Mismatch.from_dict(mm.to_dict()) == mm
    with pytest.raises(ValueError, match="mismatch"):
        rig.build_model(mismatch={"motor_lag_s": 0.1})  # type: ignore[arg-type]


def test_mismatch_off_is_nominal(nominal: mujoco.MjModel) -> None:
    zeros = {name: 0.0 for name in rig.Mismatch.fields()[:7]}
    m = rig.build_model(mismatch=rig.Mismatch.from_dict(zeros))
    for name in ("body_mass", "body_pos", "body_inertia", "actuator_gear", "dof_damping"):
        np.testing.assert_array_equal(getattr(m, name), getattr(nominal, name))
    assert m.na == 0


def test_motor_lag_step_response() -> None:
    tau = 0.05
    m = rig.build_model(mismatch=rig.Mismatch(motor_lag_s=tau))
    assert m.na == 2
    index = rig.RigIndex.of(m)
    d = mujoco.MjData(m)
    index.set_ctrl(d, (10.0, 4.0))
    rig.set_state(m, d, index, 0.0, 0.0)
    np.testing.assert_array_equal(index.applied_input(d), [0.0, 0.0])
    steps = round(tau / m.opt.timestep)
    for _ in range(steps):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(
        index.applied_input(d), np.array([10.0, 4.0]) * (1 - math.exp(-1)), rtol=1e-3
    )
    # and the clamp acts on the command, before the lag
    index.set_ctrl(d, (40.0, 40.0))
    for _ in range(20 * steps):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(index.applied_input(d), [12.0, 12.0], rtol=1e-6)


def test_counterweight_offset_gives_cosine(nominal: mujoco.MjModel) -> None:
    delta = 0.01
    m = rig.build_model(mismatch=rig.Mismatch(counterweight_offset=delta))
    m_cw = m.body("counterweight").mass[0]
    eps = np.radians(np.linspace(-31.75, 31.75, 9))
    extra = np.array(
        [
            oracles.gravity_torque_elevation(m, e) - oracles.gravity_torque_elevation(nominal, e)
            for e in eps
        ]
    )
    # nose heavy: a torque -m_cw g delta cos(eps) that needs trim thrust
    np.testing.assert_allclose(extra, -m_cw * NOMINAL.g * delta * np.cos(eps), rtol=1e-9)
    assert oracles.gravity_torque_elevation(m, 0.0) < -0.1


def test_rotor_reaction_torque() -> None:
    ratio = 0.02
    m = rig.build_model(mismatch=rig.Mismatch(rotor_torque_ratio=ratio))
    np.testing.assert_allclose(m.actuator_gear[:, 5], [ratio * NOMINAL.K_f, -ratio * NOMINAL.K_f])
    index = rig.RigIndex.of(m)
    d = mujoco.MjData(m)
    index.set_ctrl(d, (10.0, 4.0))
    rig.set_state(m, d, index, 0.0, 0.0)
    thrust = NOMINAL.K_f * np.array([10.0, 4.0])
    assert d.qfrc_actuator[index.travel] == pytest.approx(ratio * (thrust[0] - thrust[1]))
    assert d.qfrc_actuator[index.elevation] == pytest.approx(NOMINAL.L_a * thrust.sum())
    assert d.qfrc_actuator[index.pitch] == pytest.approx(NOMINAL.L_h * (thrust[0] - thrust[1]))
    # equal voltages cancel; pitched, the reaction torque leaks into the elevation axis
    index.set_ctrl(d, (5.0, 5.0))
    rig.set_state(m, d, index, 0.0, 0.0)
    assert d.qfrc_actuator[index.travel] == pytest.approx(0.0, abs=1e-12)


def test_friction_and_damping() -> None:
    mm = rig.Mismatch(
        elev_friction=0.2, pitch_friction=0.01, elev_damping=0.05, pitch_damping=0.002
    )
    m = rig.build_model(mismatch=mm)
    index = rig.RigIndex.of(m)
    np.testing.assert_allclose(m.dof_frictionloss[[index.elevation, index.pitch]], [0.2, 0.01])
    np.testing.assert_allclose(m.dof_damping[[index.elevation, index.pitch]], [0.05, 0.002])
    d = mujoco.MjData(m)
    rig.set_state(m, d, index, 0.0, 0.0, deps=1.0, dp=1.0)
    assert d.qfrc_passive[index.elevation] == pytest.approx(-0.05)
    assert d.qfrc_passive[index.pitch] == pytest.approx(-0.002)
    # dry friction holds the arm against a torque below its level (MuJoCo's friction
    # is a soft constraint: it creeps, by < 0.05 deg in a second) ...
    index.set_ctrl(d, (0.2, 0.2))  # 0.132 N m < 0.2 N m
    rig.set_state(m, d, index, 0.0, 0.0)
    for _ in range(round(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    assert abs(index.state(d)[0]) < math.radians(0.05)
    # ... and takes 0.2 N m off a torque above it while sliding (no viscous part here)
    m = rig.build_model(mismatch=rig.Mismatch(elev_friction=0.2))
    d = mujoco.MjData(m)
    index.set_ctrl(d, (1.0, 1.0))
    rig.set_state(m, d, index, 0.0, 0.0, deps=0.5)
    expected = (NOMINAL.K_f * NOMINAL.L_a * 2.0 - 0.2) / NOMINAL.J_eps
    assert d.qacc[index.elevation] == pytest.approx(expected, rel=1e-6)


def test_travel_damping() -> None:
    m = rig.build_model(mismatch=rig.Mismatch(travel_damping=0.3))
    index = rig.RigIndex.of(m)
    d = mujoco.MjData(m)
    rig.set_state(m, d, index, 0.0, 0.0, dtravel=2.0)
    assert d.qfrc_passive[index.travel] == pytest.approx(-0.6)


# ---------------------------------------------------------------------------
# Menagerie-style smoke test
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "mismatch",
    [
        rig.Mismatch(),
        rig.Mismatch(
            motor_lag_s=0.03,
            elev_friction=0.05,
            pitch_friction=0.01,
            elev_damping=0.02,
            pitch_damping=0.002,
            rotor_torque_ratio=0.02,
            counterweight_offset=0.01,
        ),
    ],
)
def test_random_controls_no_warnings(mismatch: rig.Mismatch) -> None:
    m = rig.build_model(mismatch=mismatch, scene=True)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    rng = np.random.default_rng(0)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    while d.time < 1.0:
        d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


# ---------------------------------------------------------------------------
# The builder against its own layout rules, exactly (assets/README.md)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "change",
    [
        {},
        {"L_a": 0.8, "L_h": 0.21},
        {"J_eps": 1.3, "J_p": 0.05, "m_h": 1.3},
        {"J_eps": 0.8, "m_h": 0.9, "L_a": 0.6, "L_h": 0.15, "g": 9.7},
    ],
)
def test_builder_realises_the_parameters_exactly(change: dict[str, float]) -> None:
    """The solved layout gives Table 2 to round-off (1e-9), not only to the 2 % of the
    Jacobian tests: elevation and pitch inertia at rest, a balanced pendulum of moment
    m_h L_a, the helicopter at L_a with inertia (J_p, 0.002, J_p), rotors and their visual
    parts at +-L_h, the tube reaching the pitch clamp, the link reaching the counterweight
    from the pivot, and a counterweight of the XML's shape (inertia per unit mass)."""
    params = NOMINAL.replace(**change)
    spec = rig.build_spec(params)
    m = spec.compile()
    J_eps, J_p = oracles.joint_inertia(m)
    assert J_eps == pytest.approx(params.J_eps, rel=1e-9)
    assert J_p == pytest.approx(params.J_p, rel=1e-12)
    assert oracles.gravity_torque_elevation(m, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert oracles.gravity_torque_elevation(m, 0.3, 0.2) == pytest.approx(
        -params.m_h * params.g * params.L_a * math.sin(0.3), rel=1e-9
    )
    heli = spec.body("helicopter")
    assert list(heli.pos) == pytest.approx([params.L_a, 0.0, 0.0], abs=1e-15)
    assert list(heli.inertia) == pytest.approx([params.J_p, 0.002, params.J_p], abs=1e-15)
    assert heli.mass == params.m_h
    for name in ("front_rotor", "back_rotor"):
        assert abs(spec.site(name).pos[1]) == pytest.approx(params.L_h, abs=1e-15)
    for name in ("front_motor", "back_motor", "front_propeller", "back_propeller"):
        assert abs(spec.geom(name).pos[1]) == pytest.approx(params.L_h, abs=1e-15)
    assert spec.site("front_rotor").pos[1] > 0 > spec.site("back_rotor").pos[1]
    assert spec.geom("frame").size[1] == pytest.approx(params.L_h, abs=1e-15)
    tube = np.array(spec.geom("arm_tube").fromto)
    clamp = np.array(spec.geom("pitch_clamp").fromto)
    assert tube[3] == pytest.approx(params.L_a + clamp[0], abs=1e-12)
    assert tube[0] == pytest.approx(-0.42, abs=1e-15)  # the far end stays (assets/README.md)
    cw = spec.body("counterweight")
    link = np.array(spec.geom("counterweight_link").fromto)
    np.testing.assert_allclose(link, [0, 0, 0, 0, 0, -cw.pos[2]], rtol=0, atol=1e-15)
    xml = mujoco.MjSpec.from_file(str(rig.MODEL_XML)).body("counterweight")
    np.testing.assert_allclose(
        np.array(cw.inertia) / cw.mass, np.array(xml.inertia) / xml.mass, rtol=1e-12
    )


def test_the_counterweight_is_the_light_root_and_the_nominal_one_is_the_xml() -> None:
    """Two counterweights satisfy the three layout equations; the builder takes the light
    one, which at the nominal parameters is the XML's (2.0765 kg), not ~550 kg."""
    spec = rig.build_spec()
    xml = mujoco.MjSpec.from_file(str(rig.MODEL_XML))
    assert spec.body("counterweight").mass == pytest.approx(
        xml.body("counterweight").mass, rel=1e-9
    )
    np.testing.assert_allclose(
        spec.body("counterweight").pos, xml.body("counterweight").pos, rtol=1e-9
    )


def test_a_too_small_inertia_names_the_smallest_that_works() -> None:
    """The message's two numbers (what the arm and helicopter give, what the counterweight
    needs at least) add up to the smallest J_eps the rig can realise: 1e-3 above builds,
    1e-3 below raises."""
    import re

    with pytest.raises(ValueError) as info:
        rig.build_model(NOMINAL.replace(J_eps=0.3))
    msg = str(info.value)
    assert msg.startswith("HeliParams.J_eps=0.3 is too small for this rig")
    give, need = (float(x) for x in re.findall(r"(\d+\.\d{4}) kg m\^2", msg))
    rig.build_model(NOMINAL.replace(J_eps=give + need + 1e-3))
    with pytest.raises(ValueError, match="too small"):
        rig.build_model(NOMINAL.replace(J_eps=give + need - 1e-3))


def test_build_defaults_are_the_bare_rig_and_bad_arguments_say_what_came() -> None:
    bare = mujoco.MjModel.from_xml_path(str(rig.MODEL_XML))
    for m in (rig.build_spec().compile(), rig.build_model()):
        assert (m.nbody, m.ngeom, m.nlight) == (bare.nbody, bare.ngeom, bare.nlight)
    scene = rig.build_model(scene=True)
    assert scene.ngeom > bare.ngeom and scene.nlight > bare.nlight
    with pytest.raises(
        ValueError,
        match=r"^timestep must be a positive number of seconds, "
        r"got 0\.0$",
    ):
        rig.build_spec(timestep=0.0)
    with pytest.raises(ValueError, match=r"^params: expected HeliParams, found str$"):
        rig.build_spec("nominal")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^mismatch: expected Mismatch, found dict$"):
        rig.build_spec(NOMINAL, {})  # type: ignore[arg-type]
    assert rig._assets() == rig.ASSETS
    assert (rig.ASSETS / "heli3dof.xml").is_file() and rig.MODEL_XML.parent == rig.ASSETS


def test_assets_are_found_in_a_wheel_and_in_a_checkout(tmp_path) -> None:
    """A wheel installs the MJCF as heli_mj/assets; a checkout keeps it beside heli_mj."""
    wheel = tmp_path / "site-packages" / "heli_mj"
    (wheel / "assets").mkdir(parents=True)
    (wheel / "assets" / "heli3dof.xml").write_text("<mujoco/>")
    assert rig._assets(wheel) == wheel / "assets"
    checkout = tmp_path / "repo" / "heli_mj"
    checkout.mkdir(parents=True)
    assert rig._assets(checkout) == tmp_path / "repo" / "assets"


def test_set_state_and_the_named_read_outs(nominal: mujoco.MjModel, index: rig.RigIndex) -> None:
    """set_state puts exactly the given state (travel and rates 0 unless given) and the
    read-outs return the entries their names say, with the sensors' own sizes."""
    d = mujoco.MjData(nominal)
    rig.set_state(nominal, d, index, 0.1, -0.2)
    np.testing.assert_array_equal(d.qpos[[index.qpos[j] for j in rig.JOINTS]], [0.0, 0.1, -0.2])
    np.testing.assert_array_equal(d.qvel, 0.0)
    rig.set_state(nominal, d, index, 0.1, -0.2, 0.3, -0.4, 0.5, 0.6)
    np.testing.assert_array_equal(index.state(d), [0.1, -0.2, 0.3, -0.4])
    assert index.travel_state(d) == (0.5, 0.6)
    assert index.K_f == NOMINAL.K_f
    index.set_ctrl(d, (20.0, -3.0))
    mujoco.mj_forward(nominal, d)
    np.testing.assert_array_equal(index.applied_input(d), [12.0, -3.0])
    np.testing.assert_array_equal(index.thrust(d), [NOMINAL.K_f * 12.0, NOMINAL.K_f * -3.0])
    for i in range(nominal.nsensor):
        s = nominal.sensor(i)
        assert index.read(d, s.name).shape == (int(s.dim[0]),)
    np.testing.assert_array_equal(index.read(d, "front_force"), [12.0])
    assert oracles.joint_inertia(nominal) == oracles.joint_inertia(nominal, 0.0, 0.0)
    assert oracles.gravity_torque_elevation(nominal, 0.2) == oracles.gravity_torque_elevation(
        nominal, 0.2, 0.0
    )


# ---------------------------------------------------------------------------
# The builder on edited copies of the XML (what the shipped one does not exercise)
# ---------------------------------------------------------------------------


def _edited_xml(tmp_path, monkeypatch, *edits: tuple[str, str]) -> None:
    """Point the builder at a copy of ``heli3dof.xml`` with each ``(text, replacement)``."""
    text = rig.MODEL_XML.read_text()
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / "heli3dof.xml"
    path.write_text(text)
    monkeypatch.setattr(rig, "MODEL_XML", path)


@pytest.mark.parametrize("change", [{}, {"J_eps": 1.3, "m_h": 0.9, "L_a": 0.7}])
def test_builder_realises_the_parameters_off_the_arm_line(
    tmp_path, monkeypatch, change: dict[str, float]
) -> None:
    """Physics: the layout equations of ``_mass_layout`` (assets/README.md) hold for an arm
    whose centre of mass is above the arm line (z = 0.015 m) with a tube inertia not
    symmetric about it (iyy != izz), and a helicopter hung 0.02 m below the line: MuJoCo's
    mass matrix gives J_eps (1e-9) and its gravity torque is the balanced pendulum
    -m_h g L_a sin(eps) (1e-9). The shipped XML has all three at zero or equal, where the
    z terms of the layout and the choice of iyy cannot be seen."""
    _edited_xml(
        tmp_path,
        monkeypatch,
        (
            '<inertial pos="0.09 0 0" mass="0.25" diaginertia="0.00004 0.021675 0.021675"/>',
            '<inertial pos="0.09 0 0.015" mass="0.25" diaginertia="0.004 0.021675 0.024"/>',
        ),
        ('<body name="helicopter" pos="0.66 0 0">', '<body name="helicopter" pos="0.66 0 -0.02">'),
    )
    params = NOMINAL.replace(**change)
    m = rig.build_model(params)
    assert float(m.body("arm").ipos[2]) == 0.015 and float(m.body("helicopter").pos[2]) == -0.02
    J_eps, J_p = oracles.joint_inertia(m)
    assert J_eps == pytest.approx(params.J_eps, rel=1e-9)
    assert J_p == pytest.approx(params.J_p, rel=1e-12)
    assert oracles.gravity_torque_elevation(m, 0.0) == pytest.approx(0.0, abs=1e-12)
    for eps, p in ((0.3, 0.2), (-0.25, -0.4)):
        assert oracles.gravity_torque_elevation(m, eps, p) == pytest.approx(
            -params.m_h * params.g * params.L_a * math.sin(eps), rel=1e-9
        )


@pytest.mark.parametrize("integrator", ["implicitfast", "RK4"])
def test_motor_lag_is_the_exact_first_order_response_under_either_integrator(
    tmp_path, monkeypatch, integrator: str
) -> None:
    """Physics: with a motor lag tau the applied input after n physics steps of a step
    command u is ``u (1 - exp(-n h / tau))`` to 1e-7 V at every step, under the XML's
    implicitfast (``filterexact``, exact) and under RK4, for which the builder switches to
    the plain ``filter`` (RK4's error here is ~2e-9 V; ``filterexact`` under RK4 would lag
    by half a step, ~0.1 V at first; assets/README.md)."""
    if integrator != "implicitfast":
        _edited_xml(
            tmp_path, monkeypatch, ('integrator="implicitfast"', f'integrator="{integrator}"')
        )
    tau = 0.02
    m = rig.build_model(mismatch=rig.Mismatch(motor_lag_s=tau))
    assert m.opt.integrator == getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    index = rig.RigIndex.of(m)
    d = mujoco.MjData(m)
    index.set_ctrl(d, (10.0, -6.0))
    rig.set_state(m, d, index, 0.0, 0.0)
    h = m.opt.timestep
    for n in range(1, 121):
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        want = np.array([10.0, -6.0]) * (1.0 - math.exp(-n * h / tau))
        np.testing.assert_allclose(
            index.applied_input(d), want, rtol=0, atol=1e-7, err_msg=f"step {n}"
        )


def test_a_spec_in_radians_gets_the_same_stops(tmp_path, monkeypatch) -> None:
    """Plumbing: the stops are written in the unit of the spec's compiler; an XML in
    radians (``<compiler angle="radian">``) compiles to the same joint ranges as the
    shipped one in degrees (1e-15 rad)."""
    degrees = rig.build_model(NOMINAL.replace(elev_limit_deg=25.0, pitch_limit_deg=30.0))
    _edited_xml(tmp_path, monkeypatch, ('angle="degree"', 'angle="radian"'))
    radians = rig.build_model(NOMINAL.replace(elev_limit_deg=25.0, pitch_limit_deg=30.0))
    for joint, deg in (("elevation", 25.0), ("pitch", 30.0)):
        np.testing.assert_allclose(
            radians.joint(joint).range, degrees.joint(joint).range, rtol=0, atol=1e-15
        )
        np.testing.assert_allclose(
            radians.joint(joint).range, [-math.radians(deg), math.radians(deg)], rtol=0, atol=1e-15
        )
