"""Linearised closed-loop analysis against independent computations.

The discrete closed-loop matrix is checked against (a) the continuous
block-triangular eigenvalues, (b) an open-loop case with known eigenvalues,
(c) the real sampled controller classes (NUIO + SMC + sensor filter) on a linear
plant, and the noise gain against a long simulation of the same linear system.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.signal import dlsim

from heli_mj.sensing.chain import filter_coefficient, lowpass
from heli_mj_controllers import analysis as An
from heli_mj_controllers import synthesis as S
from heli_mj_controllers.designs import make_controller
from heli_mj_controllers.gains import Gains, paper_gains
from heli_mj_controllers.model import design_model, sliding_matrix, y1_from_lambda
from heli_mj_controllers.params import NOMINAL

MODEL = design_model()
TS = 1e-3


@pytest.fixture(scope="module")
def corrected():
    return S.corrected_gains()


def matched_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a_i - b_pi(i)| for the best one-to-one matching pi."""
    cost = np.abs(a[:, None] - b[None, :])
    rows, cols = linear_sum_assignment(cost)
    return cost[rows, cols], a[rows], b[cols]


def test_corrected_design_is_stable_with_the_filter_and_quiet(corrected):
    Acl = An.closed_loop_matrix(corrected, with_filter=True)
    assert Acl.shape == (14, 14)
    rho = An.spectral_radius(Acl)
    # margin: the slowest mode decays faster than 1 1/s (rho < exp(-1 * Ts))
    assert rho < math.exp(-1.0 * TS)
    assert An.continuous_eigs(Acl).real.max() < -1.0
    noise = An.noise_gain(corrected)
    assert noise.shape == (2,)
    assert np.all(noise > 1e-4) and np.all(noise < 0.1)


def test_discrete_eigenvalues_approach_the_continuous_ones_without_filter(corrected):
    """Without filter, log(z)/Ts -> the eigenvalues of the continuous loop, at first order in Ts.

    The sampled loop differs from the continuous one by O(Ts) (inputs held over a
    period); the near-double observer pair (-24.1 +- 0.1j) is the most sensitive.
    Relative error below 2 Ts max|lam| at 1 ms, and about tenfold smaller per decade of Ts.
    """
    lam_c = An.continuous_closed_loop_eigs(corrected)
    worst = []
    for Ts in (1e-3, 1e-4, 1e-5):
        lam_d = An.continuous_eigs(An.closed_loop_matrix(corrected, Ts=Ts, with_filter=False), Ts)
        dist, _, b = matched_distance(lam_d, lam_c)
        worst.append(np.max(dist / np.abs(b)))
    assert worst[0] < 2 * 1e-3 * np.abs(lam_c).max()
    assert worst[1] < 0.2 * worst[0] and worst[2] < 0.2 * worst[1]


def test_open_loop_case_has_the_known_eigenvalues():
    """Kx = 0, H = L1 = 0 and no switching: the plant block is open loop.

    Then u0 = -fhat only depends on the observer state, the plant eigenvalues are
    those of expm(A_lin Ts): exp(+-j sqrt(L_f) Ts) and 1 (twice); the filter adds a (x4).
    """
    zero = np.zeros((6, 4))
    g = Gains.from_design(
        np.zeros((2, 4)),
        zero,
        zero,
        sliding_matrix(MODEL.B, np.zeros((2, 4))),
        MODEL,
        varphi=0.0,
        epsilon=0.0,
    )
    eig = np.linalg.eigvals(An.closed_loop_matrix(g))
    w = math.sqrt(NOMINAL.lipschitz)
    a = math.exp(-TS * 2 * math.pi * 7.0)
    for z in (np.exp(1j * w * TS), np.exp(-1j * w * TS), 1.0, a):
        assert np.min(np.abs(eig - z)) < 1e-7
    assert np.sum(np.abs(eig - a) < 1e-6) >= 4
    # eigenvalue 1 has a Jordan chain of length 3 (z_f -> p' -> p): computed to ~eps^(1/3)
    assert An.spectral_radius(An.closed_loop_matrix(g)) == pytest.approx(1.0, abs=1e-5)


def test_closed_loop_matrix_matches_the_sampled_controller(corrected):
    """The real NUIO/SMC classes and the sensor filter on the linear plant follow Acl.

    Tiny amplitudes make sin(x) = x and s/(|s| + theta0) = s/theta0 exact to ~1e-6
    relative; eta_hat is frozen (sigma = 0) as in the analysis.
    """
    g = corrected.with_smc(sigma=0.0)
    Acl = An.closed_loop_matrix(g)
    Alin, B = An.linearised_plant(NOMINAL)
    Ad, Bd = An.zoh(Alin, B, TS)
    a = filter_coefficient(TS, 7.0)
    ctrl = make_controller("integrated", g, NOMINAL, TS)
    ctrl.reset()
    x = 1e-7 * np.array([1.0, -0.6, 0.3, 0.2])
    yf = x.copy()  # y_{-1} = x_0: the sensor's first sample is x_0 (heli_mj.sensing.chain)
    X = np.concatenate([x, yf, np.zeros(6)])
    err = 0.0
    for _ in range(3000):
        yf = np.array([lowpass(yf[i], x[i], a) for i in range(4)])
        u0 = ctrl.step(0.0, yf)
        x = Ad @ x + Bd @ u0
        X = Acl @ X
        err = max(err, np.abs(X[:4] - x).max() / 1e-7)
    assert err < 1e-4


