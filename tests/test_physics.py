"""Eq. (1) in both of its homes against truths that do not share their code.

Eq. (1) is written twice by design: ``helpers.oracles.xdot`` (written from the paper, the
tests' oracle) and ``heli_mj.plants.analytic.accelerations`` (the plant the loop
integrates, with the travel equation). Every test here checks one or both against
something independent of them: MuJoCo's own dynamics of the rig (generalised forces
and finite differences of ``qacc``), closed-form solutions, or ``solve_ivp``. The
operating points have nonzero elevation *and* pitch, where ``cos p`` matters.

The MuJoCo rig is a 3-DOF body that eq. (1) simplifies in exactly two ways, both
measured here rather than hidden in a tolerance:

* the travel joint: eq. (1) is the rig with travel held fixed, i.e. the elevation and
  pitch rows of ``M(q) qacc = f`` with the travel row and column removed (a locked
  joint; at rest there are no velocity terms);
* the elevation inertia depends on pitch: the helicopter body has ``I_zz = J_p``
  and ``I_yy = 0.002 kg m^2`` (``assets/heli3dof.xml``), so pitching it by ``p`` gives
  ``M_ee = J_eps + (J_p - I_yy) sin^2 p`` (up to 0.9 % within the pitch stops).
"""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest
from helpers import oracles
from scipy.integrate import solve_ivp

from heli_mj.plants import rig
from heli_mj.plants.analytic import (
    NOMINAL_TRAVEL,
    AnalyticPlant,
    TravelModel,
    accelerations,
    analytic_period,
    apply_stops,
    pack_params,
)
from heli_mj_controllers import model as design
from heli_mj_controllers.params import NOMINAL, HeliParams

P = NOMINAL
PV = oracles.params_vector(P)
PF = pack_params(P, NOMINAL_TRAVEL, 1e-3, 1, 1.0)
PF_QUIET = pack_params(P, NOMINAL_TRAVEL, 1e-3, 1, 0.0)  # disturbance off


def _states(n: int, seed: int) -> np.ndarray:
    """Random rows [eps, p, u_front, u_back] inside the stops and the voltage range."""
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [
            rng.uniform(-0.5, 0.5, n),
            rng.uniform(-0.55, 0.55, n),
            rng.uniform(-12, 12, n),
            rng.uniform(-12, 12, n),
        ]
    )


def _xdot(eps: float, p: float, u0: float, u1: float) -> np.ndarray:
    return oracles.xdot(np.array([eps, p, 0.0, 0.0]), np.array([u0, u1]), np.zeros(2), PV)[2:]


def _plant(eps: float, p: float, u0: float, u1: float, lam_rate: float = 0.0) -> np.ndarray:
    return np.array(accelerations(eps, p, 0.0, lam_rate, u0, u1, 0.0, PF_QUIET))


