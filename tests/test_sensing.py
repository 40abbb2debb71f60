"""The sensor chain and the command path, stage by stage, against independent truths:
the quantisation step, the differentiator's transfer function at three frequencies, a
delay of k periods, each sensor fault's formula, and the command path's bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_mj.actuation.command import CommandPath, command
from heli_mj.loop.simulate import simulate
from heli_mj.plants.analytic import AnalyticPlant
from heli_mj.sensing.chain import SensorChain, differentiator_coefficients, quantise
from heli_mj.sensing.faults import BIAS, DRIFT, DROPOUT, NOISE_BURST, SCALE, STUCK
from heli_mj_controllers.faults import Scenario

TS = 1e-3
QUIET = dict(noise_std=0.0, filter_hz=0.0)  # the stage under test alone


@pytest.mark.parametrize("counts", [4096, 8192, 1000])
def test_quantisation_step_is_two_pi_over_counts(counts):
    q = 2 * math.pi / counts
    theta = np.linspace(-1.0, 1.0, 20001)
    read = np.array([quantise(float(t), float(counts)) for t in theta])
    levels = np.unique(np.round(read / q, 9))
    assert np.allclose(levels, np.round(levels))  # every reading is a whole number of steps
    steps = np.diff(np.unique(read))
    np.testing.assert_allclose(steps, q, rtol=0, atol=1e-12)
    assert np.all(read <= theta + 1e-15) and np.all(theta - read < q)  # floor: never above
    assert quantise(0.3, 0.0) == 0.3  # 0 counts: the exact angle


def test_the_chain_quantises_the_angles_it_is_asked_to():
    chain = SensorChain(encoder_counts=(4096, 4096, 8192), **QUIET)
    x = np.zeros((3, 6))
    x[:, 0], x[:, 1], x[:, 4] = 0.1234, -0.2, 1.7
    y = chain.measure(x, TS)
    for col, counts in ((0, 4096), (1, 4096), (4, 8192)):
        q = 2 * math.pi / counts
        assert y[0, col] == pytest.approx(math.floor(x[0, col] / q) * q, abs=1e-15)


@pytest.mark.parametrize("freq_hz", [0.5, 5.0, 40.0])
def test_rate_estimator_matches_its_transfer_function(freq_hz):
    """Drive the estimator with a sine; its steady state equals H(e^{jwT}) of the Tustin
    differentiator wc s / (s + wc), with s = (2/T)(1 - z^-1)/(1 + z^-1), computed here."""
    fc = 20.0
    chain = SensorChain(rate_source="estimated", rate_filter_hz=fc, **QUIET)
    w = 2 * math.pi * freq_hz
    n = int(round(6.0 / TS))
    t = np.arange(n) * TS
    x = np.zeros((n, 6))
    x[:, 0] = 0.01 * np.sin(w * t)
    y = chain.measure(x, TS)
    z = np.exp(1j * w * TS)
    s = (2 / TS) * (1 - 1 / z) / (1 + 1 / z)
    wc = 2 * math.pi * fc
    H = wc * s / (s + wc)
    expected = 0.01 * np.abs(H) * np.sin(w * t + np.angle(H))
    tail = t > 3.0  # past the transient
    np.testing.assert_allclose(
        y[tail, 2], expected[tail], rtol=0, atol=1e-6 * 0.01 * abs(H) + 1e-12
    )
    b0, a1 = differentiator_coefficients(TS, fc)  # the same filter, from its coefficients
    assert b0 == pytest.approx(wc * (2 / TS) / (2 / TS + wc))
    assert a1 == pytest.approx((wc - 2 / TS) / (2 / TS + wc))


@pytest.mark.parametrize("k", [1, 3, 17])
def test_a_delay_of_k_periods_shifts_the_signal_by_exactly_k_samples(k):
    rng = np.random.default_rng(k)
    x = rng.normal(size=(200, 6))
    direct = SensorChain(**QUIET).measure(x, TS)
    delayed = SensorChain(delay_periods=k, **QUIET).measure(x, TS)
    np.testing.assert_array_equal(delayed[k:], direct[:-k])
    np.testing.assert_array_equal(delayed[:k], np.repeat(direct[:1], k, axis=0))


def _fault_rows(*rows):
    return np.array([list(r) + [0.0] * (8 - len(r)) for r in rows], dtype=float)


def test_each_sensor_fault_is_its_formula():
    n = 1000
    t = np.arange(n) * TS
    x = np.zeros((n, 6))
    x[:, 0] = 0.2 * np.sin(3 * t)  # elevation
    x[:, 1] = 0.1 + 0.05 * t  # pitch
    x[:, 2] = 0.6 * np.cos(3 * t)  # elevation rate
    x[:, 3] = np.full(n, 0.05)  # pitch rate
    x[:, 4] = 0.3 * t  # travel
    table = _fault_rows(
        (0, BIAS, 0.2, 0.6, 0.05),  # elevation + 0.05 on [0.2, 0.6)
        (1, DRIFT, 0.1, np.inf, 0.01, 0.5, -0.2),  # pitch + 0.01 + 0.5 tau - 0.2 tau^2
        (2, SCALE, 0.3, 0.5, 0.8),  # elevation rate x 0.8
        (4, STUCK, 0.4, 0.7),  # travel frozen at its onset reading
        (3, DROPOUT, 0.5, 0.9, 1.0),  # pitch rate reads 0
        (5, NOISE_BURST, 0.0, np.inf, 0.5),  # travel rate + 0.5 N(0, 1)
    )
    y = SensorChain(**QUIET).measure(x, TS, seed=4, fault_table=table)
    burst = np.random.default_rng([4, 0x62757273]).standard_normal((n, 6))
    on = lambda a, b: (t >= a) & (t < b)  # noqa: E731
    exp = x.copy()
    exp[on(0.2, 0.6), 0] += 0.05
    tau = t - 0.1
    exp[t >= 0.1, 1] += (0.01 + 0.5 * tau - 0.2 * tau**2)[t >= 0.1]
    exp[on(0.3, 0.5), 2] *= 0.8
    k_on = int(round(0.4 / TS))
    exp[on(0.4, 0.7), 4] = x[k_on, 4]
    exp[on(0.5, 0.9), 3] = 0.0
    exp[:, 5] += 0.5 * burst[:, 5]
    np.testing.assert_allclose(y, exp, rtol=0, atol=1e-12)


def test_dropout_holds_the_last_good_reading():
    n = 100
    x = np.zeros((n, 6))
    x[:, 0] = np.arange(n) * 0.01
    y = SensorChain(**QUIET).measure(x, TS, fault_table=_fault_rows((0, DROPOUT, 0.03, 0.06, 0.0)))
    np.testing.assert_allclose(y[30:60, 0], x[29, 0])  # held at the reading before onset
    np.testing.assert_allclose(y[60:, 0], x[60:, 0])


def test_an_estimated_rate_differentiates_the_faulty_angle():
    """A stuck encoder stops the angle; the rate estimated from it decays to zero."""
    n = 3000
    t = np.arange(n) * TS
    x = np.zeros((n, 6))
    x[:, 0] = 0.5 * t
    x[:, 2] = 0.5
    y = SensorChain(rate_source="estimated", **QUIET).measure(
        x, TS, fault_table=_fault_rows((0, STUCK, 1.0, np.inf))
    )
    assert y[999, 2] == pytest.approx(0.5, rel=1e-3)  # tracks the ramp's slope
    assert abs(y[-1, 2]) < 1e-6  # after the encoder stuck: no motion seen


def test_the_command_path_limits_slews_and_delays():
    path = CommandPath(limit_V=5.0, slew_V_per_s=1000.0, delay_periods=2)
    c = path.constants(TS)
    st = np.zeros(path.state_size())
    out = np.zeros(2)
    seq = [np.array([9.0, -9.0]), np.array([0.3, 0.2]), np.array([-7.0, 4.0])] + [
        np.array([0.0, 0.0])
    ] * 6
    got = []
    for k, u in enumerate(seq):
        command(k, u, c, st, out)
        got.append(out.copy())
    got = np.array(got)
    # written out: delay 2 (0 V first), then clip at 5 V, then at most 1 V per period
    delayed = np.vstack([np.zeros((2, 2)), np.array(seq[:-2])])
    clipped = np.clip(delayed, -5, 5)
    expect, last = [], np.zeros(2)
    for w in clipped:
        last = last + np.clip(w - last, -1.0, 1.0)
        expect.append(last)
    np.testing.assert_allclose(got, np.array(expect), rtol=0, atol=1e-12)


def test_the_command_limit_bounds_u0_in_the_record():
    plant = AnalyticPlant()
    ctrl_out = np.array([30.0, -30.0])

    class Loud:
        Ts = TS

        def reset(self):
            pass

        def step(self, t, y, r):
            return ctrl_out

    tr = simulate(
        plant, Loud(), Scenario("none"), np.zeros(4), 0.05, command_path=CommandPath(limit_V=10.0)
    )
    assert np.all(tr.u_ctrl == ctrl_out) and np.all(np.abs(tr.u0) <= 10.0)
    np.testing.assert_array_equal(tr.u0, np.clip(tr.u_ctrl, -10, 10))
