"""The analytic plant, sensor, NUIO, SMC and runner against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.oracles import params_vector, xdot
from scipy.integrate import solve_ivp

from heli_mj.loop.simulate import simulate
from heli_mj.plants.analytic import AnalyticPlant, apply_stops
from heli_mj.records.metrics import compute_metrics
from heli_mj.records.trajectory import Trajectory
from heli_mj.sensing.chain import SensorChain, filter_coefficient
from heli_mj_controllers.designs import SIGNAL_SHAPES, make_controller
from heli_mj_controllers.faults import FaultComponent, Scenario, builtin_scenario
from heli_mj_controllers.gains import paper_gains
from heli_mj_controllers.model import design_model, disturbance
from heli_mj_controllers.nuio import NUIO, discretize
from heli_mj_controllers.params import NOMINAL, initial_state
from heli_mj_controllers.smc import smooth_sign

PV = params_vector(NOMINAL)


def run(design="integrated", case="case1", seed=0, duration=2.0, gains=None, **sensor_kw):
    gains = gains or paper_gains()
    plant = AnalyticPlant()
    ctrl = make_controller(design, gains)
    return simulate(
        plant,
        ctrl,
        builtin_scenario(case),
        np.array(initial_state()),
        duration,
        sensor=SensorChain(**sensor_kw),
        seed=seed,
    )


def test_rk4_plant_matches_solve_ivp_on_a_fault_free_closed_loop_run():
    """Replay the recorded applied inputs through solve_ivp (rtol 1e-10) interval by interval."""
    tr = run("nominal", "case1", duration=0.5)
    x = np.array(initial_state())
    for k in range(tr.n - 1):
        u = tr.u[k]
        sol = solve_ivp(
            lambda t, x, u=u: xdot(x, u, disturbance(t), PV),
            (tr.t[k], tr.t[k + 1]),
            x,
            rtol=1e-11,
            atol=1e-12,
        )
        x = sol.y[:, -1]
        # RK4 at h = 1 ms: local error ~ h^5 |x^(5)|; the accumulated error stays far below 1e-8.
        np.testing.assert_allclose(tr.x[k + 1, :4], x, rtol=0, atol=1e-8)


def test_rk4_converges_at_fourth_order():
    x0 = np.array(initial_state())
    u = np.array([1.0, -0.5])

    def final(h):
        plant = AnalyticPlant(dt_control=0.01, dt=h, stops=False)
        plant.reset(x0)
        for k in range(50):
            plant.step(k * 0.01, u)
        return plant.state()[:4]

    ref = solve_ivp(
        lambda t, x: xdot(x, u, disturbance(t), PV), (0, 0.5), x0, rtol=1e-12, atol=1e-13
    ).y[:, -1]
    e1 = np.abs(final(0.01) - ref).max()
    e2 = np.abs(final(0.005) - ref).max()
    assert 12.0 < e1 / e2 < 20.0  # 2^4 = 16


def test_same_seed_same_trajectory_and_other_seed_differs():
    a, b, c = run(seed=3), run(seed=3), run(seed=4)
    for name in ("x", "y", "u0", "fhat", "eta_hat"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.abs(a.y - c.y).max() > 1e-5


def test_sensor_filter_step_response_is_exact():
    Ts, f0 = 1e-3, 7.0
    x = np.ones((100, 4))
    x[0] = 0.0
    ys = SensorChain(noise_std=0.0, filter_hz=f0).measure(x, Ts)[1:, 0]
    tau = 1.0 / (2 * math.pi * f0)
    expected = 1.0 - np.exp(-np.arange(1, 100) * Ts / tau)
    np.testing.assert_allclose(ys, expected, rtol=0, atol=1e-13)
    assert filter_coefficient(Ts, 0.0) == 0.0


def test_sensor_noise_statistics():
    ys = SensorChain(noise_std=0.001, filter_hz=0.0).measure(np.zeros((20000, 4)), 1e-3, seed=1)[
        :, :4
    ]
    # std of a sample std over 80000 draws is 0.001/sqrt(2*80000) = 2.5e-6
    assert abs(ys.std() - 0.001) < 2e-5
    assert abs(ys.mean()) < 2e-5


def test_zoh_discretisation_against_scalar_closed_form():
    Phi, Gam = discretize(np.array([[-2.0]]), 0.1)
    assert Phi[0, 0] == pytest.approx(math.exp(-0.2), rel=1e-14)
    assert Gam[0, 0] == pytest.approx((1 - math.exp(-0.2)) / 2.0, rel=1e-12)


def _observer_errors(Ts: float, seconds: float = 8.0) -> np.ndarray:
    """Linear plant (5) with g = 0, constant fault f, exact measurement y = x (ZOH plant)."""
    g = paper_gains()
    m = design_model()
    f = np.array([1.0, -0.5])
    obs = NUIO(g, gravity_gain=0.0, Ts=Ts)
    obs.reset()
    Phi_p, Gam_p = discretize(m.A, Ts)
    x = np.array([0.3, -0.2, 0.0, 0.0])
    errs = []
    for k in range(int(round(seconds / Ts))):
        t = k * Ts
        # keep the plant bounded: u0 cancels f on average and excites both axes
        u0 = -f + 0.2 * np.array([math.sin(3.0 * t), math.cos(2.0 * t)])
        xb = obs.estimate(x)
        errs.append(np.abs(np.concatenate([x, f]) - xb).max())
        obs.update(x, u0)
        x = Phi_p @ x + Gam_p @ (m.B @ (u0 + f))
    return np.array(errs)


def test_observer_error_decays_on_the_linear_model_with_a_constant_fault():
    """With x at rest (u0 = -f), the error follows e(t) = expm(M t) e(0) exactly (eq. 12, g = 0).

    M, N, G, L are rebuilt from the printed H and L1 by eq. (11): the printed, rounded
    M and L are consistent only to ~1e-3 (tests/test_synthesis.py), which leaves a 1e-6 bias.
    """
    from scipy.linalg import expm

    from heli_mj_controllers.gains import Gains

    m = design_model()
    p = paper_gains()
    g = Gains.from_design(p.Kx, p.H, p.L1, p.N1, m)
    f = np.array([1.0, -0.5])
    x = np.array([0.3, -0.2, 0.0, 0.0])
    obs = NUIO(g, gravity_gain=0.0, Ts=1e-3)
    obs.reset()
    e0 = np.concatenate([x, f]) - obs.estimate(x)
    for k in range(1, 1001):
        obs.update(x, -f)
        if k in (10, 100, 1000):
            e = np.concatenate([x, f]) - obs.estimate(x)
            np.testing.assert_allclose(e, expm(g.M * k * 1e-3) @ e0, rtol=0, atol=1e-10)
    assert np.abs(e).max() < 1e-4 * np.abs(e0).max()


def test_observer_residual_on_a_moving_plant_is_first_order_in_the_sample_time():
    """Holding y over a period leaves an O(Ts) estimation error while the plant moves."""
    e1 = _observer_errors(1e-3)
    e2 = _observer_errors(5e-4)
    assert e1[0] > 0.4  # f_hat(0) = H2 y(0) ~ 0 while f = [1, -0.5]
    r1, r2 = e1[-1000:].max(), e2[-2000:].max()
    assert r1 < 5e-3 * e1[0]
    assert r1 / r2 == pytest.approx(2.0, rel=0.15)


def test_smooth_sign_bound():
    rng = np.random.default_rng(0)
    for _ in range(100):
        s = rng.normal(size=2) * 10 ** rng.uniform(-5, 1)
        th = 10 ** rng.uniform(-4, 0)
        sb = smooth_sign(s, th)
        sign = s / np.linalg.norm(s)
        # ||sign - sign_bar|| = theta0/(||s|| + theta0) <= 1 (Section 4)
        assert np.linalg.norm(sign - sb) == pytest.approx(th / (np.linalg.norm(s) + th), rel=1e-12)


def test_inelastic_stop_projection():
    lim = NOMINAL.elev_limit
    x = np.array([lim + 0.01, 0.0, 2.0, 0.0])
    ce, cp = apply_stops(x, lim, NOMINAL.pitch_limit)
    assert ce and not cp and x[0] == lim and x[2] == 0.0
    x = np.array([lim, 0.0, -1.0, 0.0])  # leaving the stop keeps its velocity
    apply_stops(x, lim, NOMINAL.pitch_limit)
    assert x[2] == -1.0


def test_stop_contact_is_recorded_and_angles_never_pass_the_stops():
    stuck = Scenario("stuck", (FaultComponent.stuck(motor=0, value=12.0, onset=0.0),))
    tr = simulate(
        AnalyticPlant(),
        make_controller("nominal", paper_gains()),
        stuck,
        np.array(initial_state()),
        3.0,
    )
    assert tr.contact[:, 0].any() or tr.contact[:, 1].any()
    assert np.all(np.abs(tr.x[:, 0]) <= NOMINAL.elev_limit + 1e-15)
    assert np.all(np.abs(tr.x[:, 1]) <= NOMINAL.pitch_limit + 1e-15)


def test_runner_records_the_paper_s_case3_fault_and_its_saturation():
    """The recorded fault, applied input and composite fault of a case 3 run against
    Section 6.3 of the paper written out here (not the scenario code the loop uses):
    ``fa1 = 0.1 t + 0.08 t^2`` (t < 10 s), ``fa2 = sin(0.5 t) + 0.5 sin(t)``, so
    ``v = u0 + fa``, ``u = sat(v)`` at 12 V and ``f0 = u - u0`` (eq. (4)), at every row
    to 1e-12 V. The sliding variable is ``N1 xhat`` (eq. (12)).

    Replaces a test whose first asserts restated ``Trajectory.fa`` and ``f0`` and whose
    fault check called the scenario's own ``fa``: a wrong coefficient in the built-in
    case 3 passed it.
    """
    tr = run("integrated", "case3", duration=1.0)
    t = tr.t
    fa = np.column_stack([0.1 * t + 0.08 * t**2, np.sin(0.5 * t) + 0.5 * np.sin(t)])
    np.testing.assert_allclose(tr.v, tr.u0 + fa, rtol=0, atol=1e-12)
    applied = np.clip(tr.u0 + fa, -12.0, 12.0)
    np.testing.assert_allclose(tr.u, applied, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.f0, applied - tr.u0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.s, tr.xhat @ paper_gains().N1.T, atol=1e-12)


def test_divergence_ends_the_run_without_an_exception():
    g = paper_gains()
    g = g.with_smc()  # copy
    g.Kx[:] = -g.Kx * 50  # positive feedback
    plant = AnalyticPlant(stops=False)
    tr = simulate(
        plant,
        make_controller("nominal", g),
        builtin_scenario("case1"),
        np.array(initial_state()),
        20.0,
    )
    assert tr.diverged and tr.n < 20000
    assert "runaway" in tr.meta["diverged_reason"] or "finite" in tr.meta["diverged_reason"]
    m = compute_metrics(
        tr, u_max=12, plant="analytic", case="case1", design="nominal", gains="x", duration=20.0
    )
    assert m["diverged"] and m["rms_elev_last10_deg"] is None and m["settling_time_s"] is None


def test_metrics_on_a_synthetic_trajectory():
    n = 20000
    tr = Trajectory.empty(n, signals=SIGNAL_SHAPES)
    tr.x[:] = 0.0
    tr.x[:, 0] = np.radians(np.where(tr.t < 3.0, 5.0, 0.5))  # settles at t = 3 s
    tr.x[:, 1] = np.radians(2.0 * np.sin(tr.t) * (tr.t < 1.0))
    tr.u[:] = 0.0
    tr.u[:1000, 0] = 12.0  # 5 % saturated
    tr.u0[:] = tr.u - 1.0  # f0 = u - u0 = 1 V
    tr.fhat[:] = 1.0
    tr.fhat[:, 1] = 1.5  # error 0.5 V everywhere
    tr.eta_hat[:] = 0.25
    tr.meta.update(dt_control=1e-3, duration_requested=20.0, wall_s=0.1)
    m = compute_metrics(tr, u_max=12, plant="analytic", case="c", design="d", gains="g")
    assert m["settling_time_s"] == pytest.approx(3.0)
    assert m["rms_elev_last10_deg"] == pytest.approx(0.5)
    assert m["rms_pitch_last10_deg"] == pytest.approx(0.0)
    assert m["max_abs_elev_after5_deg"] == pytest.approx(0.5)
    assert m["sat_fraction"] == pytest.approx(0.05)
    assert m["fe_rms_V"] == pytest.approx(0.5)
    assert m["final_eta_hat"] == 0.25 and m["stop_hit"] is False and m["first_stop_s"] is None


def test_mujoco_metrics_add_travel_force_and_stop_torque():
    from heli_mj.jobs.experiment import RunConfig, run_experiment

    e = run_experiment(
        RunConfig(plant="mujoco", case="case3", design="nominal", gains="paper", duration=8.0)
    )
    m = e.metrics
    tr = e.trajectory
    assert m["travel_final_deg"] == pytest.approx(np.degrees(tr.x_final[4]))
    # thrust is K_f times the clamped command while no motor lag is on
    np.testing.assert_allclose(tr.extra["actuator_force"], NOMINAL.K_f * tr.u, atol=1e-12)
    assert m["max_actuator_force_N"][0] == pytest.approx(NOMINAL.K_f * np.abs(tr.u[:, 0]).max())
    # the nominal design hits the pitch stop in case 3: the stop sensor reads a torque
    assert m["stop_hit"] and m["stop_time_pitch_s"] > 0 and m["max_limit_torque_Nm"][1] > 0


def test_a_gains_file_must_be_consistent_with_eq_11(tmp_path):
    from heli_mj_controllers.gains import Gains, GainsError

    g = paper_gains()  # the printed gains pass: rounded to 4 decimals, consistent to 3.3e-3
    data = g.to_dict()
    data["M"] = (np.ones((6, 6)) * 1e6).tolist()
    with pytest.raises(GainsError, match=r"M does not follow from H and L1 by eq\. \(11\)"):
        Gains.from_dict(data)
    data = g.to_dict()
    data["N1"] = (np.array(data["N1"]) * 2).tolist()
    with pytest.raises(GainsError, match="N1 B differs from I2"):
        Gains.from_dict(data)
    data = g.to_dict()
    data["sigma"] = True
    with pytest.raises(GainsError, match="sigma: must be a number"):
        Gains.from_dict(data)
    data = g.to_dict()
    data["provenance"] = [1, 2]
    with pytest.raises(GainsError, match="provenance: must be a table"):
        Gains.from_dict(data)


def _zoh(M: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order hold of ``z' = M z + w`` over ``Ts``: ``z+ = Phi z + Gam w``, from
    the exponential of the augmented matrix ``[[M, I], [0, 0]] Ts`` (Van Loan)."""
    from scipy.linalg import expm

    aug = np.zeros((12, 12))
    aug[:6, :6], aug[:6, 6:] = M * Ts, np.eye(6) * Ts
    E = expm(aug)
    return E[:6, :6], E[:6, 6:]


