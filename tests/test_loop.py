"""The one loop: compiled and plain runs agree, streaming and stopping work, and the
loop on the analytic plant equals an independent numpy + solve_ivp closed loop.

Two kinds of test live here, and each says which it is:

- *plumbing*: the compiled and the plain loop run the same stage functions, so they
  must agree bit for bit; these tests check the machinery (arguments, offsets,
  blocks, streaming, stopping), not the physics.
- *independent*: the closed loop of the paper written again here from its equations
  with numpy and ``scipy.integrate.solve_ivp``, without any heli-mj function.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from heli_mj.loop.controller import ControllerError
from heli_mj.loop.simulate import simulate
from heli_mj.plants.analytic import AnalyticPlant
from heli_mj.plants.mujoco_rig import MujocoPlant
from heli_mj.plants.rig import Mismatch
from heli_mj.records.trajectory import SIGNALS
from heli_mj_controllers.designs import DESIGNS, make_controller
from heli_mj_controllers.faults import builtin_scenario
from heli_mj_controllers.gains import paper_gains
from heli_mj_controllers.params import NOMINAL, initial_state
from heli_mj_controllers.synthesis import corrected_gains, corrected_separated_gains

X0 = np.array(initial_state())


def _gains(design: str):
    return corrected_gains() if design == "integrated" else corrected_separated_gains()


def _assert_same(a, b) -> None:
    assert a.n == b.n and a.diverged == b.diverged and a.interrupted == b.interrupted
    for name in SIGNALS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.contact, b.contact)
    for group in ("signals", "extra"):
        ga, gb = getattr(a, group), getattr(b, group)
        assert ga.keys() == gb.keys()
        for key in ga:
            np.testing.assert_array_equal(ga[key], gb[key], err_msg=key)
    np.testing.assert_array_equal(a.x_final, b.x_final)
    assert a.meta["diverged_reason"] == b.meta["diverged_reason"]


def _both(make_plant, design, case="case3", duration=2.0, **kw):
    runs = []
    for loop in ("compiled", "plain"):
        runs.append(
            simulate(
                make_plant(),
                make_controller(design, _gains(design)),
                builtin_scenario(case),
                X0,
                duration,
                loop=loop,
                seed=3,
                **kw,
            )
        )
    assert runs[0].meta["loop"] == "compiled" and runs[1].meta["loop"] == "plain"
    return runs


@pytest.mark.parametrize("design", DESIGNS)
@pytest.mark.parametrize("case", ["case1", "case3"])
def test_plumbing_compiled_equals_plain_on_the_analytic_plant(design, case):
    _assert_same(*_both(AnalyticPlant, design, case))


@pytest.mark.parametrize("design", DESIGNS)
def test_plumbing_compiled_equals_plain_on_the_rig(design):
    _assert_same(*_both(MujocoPlant, design, duration=1.5))


@pytest.mark.parametrize(
    "mismatch",
    [
        {"motor_lag_s": 0.02},
        {"elev_friction": 0.05, "pitch_damping": 0.01},
        {"counterweight_offset": 0.02, "rotor_torque_ratio": 0.01},
        {"stop_timeconst": 0.01},
    ],
)
def test_plumbing_compiled_equals_plain_with_mismatch(mismatch):
    a, b = _both(lambda: MujocoPlant(mismatch=Mismatch(**mismatch)), "integrated", duration=1.0)
    _assert_same(a, b)


def test_plumbing_divergence_is_the_same_in_both_loops():
    g = paper_gains()
    g.Kx[:] = -50 * g.Kx  # positive feedback: runs away

    def one(loop):
        return simulate(
            AnalyticPlant(stops=False),
            make_controller("nominal", g),
            builtin_scenario("case1"),
            X0,
            20.0,
            loop=loop,
        )

    a, b = one("compiled"), one("plain")
    assert a.diverged and a.n < 20000
    _assert_same(a, b)


@pytest.mark.parametrize("loop", ["compiled", "plain"])
@pytest.mark.parametrize("plant", [AnalyticPlant, MujocoPlant])
def test_plumbing_blocks_stream_every_row_once_and_stop_keeps_a_prefix(loop, plant):
    full = simulate(
        plant(),
        make_controller("integrated", _gains("integrated")),
        builtin_scenario("case3"),
        X0,
        2.0,
        loop=loop,
    )
    seen: list[tuple[int, int]] = []
    streamed = []

    def on_block(traj, start, stop):
        seen.append((start, stop))
        streamed.append(traj.x[start:stop].copy())

    polls = []
    cut = simulate(
        plant(),
        make_controller("integrated", _gains("integrated")),
        builtin_scenario("case3"),
        X0,
        2.0,
        loop=loop,
        block_size=300,
        on_block=on_block,
        stop_requested=lambda: polls.append(1) or len(polls) >= 4,
    )
    # polled once before the loop and after each block: the fourth poll follows block 3
    # the stop comes after the third block; the compiled loop has the fourth already
    # computed (it runs one block ahead of the log) and keeps it: whole blocks only
    ahead = loop == "compiled"
    assert cut.interrupted and cut.n == (1200 if ahead else 900)
    assert seen == [(0, 300), (300, 600), (600, 900)] + ([(900, 1200)] if ahead else [])
    np.testing.assert_array_equal(np.vstack(streamed), cut.x)
    np.testing.assert_array_equal(cut.x, full.x[: cut.n])
    np.testing.assert_array_equal(cut.u, full.u[: cut.n])
    # the final state is the state after the last kept row, as in the full run
    np.testing.assert_array_equal(cut.x_final, full.x[cut.n])


# -- user controllers ----------------------------------------------------------------


class _Const:
    Ts = 1e-3

    def __init__(self, value):
        self.value = value

    def reset(self):
        pass

    def step(self, t, y, r):
        return self.value


def test_a_python_controller_runs_in_the_plain_loop_with_its_signals():
    class P:
        Ts = 1e-3
        signal_shapes = {"e": (2,), "k": ()}

        def reset(self):
            self.k = 0

        def step(self, t, y, r):
            self.k += 1
            self.e = y[:2] - r[:2]
            return np.array([2.0, 2.0]) - 10.0 * np.array([1, 1]) * self.e[0]

        def signals(self):
            return {"e": self.e, "k": self.k}

    tr = simulate(AnalyticPlant(), P(), builtin_scenario("case1"), X0, 0.5)
    assert tr.meta["loop"] == "plain" and tr.n == 500
    np.testing.assert_array_equal(tr.signals["k"], np.arange(1, 501))
    np.testing.assert_array_equal(tr.signals["e"], tr.y[:, :2])
    np.testing.assert_array_equal(tr.u_ctrl[:, 0], 2.0 - 10.0 * tr.y[:, 0])
    assert np.isnan(tr.fhat).all()  # no fault estimate: metrics say null, not 0


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (np.zeros(3), r"returned shape \(3,\), expected \(2,\)"),
        ("volts", "must return 2 real numbers"),
    ],
)
def test_a_controller_with_a_wrong_output_is_one_line_naming_it(value, match):
    with pytest.raises(ControllerError, match="controller _Const: .*" + match) as err:
        simulate(AnalyticPlant(), _Const(value), builtin_scenario("case1"), X0, 0.1)
    assert "\n" not in str(err.value)


def test_a_controller_that_raises_is_one_line_with_the_time():
    class Bad(_Const):
        name = "bad"

        def step(self, t, y, r):
            if t > 0.05:
                raise ZeroDivisionError("oops")
            return np.zeros(2)

    with pytest.raises(
        ControllerError,
        match=r"controller bad: step\(\) raised at t = 0.0510 s: "
        r"ZeroDivisionError: oops",
    ):
        simulate(AnalyticPlant(), Bad(None), builtin_scenario("case1"), X0, 0.1)


def test_a_non_finite_command_ends_the_run_as_diverged():
    tr = simulate(
        AnalyticPlant(), _Const(np.array([np.nan, 0.0])), builtin_scenario("case1"), X0, 0.1
    )
    assert tr.diverged and tr.n == 1
    assert tr.meta["diverged_reason"] == "controller output is not finite"


def test_a_controller_at_another_rate_is_refused():
    c = _Const(np.zeros(2))
    c.Ts = 2e-3
    with pytest.raises(ControllerError, match="differs from the plant's control period"):
        simulate(AnalyticPlant(), c, builtin_scenario("case1"), X0, 0.1)


def test_loop_compiled_needs_a_kernel():
    with pytest.raises(ValueError, match="needs a controller with kernel"):
        simulate(
            AnalyticPlant(),
            _Const(np.zeros(2)),
            builtin_scenario("case1"),
            X0,
            0.1,
            loop="compiled",
        )


# -- independent ----------------------------------------------------------------


def _reference_closed_loop(gains, scenario, seconds, noise, Ts=1e-3):
    """Eqs. (1), (9), (13)-(17) and the 7 Hz filter from the paper, written again with numpy.

    The plant is integrated by solve_ivp between samples (ZOH input), the observer by the
    exact discretisation of its linear part; no heli-mj function is used.
    """
    P = NOMINAL
    M = gains.M
    n6 = 6
    aug = np.zeros((2 * n6, 2 * n6))
    aug[:n6, :n6] = M * Ts
    aug[:n6, n6:] = np.eye(n6) * Ts
    E = expm(aug)
    Phi, Gam = E[:n6, :n6], E[:n6, n6:]
    gg = P.m_h * P.g * P.L_a / P.J_eps
    a = math.exp(-Ts * 2 * math.pi * 7.0)

    def f(t, x, u):
        e, p, de, dp = x
        w0, w1 = 0.01 * math.sin(10 * t), 0.01 * math.sin(5 * t)
        return [
            de,
            dp,
            (P.K_f * P.L_a * math.cos(p) * (u[0] + u[1]) - P.m_h * P.g * P.L_a * math.sin(e) + w0)
            / P.J_eps,
            (P.K_f * P.L_h * (u[0] - u[1]) + w1) / P.J_p,
        ]

    x = X0.copy()
    z = np.zeros(6)
    eta = 0.0
    yf = None
    xs, us = [], []
    for k in range(int(round(seconds / Ts))):
        t = k * Ts
        m = x + noise[k, :4]
        yf = m if yf is None else a * yf + (1 - a) * m
        xb = z + gains.H @ yf
        s = gains.N1 @ xb[:4]
        rho = eta + gains.varphi + gains.epsilon
        u0 = -gains.Kx @ xb[:4] - xb[4:] - rho * s / (np.linalg.norm(s) + gains.theta0)
        gbar = np.array([0, 0, -gg * math.sin(xb[0]), 0, 0, 0])
        z = Phi @ z + Gam @ (gains.G @ u0 + gains.N @ gbar + gains.L @ yf)
        eta += gains.sigma * np.linalg.norm(s) * Ts
        u = np.clip(scenario.apply(t, u0), -P.u_max, P.u_max)
        xs.append(x.copy())
        us.append(u0)
        x = solve_ivp(f, (t, t + Ts), x, args=(u,), rtol=1e-10, atol=1e-12).y[:, -1]
    return np.array(xs), np.array(us)


def test_independent_the_loop_equals_a_numpy_and_solve_ivp_closed_loop():
    g = corrected_gains()
    case3 = builtin_scenario("case3")
    seconds = 1.0
    tr = simulate(AnalyticPlant(), make_controller("integrated", g), case3, X0, seconds, seed=7)
    from heli_mj.sensing.chain import PAPER

    noise = PAPER.noise(tr.n, 7)
    xs, us = _reference_closed_loop(g, case3, seconds, noise)
    # RK4 at 1 ms against solve_ivp at rtol 1e-10, through a loop of gain ~1e3 over 1 s:
    # the states agree to ~1e-9 rad, the commands to ~1e-6 V.
    np.testing.assert_allclose(tr.x[:, :4], xs, rtol=0, atol=1e-8)
    np.testing.assert_allclose(tr.u_ctrl, us, rtol=0, atol=1e-5)