def test_noise_gain_matches_a_long_simulation(corrected):
    Acl, Bn, Cu, Du = An._loop(corrected, NOMINAL, TS, 7.0, True)
    rng = np.random.default_rng(0)
    n = rng.normal(0.0, 1e-3, size=(400_000, 4))
    _, u0, _ = dlsim((Acl, Bn, Cu, Du, TS), n)
    rms = np.sqrt(np.mean(u0[20_000:] ** 2, axis=0))  # skip the start-up transient
    # ~380k samples, correlation time ~0.4 s (~1000 samples): about 5 % sampling error
    np.testing.assert_allclose(rms, An.noise_gain(corrected), rtol=0.1)
    np.testing.assert_allclose(
        An.noise_gain(corrected, noise_std=2e-3), 2.0 * An.noise_gain(corrected), rtol=1e-9
    )


def test_paper_gains_cannot_converge():
    """The printed design: rho slightly above 1, from the sliding-motion eigenvalue 0.2 b1.

    With the filter, the 7700 1/s switching gain is tamed, but the mode that the
    surface Y1 = 0.1 leaves unstable (+0.2 b1 = +0.0725 1/s on s = 0) stays:
    its discrete equivalent is ~+0.07 1/s. Without the filter, Ts * 7700 = 7.7 > 2
    makes the sampled loop violently unstable.
    """
    p = paper_gains()
    Acl = An.closed_loop_matrix(p)
    rho = An.spectral_radius(Acl)
    assert 1.0 < rho < 1.0 + 0.2 * NOMINAL.b1 * TS
    lam_max = An.continuous_eigs(Acl).real.max()
    assert 0.05 < lam_max < 0.2 * NOMINAL.b1
    assert An.spectral_radius(An.closed_loop_matrix(p, with_filter=False)) > 2.0
    assert np.all(np.isinf(An.noise_gain(p)))
    smc = An.smc_conditions(p)
    assert smc["linear_gain"] == pytest.approx(7700.0)
    assert not smc["phi_covers_x0"]  # phi = 0.4 < ||x(0)|| = 0.611
    assert smc["x0_norm"] == pytest.approx(math.hypot(math.radians(30), math.radians(18)))


def _surface_rates(N1: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """[eps', p'] of the state on s = N1 x = 0 with these angles: N1 [a; v] = 0 solved
    for v with numpy (no code of the analysis)."""
    return -np.linalg.solve(N1[:, 2:], N1[:, :2] @ angles)


def test_sliding_motion_eigs_are_the_motion_on_the_shipped_surface(corrected):
    """The eigenvalues that the analysis reports for the shipped corrected design are
    those of the angle dynamics on its surface ``s = N1 x = 0``, built here column by
    column from N1 itself (1e-9). Bl is not symmetric, so a transposed Y1 (``y1_of``)
    moves them; with the design's own Lambda it would not (the old test's blind spot).
    """
    N1 = corrected.N1
    S_true = np.column_stack([_surface_rates(N1, e) for e in np.eye(2)])
    want = np.linalg.eigvals(S_true)
    got = An.sliding_motion_eigs(MODEL.B, An.y1_of(corrected))
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), atol=1e-9)


def test_sliding_motion_follows_minus_lambda_for_a_nonsymmetric_lambda():
    """On the surface of ``N1 = sliding_matrix(B, y1_from_lambda(B, Lambda))`` (eq. (13))
    the angles obey ``a' = -Lambda a``: integrated with solve_ivp from (0.3, -0.2) rad
    over 1 s they end at ``expm(-Lambda t) a0`` (1e-8), which ``expm(-Lambda^T t) a0``
    misses by 3e-2: a transposed Y1, whose eigenvalues are the same, fails here.
    """
    from scipy.integrate import solve_ivp
    from scipy.linalg import expm

    Lam = np.array([[2.0, 1.5], [0.0, 4.0]])
    N1 = sliding_matrix(MODEL.B, y1_from_lambda(MODEL.B, Lam))
    a0 = np.array([0.3, -0.2])
    sol = solve_ivp(lambda t, a: _surface_rates(N1, a), (0.0, 1.0), a0, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sol.y[:, -1], expm(-Lam) @ a0, rtol=0, atol=1e-8)
    assert np.max(np.abs(expm(-Lam.T) @ a0 - expm(-Lam) @ a0)) > 1e-2
    lam = An.sliding_motion_eigs(MODEL.B, y1_from_lambda(MODEL.B, Lam))
    np.testing.assert_allclose(np.sort(lam.real), [-4.0, -2.0], atol=1e-12)


def test_smc_conditions_corrected(corrected):
    c = An.smc_conditions(corrected)
    assert c["phi_covers_x0"] and c["varphi_ok"]
    assert c["omega"] == pytest.approx(np.linalg.norm(corrected.N1 @ MODEL.A - corrected.Kx, 2))
    assert c["linear_gain"] < 2 * math.pi * 7.0  # below the filter bandwidth


def test_design_report_is_json_ready(corrected):
    rep = An.design_report(corrected)
    text = json.dumps(rep)
    assert "spectral_radius_with_filter" in text
    assert rep["spectral_radius_with_filter"] < 1.0
    np.testing.assert_allclose(
        sorted(v[0] for v in rep["sliding_motion_eigs"]), [-4.0, -2.0], atol=1e-9
    )
    assert rep["filter_bandwidth_rad_s"] == pytest.approx(2 * math.pi * 7.0)


def test_filter_time_constant():
    assert An.filter_time_constant(7.0) == pytest.approx(0.022736, rel=1e-4)