def _random_gains(seed: int):
    """Random Kx, H, L1 (and a random sliding surface); M, N, G, L by eq. (11)."""
    from heli_mj_controllers.gains import Gains
    from heli_mj_controllers.model import sliding_matrix

    rng = np.random.default_rng(seed)
    m = design_model()
    N1 = sliding_matrix(m.B, rng.normal(size=(2, 4)))
    return Gains.from_design(
        0.5 * rng.normal(size=(2, 4)),
        0.5 * rng.normal(size=(6, 4)),
        0.5 * rng.normal(size=(6, 4)),
        N1,
        m,
        phi=0.6,
        varphi=0.7,
        epsilon=0.15,
        sigma=0.4,
        theta0=0.05,
    )


@pytest.mark.parametrize(
    "compensation, switching, Ts",
    [
        (True, True, 1e-3),
        (True, True, 2e-3),
        (False, False, 1e-3),
        (True, False, 1e-3),
        (False, True, 1e-3),
    ],
)
def test_controller_sample_is_eqs_9_and_13_to_17_at_random_gains(compensation, switching, Ts):
    """One controller sample (``ftc_tick``, through ``step`` and through ``kernel()``) against
    eqs. (9), (13)-(17) written again here with numpy, at random gains, SMC constants and
    measurements, over 40 samples: ``xbar_hat = z + H y``, ``s = N1 x_hat``,
    ``u0 = -Kx x_hat - f_hat - rho s / (||s|| + theta0)``, ``rho = eta + varphi + epsilon``,
    ``z+ = Phi z + Gam (G u0 + N gbar(x_hat) + L y)`` with the exact ZOH ``Phi``, ``Gam``
    (scipy ``expm`` here), ``eta+ = eta + sigma ||s|| Ts``. The nominal design drops
    ``f_hat`` and the switching term. Agreement to 1e-12 of each signal's scale."""
    from heli_mj_controllers.designs import N_SIGNALS, FTCController

    g = _random_gains(int(Ts * 1e4) + 2 * compensation + switching)
    gg = NOMINAL.gravity_gain
    ctrl = FTCController(g, Ts=Ts, fault_compensation=compensation, switching=switching, eta0=0.3)
    tick, c, st = ctrl.kernel()
    u_k, sig_k = np.zeros(2), np.zeros(N_SIGNALS)
    Phi, Gam = _zoh(g.M, Ts)
    z, eta = np.zeros(6), 0.3
    rng = np.random.default_rng(7)
    for k in range(40):
        t = k * Ts
        y = rng.normal(scale=0.3, size=6)  # y[4:] (travel) is not read by the paper's designs
        xb = z + g.H @ y[:4]
        s = g.N1 @ xb[:4]
        u0 = -g.Kx @ xb[:4]
        if compensation:
            u0 = u0 - xb[4:]
        if switching:
            u0 = u0 - (eta + g.varphi + g.epsilon) * s / (np.linalg.norm(s) + g.theta0)
        gbar = np.array([0.0, 0.0, -gg * math.sin(xb[0]), 0.0, 0.0, 0.0])
        z = Phi @ z + Gam @ (g.G @ u0 + g.N @ gbar + g.L @ y[:4])
        if switching:
            eta = eta + g.sigma * np.linalg.norm(s) * Ts
        u = ctrl.step(t, y)
        tick(t, y, np.zeros(6), c, st, u_k, sig_k)
        for got in (u, u_k):
            np.testing.assert_allclose(got, u0, rtol=0, atol=1e-12 * max(1.0, np.abs(u0).max()))
        sig = ctrl.signals()
        for name, ref in (("xhat", xb[:4]), ("fhat", xb[4:]), ("s", s), ("eta_hat", eta)):
            scale = 1e-12 * max(1.0, np.abs(ref).max())
            np.testing.assert_allclose(sig[name], ref, rtol=0, atol=scale, err_msg=name)
        # the tenth signal is the pitch reference: r[1] = 0 here, no travel loop
        np.testing.assert_allclose(
            sig_k,
            np.concatenate([xb, s, [eta, 0.0]]),
            rtol=0,
            atol=1e-12 * max(1.0, np.abs(xb).max()),
        )
    assert ctrl.eta_hat == pytest.approx(eta, abs=1e-13)
    np.testing.assert_allclose(ctrl.xhat, xb[:4], atol=1e-12)
    np.testing.assert_allclose(ctrl.fhat, xb[4:], atol=1e-12)
    np.testing.assert_allclose(ctrl.s, s, atol=1e-12)
    ctrl.reset()  # z(0) = 0 and eta(0) = eta0 again: the first sample repeats
    y0 = np.random.default_rng(7).normal(scale=0.3, size=6)
    np.testing.assert_array_equal(
        ctrl.step(0.0, y0),
        FTCController(
            g, Ts=Ts, fault_compensation=compensation, switching=switching, eta0=0.3
        ).step(0.0, y0),
    )