class _Rig:
    """The MuJoCo rig at rest at (eps, p) with the command u: forces, mass matrix, qacc."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.index = rig.RigIndex.of(model)
        self.rows = [self.index.elevation, self.index.pitch]

    def at(self, eps: float, p: float, u: tuple[float, float], dtravel: float = 0.0) -> None:
        self.index.set_ctrl(self.data, u)
        rig.set_state(self.model, self.data, self.index, eps, p, dtravel=dtravel)

    def force(self) -> np.ndarray:
        """Generalised forces (travel, elevation, pitch order of qvel), N m."""
        d = self.data
        return d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias

    def mass(self) -> np.ndarray:
        M = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, M)
        return M

    def locked_qacc(self, eps: float, p: float, u: tuple[float, float]) -> np.ndarray:
        """[eps'', p''] with travel locked: the mass matrix without its travel row and column."""
        self.at(eps, p, u)
        r = self.rows
        return np.linalg.solve(self.mass()[np.ix_(r, r)], self.force()[r])


# Function-scoped fixtures (a build takes ~4 ms): mutation testing credits the builder's
# code only to the tests that call it, and a module fixture calls it once.
@pytest.fixture
def nominal_rig() -> _Rig:
    return _Rig(rig.build_model())


@pytest.fixture
def round_rig() -> _Rig:
    """The rig with a round helicopter body: inertia J_p about every axis.

    Pitching it then leaves the elevation inertia alone: the second of the two
    simplifications of eq. (1) (module docstring) is gone. The counterweight is solved
    again by the rig's own layout rule, so the elevation inertia stays J_eps and the arm
    stays balanced with the pendulum moment m_h L_a.
    """
    spec = rig.build_spec()
    spec.body("helicopter").inertia = [P.J_p, P.J_p, P.J_p]
    rig._mass_layout(spec, P, rig.NO_MISMATCH)
    return _Rig(spec.compile())


# -- eq. (1) against MuJoCo ------------------------------------------------------


def test_eq1_equals_mujoco_generalised_forces_at_nonzero_elevation_and_pitch(nominal_rig):
    """J_eps eps'' and J_p p'' of both implementations of eq. (1) equal MuJoCo's generalised
    forces on the elevation and pitch hinges (thrust through ``cos p``, gravity through
    ``sin eps``) at 40 random states at rest, to 1e-9 N m (round-off of sums of ~10 N m).

    The mass matrix is checked alongside: travel-locked it is
    ``diag(J_eps + (J_p - I_yy) sin^2 p, J_p)`` to 1e-9 kg m^2, the only inertia
    difference from eq. (1) (module docstring).
    """
    r = nominal_rig
    iyy = 0.002  # kg m^2, the helicopter's own inertia about the elevation axis (the XML)
    for eps, p, u0, u1 in _states(40, seed=1):
        r.at(eps, p, (u0, u1))
        f = r.force()[r.rows]
        for acc in (_xdot(eps, p, u0, u1), _plant(eps, p, u0, u1)[:2]):
            np.testing.assert_allclose([P.J_eps * acc[0], P.J_p * acc[1]], f, rtol=0, atol=1e-9)
        M = r.mass()[np.ix_(r.rows, r.rows)]
        np.testing.assert_allclose(
            M, np.diag([P.J_eps + (P.J_p - iyy) * math.sin(p) ** 2, P.J_p]), rtol=0, atol=1e-9
        )


def _fd_jacobian(f, z0: np.ndarray) -> np.ndarray:
    """Central differences of f([eps, p, u0, u1]) -> [eps'', p''] at z0."""
    h = np.array([1e-5, 1e-5, 1e-3, 1e-3])  # rad, rad, V, V
    J = np.zeros((2, 4))
    for k in range(4):
        dz = np.zeros(4)
        dz[k] = h[k]
        J[:, k] = (np.asarray(f(*(z0 + dz))) - np.asarray(f(*(z0 - dz)))) / (2 * h[k])
    return J


def _eq1_jacobian(eps: float, p: float, u0: float, u1: float) -> np.ndarray:
    """d[eps'', p'']/d[eps, p, u0, u1] of eq. (1), differentiated by hand."""
    ke = P.K_f * P.L_a / P.J_eps
    kp = P.K_f * P.L_h / P.J_p
    return np.array(
        [
            [
                -P.m_h * P.g * P.L_a * math.cos(eps) / P.J_eps,
                -ke * math.sin(p) * (u0 + u1),
                ke * math.cos(p),
                ke * math.cos(p),
            ],
            [0.0, 0.0, kp, -kp],
        ]
    )


OPERATING_POINTS = [
    (0.25, 0.45, 6.0, 4.0),
    (-0.3, -0.5, 3.0, 8.0),
    (0.4, 0.3, 9.0, 5.0),
    (-0.1, 0.5, -2.0, 7.0),
]


@pytest.mark.parametrize("z0", OPERATING_POINTS)
def test_eq1_jacobian_equals_mujoco_finite_differences_at_nonzero_pitch(round_rig, z0):
    """Finite differences of MuJoCo's travel-locked qacc on the round rig (fixture) w.r.t.
    elevation, pitch and both commands equal the hand-derived Jacobian of eq. (1), and so
    do the finite differences of ``xdot`` and of the plant's ``accelerations``.

    Tolerance 1e-6 (1/s^2 per rad or per V) + 1e-6 relative: central differences with
    h = 1e-5 rad / 1e-3 V have a truncation error ~h^2 |f'''| < 1e-8 and a round-off
    ~1e-16 / h; dropping ``cos p`` changes the pitch column by ~100 %.
    """
    z0 = np.array(z0)
    J = _eq1_jacobian(*z0)
    mj = _fd_jacobian(lambda e, p, a, b: round_rig.locked_qacc(e, p, (a, b)), z0)
    for name, got in (
        ("MuJoCo", mj),
        ("xdot", _fd_jacobian(_xdot, z0)),
        ("accelerations", _fd_jacobian(lambda *z: _plant(*z)[:2], z0)),
    ):
        np.testing.assert_allclose(got, J, rtol=1e-6, atol=1e-6, err_msg=name)


def test_eq1_accelerations_equal_mujoco_on_the_round_rig(round_rig):
    """With travel locked and the body round, MuJoCo's qacc is eq. (1) exactly: both
    implementations agree with it to 1e-9 rad/s^2 at 40 random states at rest."""
    for eps, p, u0, u1 in _states(40, seed=2):
        qacc = round_rig.locked_qacc(eps, p, (u0, u1))
        np.testing.assert_allclose(_xdot(eps, p, u0, u1), qacc, rtol=0, atol=1e-9)
        np.testing.assert_allclose(_plant(eps, p, u0, u1)[:2], qacc, rtol=0, atol=1e-9)


# -- the travel equation of the analytic plant against MuJoCo -------------------------


def test_travel_equation_against_mujoco(nominal_rig):
    """The plant's travel equation against MuJoCo's travel row at 40 random states, to
    1e-9 (N m, kg m^2):

    * its inertia ``J_lambda(eps)`` is MuJoCo's ``M_travel,travel`` at pitch 0;
    * its torque ``-K_f L_a cos(eps) sin(p) (u0 + u1) + K_f L_h sin(eps) (u0 - u1)
      - b lambda'`` is MuJoCo's generalised travel force at rest in elevation. The second
      term is the component of the pitch torque about the vertical (the pitch axis is
      the arm, tilted by eps); the plant left it out until the travel gap of issue 18
      (``docs/tracking.md``), so it is asserted here on its own as well.
    """
    r = nominal_rig
    t = r.index.travel
    rng = np.random.default_rng(3)
    for eps, p, u0, u1 in _states(40, seed=3):
        rate = rng.uniform(-2.0, 2.0)
        r.at(eps, 0.0, (u0, u1))
        J = NOMINAL_TRAVEL.inertia(eps)
        assert r.mass()[t, t] == pytest.approx(J, rel=1e-9)
        r.at(eps, p, (u0, u1), dtravel=rate)
        assert r.force()[t] == pytest.approx(J * _plant(eps, p, u0, u1, lam_rate=rate)[2], abs=1e-9)
        r.at(eps, 0.0, (u0, u1))
        pitch_torque = P.K_f * P.L_h * math.sin(eps) * (u0 - u1)
        assert r.force()[t] == pytest.approx(pitch_torque, abs=1e-9)
        assert J * _plant(eps, 0.0, u0, u1)[2] == pytest.approx(pitch_torque, abs=1e-9)


def _free_swing_plant() -> AnalyticPlant:
    """The analytic plant with no travel damping, no disturbance, no stops."""
    t = NOMINAL_TRAVEL
    return AnalyticPlant(
        disturbance_scale=0.0, stops=False, travel=TravelModel(t.J0, t.Jc, t.Js, damping=0.0)
    )


def test_travel_conserves_angular_momentum_while_the_elevation_swings():
    """With no travel torque (pitch 0, no thrust, no damping) Lagrange's travel equation
    is ``d/dt (J_lambda(eps) lambda') = 0``: the vertical angular momentum is conserved
    while the arm swings from eps = 0.4 to -0.4 rad and its travel inertia changes by
    a third. The RK4 plant over 3 s keeps ``J_lambda(eps) lambda'`` to 1e-10 relative.

    Reproduces the travel gap of issue 18: the plant integrated ``J lambda'' = torque``
    and dropped ``J_lambda'(eps) eps' lambda'``, keeping lambda' constant instead (the
    momentum then drifted by 64 %).
    """
    plant = _free_swing_plant()
    plant.reset(np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.5]))
    momenta, elevations = [], []
    for k in range(3000):
        plant.step(k * 1e-3, np.zeros(2))
        x = plant.state()
        momenta.append(NOMINAL_TRAVEL.inertia(x[0]) * x[5])
        elevations.append(x[0])
    assert min(elevations) < -0.39 and max(elevations) > 0.39  # the swing happened
    np.testing.assert_allclose(momenta, NOMINAL_TRAVEL.inertia(0.4) * 0.5, rtol=1e-10)


def test_travel_follows_the_rig_through_a_free_swing():
    """The same free swing on the MuJoCo rig (travel damping 0, 0.5 ms steps): the
    plant's travel stays within 3e-3 rad of the rig's over 3 s (2.2e-3 measured; the
    elevations differ by up to 0.03 rad because the plant's eq. (1) has no centrifugal
    term, and the rig's off-diagonal inertia is left out). Without the momentum term
    the plant was 0.35 rad off.
    """
    m = rig.build_model(mismatch=rig.Mismatch(travel_damping=0.0))
    d = mujoco.MjData(m)
    ix = rig.RigIndex.of(m)
    x0 = [0.4, 0.0, 0.0, 0.0, 0.0, 0.5]
    rig.set_state(m, d, ix, *x0[:4], travel=x0[4], dtravel=x0[5])
    per_period = int(round(1e-3 / m.opt.timestep))
    plant = _free_swing_plant()
    plant.reset(np.array(x0))
    worst = 0.0
    for k in range(3000):
        for _ in range(per_period):
            mujoco.mj_step(m, d)
        plant.step(k * 1e-3, np.zeros(2))
        worst = max(worst, abs(plant.state()[4] - ix.travel_state(d)[0]))
    assert worst < 3e-3


# -- closed forms ---------------------------------------------------------------------


def test_hover_at_nonzero_pitch_is_an_equilibrium_and_travel_follows_its_closed_form():
    """Equal commands ``u = m_h g sin(eps*) / (2 K_f cos p0)`` hold elevation at eps* and
    pitch at p0 (eq. (1): zero torques), while the tilted thrust turns the arm:
    ``J lambda'' = F - b lambda'`` with constant ``F = -2 K_f L_a cos(eps*) sin(p0) u``, so
    ``lambda'(t) = (F / b)(1 - exp(-b t / J))``. The RK4 plant over 2 s (no disturbance,
    no stops) keeps the angles to 1e-12 rad and the travel to 1e-9 rad.
    """
    eps, p0 = 0.3, 0.4
    u = P.m_h * P.g * math.sin(eps) / (2 * P.K_f * math.cos(p0))
    plant = AnalyticPlant(disturbance_scale=0.0, stops=False)
    plant.reset(np.array([eps, p0, 0.0, 0.0]))
    for k in range(2000):
        plant.step(k * 1e-3, np.array([u, u]))
    x = plant.state()
    np.testing.assert_allclose(x[:4], [eps, p0, 0.0, 0.0], rtol=0, atol=1e-12)
    J, b, t = NOMINAL_TRAVEL.inertia(eps), NOMINAL_TRAVEL.damping, 2.0
    F = -2.0 * P.K_f * P.L_a * math.cos(eps) * math.sin(p0) * u
    rate = F / b * (1.0 - math.exp(-b * t / J))
    angle = F / b * (t - J / b * (1.0 - math.exp(-b * t / J)))
    np.testing.assert_allclose(x[4:], [angle, rate], rtol=0, atol=1e-9)


def test_elevation_swing_conserves_its_energy_at_nonzero_pitch():
    """With equal constant commands the pitch stays at p0 and the elevation is a pendulum
    with the constant torque ``2 K_f L_a cos(p0) u``, whose energy
    ``E = J eps'^2 / 2 - 2 K_f L_a cos(p0) u eps - m_h g L_a cos(eps)`` is conserved.
    Checked on the RK4 plant (1 ms, 3 s: drift < 1e-9 J) and on ``xdot`` through
    solve_ivp (rtol 1e-11: drift < 1e-8 J); the swing spans 0.35 rad.
    """
    p0, u = 0.45, 3.0

    def energy(eps: np.ndarray, rate: np.ndarray) -> np.ndarray:
        return (
            0.5 * P.J_eps * rate**2
            - 2 * P.K_f * P.L_a * math.cos(p0) * u * eps
            - P.m_h * P.g * P.L_a * np.cos(eps)
        )

    plant = AnalyticPlant(disturbance_scale=0.0, stops=False)
    plant.reset(np.array([-0.2, p0, 0.0, 0.0]))
    xs = []
    for k in range(3000):
        plant.step(k * 1e-3, np.array([u, u]))
        xs.append(plant.state())
    xs = np.array(xs)
    assert np.ptp(xs[:, 0]) > 0.3
    np.testing.assert_allclose(xs[:, 1], p0, rtol=0, atol=1e-13)
    E = energy(xs[:, 0], xs[:, 2])
    assert np.ptp(E) < 1e-9 and abs(E[0] - energy(-0.2, 0.0)) < 1e-9
    # the rates first (a NaN there keeps solve_ivp refining its step for minutes)
    x1 = np.array([-0.2, p0, 0.3, -0.1])
    np.testing.assert_array_equal(oracles.xdot(x1, np.array([u, u]), np.zeros(2), PV)[:2], x1[2:])
    sol = solve_ivp(
        lambda t, x: oracles.xdot(x, np.array([u, u]), np.zeros(2), PV),
        (0, 3),
        [-0.2, p0, 0.0, 0.0],
        rtol=1e-11,
        atol=1e-12,
        dense_output=True,
    )
    ys = sol.sol(np.linspace(0, 3, 301))
    np.testing.assert_allclose(ys[1], p0, rtol=0, atol=1e-12)
    assert np.ptp(energy(ys[0], ys[2])) < 1e-8


def test_pitch_follows_its_closed_form_with_the_paper_disturbance():
    """Eq. (1) for pitch has no state dependence: with constant commands and
    ``w_p = 0.01 sin(5 t)`` (Section 6),
    ``p(t) = p0 + p0' t + a t^2 / 2 + (0.01 / J_p)(t / 5 - sin(5 t) / 25)`` with
    ``a = K_f L_h (u0 - u1) / J_p``. The RK4 plant (disturbance on) and solve_ivp of
    ``xdot`` with ``heli_mj_controllers.model.disturbance`` agree with it over 0.5 s to 1e-10 rad.
    """
    p0, dp0, u0, u1 = 0.1, -0.3, 2.0, 1.5
    a = P.K_f * P.L_h * (u0 - u1) / P.J_p
    ts = np.arange(1, 501) * 1e-3

    def closed(t: np.ndarray) -> np.ndarray:
        return p0 + dp0 * t + 0.5 * a * t**2 + 0.01 / P.J_p * (t / 5 - np.sin(5 * t) / 25)

    plant = AnalyticPlant(stops=False)
    plant.reset(np.array([0.2, p0, 0.0, dp0]))
    ps = []
    for k in range(500):
        plant.step(k * 1e-3, np.array([u0, u1]))
        ps.append(plant.state()[1])
    np.testing.assert_allclose(ps, closed(ts), rtol=0, atol=1e-10)
    sol = solve_ivp(
        lambda t, x: oracles.xdot(x, np.array([u0, u1]), design.disturbance(t), PV),
        (0, 0.5),
        [0.2, p0, 0.0, dp0],
        rtol=1e-12,
        atol=1e-13,
        dense_output=True,
    )
    np.testing.assert_allclose(sol.sol(ts)[1], closed(ts), rtol=0, atol=1e-10)


def test_disturbance_torques_are_the_papers():
    """``w_eps = 0.01 sin(10 t)``, ``w_p = 0.01 sin(5 t)`` N m (Section 6), scaled, enter
    both implementations divided by J_eps and J_p: checked at 20 times to 1e-15."""
    pf_half = pack_params(P, NOMINAL_TRAVEL, 1e-3, 1, 0.5)
    for t in np.linspace(0.05, 9.0, 20):
        w = np.array([0.01 * math.sin(10 * t), 0.01 * math.sin(5 * t)])
        np.testing.assert_allclose(design.disturbance(t), w, rtol=0, atol=1e-16)
        np.testing.assert_allclose(design.disturbance(t, amplitude=2.0), 2 * w, rtol=0, atol=1e-16)
        x = np.array([0.1, 0.2, 0.0, 0.0])
        with_w = oracles.xdot(x, np.array([1.0, 2.0]), w, PV)[2:]
        without = oracles.xdot(x, np.array([1.0, 2.0]), np.zeros(2), PV)[2:]
        np.testing.assert_allclose(with_w - without, [w[0] / P.J_eps, w[1] / P.J_p], atol=1e-15)
        a = np.array(accelerations(0.1, 0.2, 0.0, 0.0, 1.0, 2.0, t, pf_half))
        a0 = np.array(accelerations(0.1, 0.2, 0.0, 0.0, 1.0, 2.0, t, PF_QUIET))
        np.testing.assert_allclose(
            (a - a0)[:2], [0.5 * w[0] / P.J_eps, 0.5 * w[1] / P.J_p], rtol=0, atol=1e-15
        )
        assert a[2] == a0[2]


def test_xdot_integrates_the_rates_and_g_is_the_gravity_term():
    """The first half of eq. (5)'s right-hand side is the rate, and g(x) of eq. (5) is
    eq. (1)'s gravity term ``-m_h g L_a sin(eps) / J_eps`` in row 3 alone (random states,
    1e-15)."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = rng.uniform(-1, 1, 4)
        u = rng.uniform(-12, 12, 2)
        out = oracles.xdot(x, u, np.zeros(2), PV)
        np.testing.assert_array_equal(out[:2], x[2:])
        g = oracles.g_nonlinear(x, PV)
        np.testing.assert_allclose(
            g, [0, 0, -P.m_h * P.g * P.L_a * math.sin(x[0]) / P.J_eps, 0], rtol=0, atol=1e-15
        )
        # xdot = A x + B u + g(x) of eq. (5) at cos p = 1 (p = 0)
        m = design.design_model(P)
        x[1] = 0.0
        np.testing.assert_allclose(
            oracles.xdot(x, u, np.zeros(2), PV),
            m.A @ x + m.B @ u + oracles.g_nonlinear(x, PV),
            atol=1e-13,
        )


def test_params_vector_follows_the_parameters():
    """xdot reads every parameter from ``params_vector``: doubling each one of them changes
    the accelerations as eq. (1) says (closed forms at one state, 1e-12)."""
    x = np.array([0.3, 0.4, 0.0, 0.0])
    u = np.array([5.0, 2.0])
    for name in ("J_eps", "J_p", "K_f", "m_h", "L_a", "L_h", "g"):
        q = P.replace(**{name: 2 * getattr(P, name)})
        acc = oracles.xdot(x, u, np.zeros(2), oracles.params_vector(q))[2:]
        expected = [
            (q.K_f * q.L_a * math.cos(0.4) * 7.0 - q.m_h * q.g * q.L_a * math.sin(0.3)) / q.J_eps,
            q.K_f * q.L_h * 3.0 / q.J_p,
        ]
        np.testing.assert_allclose(acc, expected, rtol=1e-12, err_msg=name)


# -- the plant's period: saturation, stops, substeps -----------------------------------


def test_a_period_saturates_its_input_and_reports_it():
    """The period applies ``clip(v, -u_max, u_max)``: a command beyond the limit moves the
    plant exactly as the limit does (bit for bit), and the applied input is reported."""
    x = np.array([0.1, 0.2, 0.3, -0.1, 0.0, 0.4])
    outs = []
    for v in ([20.0, -30.0], [12.0, -12.0]):
        x_next, u, contact = np.zeros(6), np.zeros(2), np.zeros(2, dtype=np.bool_)
        analytic_period(0.3, np.array(v), x.copy(), PF, False, x_next, u, contact)
        np.testing.assert_array_equal(u, [12.0, -12.0])
        outs.append(x_next)
    np.testing.assert_array_equal(outs[0], outs[1])
    x_next, u, contact = np.zeros(6), np.zeros(2), np.zeros(2, dtype=np.bool_)
    analytic_period(0.3, np.array([5.0, -7.0]), x.copy(), PF, False, x_next, u, contact)
    np.testing.assert_array_equal(u, [5.0, -7.0])


@pytest.mark.parametrize("axis, sign", [(0, 1), (0, -1), (1, 1), (1, -1)])
def test_stops_are_inelastic_on_both_sides_of_both_axes(axis, sign):
    """An angle past (or on) a stop is put on it and loses its outward velocity; an inward
    velocity is kept; the other axis is untouched and reports no contact."""
    lims = (P.elev_limit, P.pitch_limit)
    other = 1 - axis
    for over, outward, expect_rate in ((0.02, 1.5, 0.0), (0.0, 1.5, 0.0), (0.02, -1.5, -1.5)):
        x = np.array([0.05, -0.05, 0.7, -0.6, 0.0, 0.0])
        x[axis] = sign * (lims[axis] + over)
        x[2 + axis] = sign * outward
        contact = apply_stops(x, *lims)
        assert contact[axis] and not contact[other]
        assert x[axis] == sign * lims[axis]
        assert x[2 + axis] == sign * expect_rate
        assert (x[other], x[2 + other]) == ((0.05, -0.05)[other], (0.7, -0.6)[other])
    x = np.array([lims[0] - 1e-9, -lims[1] + 1e-9, 1.0, -1.0, 0.0, 0.0])
    assert apply_stops(x, *lims) == (False, False)
    np.testing.assert_array_equal(x, [lims[0] - 1e-9, -lims[1] + 1e-9, 1.0, -1.0, 0.0, 0.0])


def test_a_plant_period_of_several_substeps_is_that_many_single_steps():
    """dt_control = 5 dt: one period equals five periods of one step (the disturbance read
    at each substep's own time), to 1e-15; and the contact of any substep is reported."""
    x0 = np.array([0.2, 0.3, 0.5, -0.4, 0.0, 0.1])
    coarse = AnalyticPlant(dt_control=5e-3, dt=1e-3)
    fine = AnalyticPlant(dt_control=1e-3, dt=1e-3)
    coarse.reset(x0)
    fine.reset(x0)
    coarse.step(0.7, np.array([3.0, 1.0]))
    for k in range(5):
        fine.step(0.7 + k * 1e-3, np.array([3.0, 1.0]))
    np.testing.assert_allclose(coarse.state(), fine.state(), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(coarse.contact(), [False, False])  # far from the stops
    hit = AnalyticPlant(dt_control=5e-3, dt=1e-3)
    hit.reset(np.array([P.elev_limit - 1e-4, 0.0, 0.5, 0.0]))  # reaches the stop in ~0.2 ms
    hit.step(0.0, np.array([-5.0, -5.0]))  # and falls back off it
    assert hit.contact()[0] and not hit.contact()[1] and hit.state()[0] < P.elev_limit


def test_perturbed_parameters_reach_the_plant():
    """AnalyticPlant(params) integrates eq. (1) with those parameters: one period at a
    perturbed parameter set equals solve_ivp of ``xdot`` at the same set (1e-10)."""
    q = HeliParams(J_eps=1.2, J_p=0.05, K_f=0.6, m_h=1.1, L_a=0.7, L_h=0.2, g=9.7)
    plant = AnalyticPlant(q, dt_control=1e-2, dt=1e-3, disturbance_scale=0.0, stops=False)
    x0 = np.array([0.1, 0.3, 0.2, -0.5])
    plant.reset(x0)
    plant.step(0.0, np.array([4.0, 2.5]))
    # the rates first (a NaN there keeps solve_ivp at rtol 1e-12 refining its step)
    np.testing.assert_array_equal(
        oracles.xdot(x0, np.array([4.0, 2.5]), np.zeros(2), oracles.params_vector(q))[:2], x0[2:]
    )
    ref = solve_ivp(
        lambda t, x: oracles.xdot(x, np.array([4.0, 2.5]), np.zeros(2), oracles.params_vector(q)),
        (0, 1e-2),
        x0,
        rtol=1e-12,
        atol=1e-13,
    ).y[:, -1]
    np.testing.assert_allclose(plant.state()[:4], ref, rtol=0, atol=1e-10)


# -- the MuJoCo plant's period against MuJoCo's own Python API --------------------------


def test_mujoco_period_is_mj_step_with_the_command_and_the_paper_disturbance():
    """``MujocoPlant.step`` (the compiled period) against the same rig stepped here with
    MuJoCo's Python API: ``ctrl`` = the command (MuJoCo clamps it), ``qfrc_applied`` =
    the paper's disturbance on the elevation and pitch hinges, ``mj_step`` once per
    physics step. Over 700 periods that drive both hinges into their stops, the state is
    the same bit for bit, the applied input is the clamped command, the thrust is
    ``K_f`` times MuJoCo's actuator force, and the stop torques and contacts are the
    ``jointlimitfrc`` sensors."""
    from heli_mj.plants.mujoco_rig import MujocoPlant

    plant = MujocoPlant(dt_control=1e-3, disturbance_scale=1.5)
    m = plant.model
    d = mujoco.MjData(m)
    ix = rig.RigIndex.of(m)
    x0 = np.array([0.1, -0.2, 0.3, -0.4, 0.5, 0.6])
    plant.reset(x0)
    rig.set_state(m, d, ix, *x0[:4], travel=x0[4], dtravel=x0[5])
    np.testing.assert_array_equal(plant.state(), x0)
    substeps = round(1e-3 / m.opt.timestep)
    ds = 1.5
    contacts = np.zeros(2, dtype=bool)
    for k in range(700):
        t = k * 1e-3
        v = np.array([14.0, 6.0]) if k < 500 else np.array([-13.0, 2.0])
        plant.step(t, v)
        ix.set_ctrl(d, v)
        d.qfrc_applied[ix.elevation] = ds * 0.01 * math.sin(10.0 * t)
        d.qfrc_applied[ix.pitch] = ds * 0.01 * math.sin(5.0 * t)
        for _ in range(substeps):
            mujoco.mj_step(m, d)
        eps, p, de, dp = ix.state(d)
        lam, dlam = ix.travel_state(d)
        np.testing.assert_array_equal(plant.state(), [eps, p, de, dp, lam, dlam])
        np.testing.assert_array_equal(plant.applied(), np.clip(v, -12.0, 12.0))
        extra = plant.extras()
        np.testing.assert_array_equal(extra["actuator_force"], ix.thrust(d))
        np.testing.assert_array_equal(extra["limit_force"], ix.limit_force(d))
        np.testing.assert_array_equal(plant.contact(), ix.at_stop(d))
        contacts |= plant.contact()
        assert plant.diverged() is None
    assert contacts.all()  # both stops were reached, so their sensors were read


def test_a_mujoco_warning_ends_the_period_with_its_code(tmp_path, monkeypatch):
    """A command MuJoCo refuses (NaN) raises its warning mjWARN_BADCTRL, which the period
    returns as code 10 + the warning's index and the plant reports by name."""
    from heli_mj.plants.base import MUJOCO_WARNING

    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory
    from heli_mj.plants.mujoco_rig import MujocoPlant

    plant = MujocoPlant()
    plant.reset(np.array([0.1, 0.2, 0.0, 0.0]))
    plant.step(0.0, np.array([0.5, 0.5]))
    assert plant.diverged() is None
    plant.step(1e-3, np.array([math.nan, 1.0]))
    assert plant._code == MUJOCO_WARNING + int(mujoco.mjtWarning.mjWARN_BADCTRL)
    assert plant.diverged() == "MuJoCo warning mjWARN_BADCTRL"


def test_a_single_mujoco_warning_is_enough(tmp_path, monkeypatch):
    """One physics step per period: the bad command warns once, and once is a divergence."""
    from heli_mj.plants.base import MUJOCO_WARNING

    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory
    from heli_mj.plants.mujoco_rig import MujocoPlant

    plant = MujocoPlant(dt_control=5e-4)
    plant.reset(np.array([0.1, 0.2, 0.0, 0.0]))
    plant.step(0.0, np.array([math.nan, 1.0]))
    assert int(plant.data.warning.number[mujoco.mjtWarning.mjWARN_BADCTRL]) == 1
    assert plant._code == MUJOCO_WARNING + int(mujoco.mjtWarning.mjWARN_BADCTRL)


def test_the_analytic_plant_reports_its_divergence():
    """The plant applies the loop's rules to its own state: a non-finite state, and without
    stops an angle beyond pi, are divergences with their reasons; a sane state is not."""
    plant = AnalyticPlant(stops=False)
    plant.reset(np.array([0.1, 0.2, 0.0, 0.0]))
    assert plant.diverged() is None
    plant.reset(np.array([3.2, 0.2, 0.0, 0.0]))
    assert plant.diverged() == "runaway: an angle exceeded pi"
    plant.reset(np.array([0.1, math.nan, 0.0, 0.0]))
    assert plant.diverged() == "state is not finite"
    stopped = AnalyticPlant()
    stopped.reset(np.array([3.2, 0.2, 0.0, 0.0]))  # put on the stop at reset
    assert stopped.diverged() is None and stopped.contact()[0]
    assert stopped.state()[0] == P.elev_limit


# -- the design model (eqs. (5), (8)) and the plant's construction ---------------------


@pytest.mark.parametrize(
    "change",
    [{}, {"J_eps": 1.2, "J_p": 0.05, "K_f": 0.6, "L_a": 0.7, "L_h": 0.2, "m_h": 1.1, "g": 9.7}],
)
def test_design_model_is_eqs_5_and_8_written_out(change):
    """A, B, C, D of eq. (5) and the augmented matrices of eq. (8) entry by entry, with
    b1 = K_f L_a / J_eps, b2 = K_f L_h / J_p and L_f = m_h g L_a / J_eps (Remark 2)."""
    q = P.replace(**change)
    b1, b2 = q.K_f * q.L_a / q.J_eps, q.K_f * q.L_h / q.J_p
    m = design.design_model(q)
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0.0]])
    B = np.array([[0, 0], [0, 0], [b1, b1], [b2, -b2]])
    D = np.array([[0, 0], [0, 0], [1, 0], [0, 1.0]])
    np.testing.assert_array_equal(m.A, A)
    np.testing.assert_allclose(m.B, B, rtol=1e-15)
    np.testing.assert_array_equal(m.C, np.eye(4))
    np.testing.assert_array_equal(m.D, D)
    Abar = np.zeros((6, 6))
    Abar[:4, :4], Abar[:4, 4:] = A, B
    np.testing.assert_allclose(m.Abar, Abar, rtol=1e-15)
    np.testing.assert_allclose(m.Bbar, np.vstack([B, np.zeros((2, 2))]), rtol=1e-15)
    np.testing.assert_array_equal(m.Cbar, np.hstack([np.eye(4), np.zeros((4, 2))]))
    Dbar = np.zeros((6, 4))
    Dbar[2, 0] = Dbar[3, 1] = Dbar[4, 2] = Dbar[5, 3] = 1.0
    np.testing.assert_array_equal(m.Dbar, Dbar)
    np.testing.assert_array_equal(m.A0, np.hstack([np.eye(4), np.zeros((4, 2))]))
    assert m.lipschitz == pytest.approx(q.m_h * q.g * q.L_a / q.J_eps, rel=1e-15)
    np.testing.assert_allclose(m.Bl, [[b1, b1], [b2, -b2]], rtol=1e-15)


def test_y1_from_lambda_places_the_sliding_motion():
    """Y1 = [-Bl^-1 Lambda, 0] puts the sliding motion at -Lambda for a scalar, a pair and
    a matrix Lambda (1e-12); any other shape is one line naming it.

    The motion is read off the surface itself, not off ``sliding_motion_matrix``: with
    ``N1 = B^+ - Y1 (I - B B^+)`` (eq. (13), written here with ``pinv``) the state
    ``[a; v]`` with ``N1 [a; v] = 0`` has ``v = -Lambda a`` for both unit angle vectors,
    so the matrix is ``-Lambda`` itself, not only its eigenvalues (a transposed Y1 has
    the same eigenvalues and fails here).
    """
    B = design.design_model().B
    Bp = np.linalg.pinv(B)
    L = np.array([[2.0, 0.5], [-0.3, 4.0]])
    for lam, target in ((3.0, 3.0 * np.eye(2)), ((2, 4), np.diag([2.0, 4.0])), (L, L)):
        Y1 = design.y1_from_lambda(B, lam)
        np.testing.assert_array_equal(Y1[:, 2:], 0.0)
        N1 = Bp - Y1 @ (np.eye(4) - B @ Bp)
        for a in np.eye(2):
            v = -np.linalg.solve(N1[:, 2:], N1[:, :2] @ a)
            np.testing.assert_allclose(v, -target @ a, rtol=0, atol=1e-12)
        np.testing.assert_allclose(design.sliding_motion_matrix(B, Y1), -target, atol=1e-12)
    with pytest.raises(
        ValueError,
        match=r"^Lambda: expected a scalar, 2 values or a 2x2 "
        r"matrix, found shape \(1, 3\)$",
    ):
        design.y1_from_lambda(B, (1.0, 2.0, 3.0))


def test_a_new_analytic_plant_and_its_refusals():
    """Before any reset the plant is at rest at 0 with no input and no contact; after a
    reset its read-outs have their documented shapes and types. A control period that is
    not a whole, positive number of plant steps is refused, naming both."""
    plant = AnalyticPlant()
    np.testing.assert_array_equal(plant.state(), np.zeros(6))
    np.testing.assert_array_equal(plant.applied(), np.zeros(2))
    assert plant.contact().dtype == np.bool_ and plant.contact().tolist() == [False, False]
    assert plant.travel is NOMINAL_TRAVEL
    plant.step(0.0, np.array([1.0, 1.0]))  # a period from rest at 0, as from reset(zeros)
    fresh = AnalyticPlant()
    fresh.reset(np.zeros(4))
    fresh.step(0.0, np.array([1.0, 1.0]))
    np.testing.assert_array_equal(plant.state(), fresh.state())
    # a float32 (or integer) input is held as float64: the same period bit for bit
    for given in (np.array([1.1, -0.7], dtype=np.float32), [3, 1]):
        pair = (AnalyticPlant(), AnalyticPlant())
        for one, v in zip(pair, (given, np.asarray(given, dtype=np.float64)), strict=True):
            one.reset(np.array([0.1, 0.2, 0.3, -0.4]))
            one.step(0.0, v)
        np.testing.assert_array_equal(pair[0].state(), pair[1].state())
        np.testing.assert_array_equal(pair[0].applied(), pair[1].applied())
    fresh.reset(np.array([0.1, 0.2, 0.0, 0.0]))
    assert fresh.applied().shape == (2,) and fresh.contact().dtype == np.bool_
    for dt_control, dt in (
        (1e-3, 0.0),
        (1e-3, 3e-4),
        (1e-3, 2e-3),
        (1e-3, -1e-3),
        (1e-3, math.nan),
    ):
        with pytest.raises(
            ValueError,
            match=re.escape(
                f"control period {dt_control} s must be a whole number of plant steps of {dt} s"
            ),
        ):
            AnalyticPlant(dt_control=dt_control, dt=dt)
    assert AnalyticPlant(dt_control=1e-3, dt=1e-3 / 3).substeps == 3


def test_discretize_takes_any_real_matrix():
    """The ZOH of an integer matrix is that of the same float matrix (a closed form for the
    scalar case: exp(a T) and (exp(a T) - 1) / a)."""
    from heli_mj_controllers.nuio import discretize

    Phi, Gam = discretize(np.array([[-2]]), 0.1)
    assert Phi[0, 0] == pytest.approx(math.exp(-0.2), rel=1e-14)
    assert Gam[0, 0] == pytest.approx((1 - math.exp(-0.2)) / 2.0, rel=1e-12)