@pytest.mark.parametrize("travel", [False, True])
def test_controller_sample_tracks_a_reference_through_the_error_system(travel):
    """Physics: one controller sample with a nonzero reference (docs/tracking.md) against the
    error system written again here, at random gains, measurements and references over 60
    samples: the law of eqs. (13)-(17) acts on ``e = x_hat - [eps_r, p_ref, eps_r', p_ref']``;
    the gravity at ``eps_r`` is fed forward on both motors, ``u_ff = m_h g L_a sin(eps_r) /
    (J_eps 2 b1 cos(p_ref))`` (eq. (1) in equilibrium), when ``eps_r != 0``; the observer is
    driven by the command with the feed-forward. Without the travel loop ``p_ref = r[1]``,
    ``p_ref' = r[3]``. With it, ``p_ref' = 0`` and ``sin p_ref = -J_lam lambda'' /
    (K_f L_a cos(eps) U)`` with ``lambda'' = omega^2 (lambda_r - lambda) + 2 zeta omega
    (lambda_r' - lambda')`` and the thrust ``U = m_h g L_a |sin eps| / (J_eps b1)`` read from
    the measured elevation, limited to +-sin 20 deg, and 0 below 1 V of thrust. The tenth
    signal is ``p_ref``. Agreement to 1e-12 of each signal's scale."""
    from heli_mj_controllers.designs import N_SIGNALS, FTCController, TravelLoop

    g = _random_gains(11 + travel)
    P, Ts = NOMINAL, 1e-3
    gg, b1 = P.gravity_gain, P.b1
    loop = TravelLoop() if travel else None
    ctrl = FTCController(g, Ts=Ts, eta0=0.2, travel_loop=loop)
    tick, c, st = ctrl.kernel()
    u_k, sig_k = np.zeros(2), np.zeros(N_SIGNALS)
    Phi, Gam = _zoh(g.M, Ts)
    z, eta = np.zeros(6), 0.2
    rng = np.random.default_rng(12)
    clipped = below = free = 0
    for k in range(60):
        t = k * Ts
        y = np.concatenate(
            [
                rng.uniform(-0.5, 0.5, 1),
                rng.normal(scale=0.3, size=3),
                rng.normal(scale=1.0 + 3.0 * (k % 3 == 0), size=2),
            ]
        )
        r = rng.normal(scale=0.3, size=6)
        if k % 7 == 1:
            r[0] = 0.0  # no feed-forward
        if k % 7 == 2:
            r[1] = 0.0  # a feed-forward without a pitch reference
        if k % 7 == 3:
            r[0] = 1.0
        xb = z + g.H @ y[:4]
        p_ref, dp_ref = r[1], r[3]
        if travel:
            dp_ref = 0.0
            thrust = gg * abs(math.sin(y[0])) / b1
            if thrust < 1.0:
                p_ref, below = 0.0, below + 1
            else:
                acc = 0.8**2 * (r[4] - y[4]) + 2 * 0.9 * 0.8 * (r[5] - y[5])
                sp = -0.731 * acc / (P.K_f * P.L_a * math.cos(y[0]) * thrust)
                lim = math.sin(math.radians(20.0))
                clipped += abs(sp) > lim
                free += abs(sp) <= lim
                p_ref = math.asin(min(max(sp, -lim), lim))
        e = xb[:4] - np.array([r[0], p_ref, r[2], dp_ref])
        s = g.N1 @ e
        u0 = -g.Kx @ e - xb[4:] - (eta + g.varphi + g.epsilon) * s / (np.linalg.norm(s) + g.theta0)
        if r[0] != 0.0:
            u0 = u0 + gg * math.sin(r[0]) / (2 * b1 * math.cos(p_ref))
        gbar = np.array([0.0, 0.0, -gg * math.sin(xb[0]), 0.0, 0.0, 0.0])
        z = Phi @ z + Gam @ (g.G @ u0 + g.N @ gbar + g.L @ y[:4])
        eta = eta + g.sigma * np.linalg.norm(s) * Ts
        u = ctrl.step(t, y, r)
        tick(t, y, r, c, st, u_k, sig_k)
        for got in (u, u_k):
            np.testing.assert_allclose(got, u0, rtol=0, atol=1e-12 * max(1.0, np.abs(u0).max()))
        want = np.concatenate([xb, s, [eta, p_ref]])
        for got in (ctrl._sig, sig_k):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()))
        assert float(ctrl.signals()["pitch_ref"]) == pytest.approx(p_ref, abs=1e-15)
    if travel:  # every branch of the travel loop was taken
        assert clipped and below and free


def test_nuio_class_is_eq_9_sampled_at_random_gains():
    """``NUIO.estimate`` / ``NUIO.update`` against eq. (9) with the exact ZOH written here
    (scipy ``expm``), at random gains and inputs: ``xbar_hat = z + H y``,
    ``z+ = Phi z + Gam (G u0 + N gbar(xbar_hat) + L y)``; and ``reset`` is z = 0 with a zero
    estimate, so an update straight after it uses gbar(0) = 0. 1e-12."""
    g = _random_gains(3)
    gg, Ts = 2.5, 2e-3
    obs = NUIO(g, gravity_gain=gg, Ts=Ts)
    Phi, Gam = _zoh(g.M, Ts)
    rng = np.random.default_rng(8)
    for reset in (False, True):  # a new observer is a reset one
        if reset:
            obs.reset()
        assert obs.z.shape == obs.xbar_hat.shape == (6,)
        np.testing.assert_array_equal(obs.z, 0.0)
        np.testing.assert_array_equal(obs.xbar_hat, 0.0)
        y, u0 = rng.normal(size=4), rng.normal(size=2)
        obs.update(y, u0)
        z = Gam @ (g.G @ u0 + g.L @ y)
        np.testing.assert_allclose(obs.z, z, rtol=0, atol=1e-12)
        for _ in range(20):
            y, u0 = rng.normal(size=4), rng.normal(size=2)
            xb = obs.estimate(y)
            np.testing.assert_allclose(xb, z + g.H @ y, rtol=0, atol=1e-12)
            gbar = np.array([0.0, 0.0, -gg * math.sin(xb[0]), 0.0, 0.0, 0.0])
            obs.update(y, u0)
            z = Phi @ z + Gam @ (g.G @ u0 + g.N @ gbar + g.L @ y)
            assert obs.z.shape == (6,)
            np.testing.assert_allclose(obs.z, z, rtol=0, atol=1e-12 * max(1, np.abs(z).max()))
    with pytest.raises(ValueError, match="NUIO: sample time must be positive, got 0.0"):
        NUIO(g, gravity_gain=gg, Ts=0.0)
