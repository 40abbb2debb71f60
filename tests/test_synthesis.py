"""LMI synthesis (Theorems 2-4) against independent computations.

Every solved design is checked with numbers the solver never saw: the rebuilt
LMI, the pre-Young inequality (27), H-infinity norms from a frequency sweep,
closed-loop eigenvalues and the DC-gain lower bounds derived in
docs/paper-notes.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_mj_controllers import lmi
from heli_mj_controllers import synthesis as S
from heli_mj_controllers.gains import Gains, observer_matrices, paper_gains
from heli_mj_controllers.model import (
    design_model,
    sliding_matrix,
    theta_matrix,
    y1_from_lambda,
    y1_paper,
)
from heli_mj_controllers.params import NOMINAL

MODEL = design_model()
B1, B2, LF = NOMINAL.b1, NOMINAL.b2, NOMINAL.lipschitz
FREQS = np.concatenate([[0.0], np.logspace(-3, 4, 1500)])


def hinf_sweep(A: np.ndarray, Bw: np.ndarray, Cz: np.ndarray) -> float:
    """max over FREQS of sigma_max(Cz (jw - A)^-1 Bw): a lower bound of the H-infinity norm."""
    n = A.shape[0]
    return max(np.linalg.norm(Cz @ np.linalg.solve(1j * w * np.eye(n) - A, Bw), 2) for w in FREQS)


def composite_system(g: Gains, Cx: np.ndarray, Ce: np.ndarray):
    """The linear part of (23): states [x; e], input dbar = [d; fdot], output Cx x + Ce e."""
    Theta = theta_matrix(MODEL.B, g.N1)
    Xi = np.eye(6) - g.H @ MODEL.Cbar
    A = np.block(
        [
            [Theta @ MODEL.A - MODEL.B @ g.Kx, MODEL.B @ g.K],
            [np.zeros((6, 4)), Xi @ MODEL.Abar - g.L1 @ MODEL.Cbar],
        ]
    )
    Bw = np.vstack([np.hstack([Theta @ MODEL.D, np.zeros((4, 2))]), Xi @ MODEL.Dbar])
    return A, Bw, np.hstack([Cx, Ce])


def assert_nuio_unbiased(g: Gains, seed: int = 0) -> None:
    """Eq. (11) by what it is for, not by the formula that computes it: the NUIO (9)
    ``z' = M z + G u0 + N gbar + L y``, ``xhat = z + H y`` on the augmented plant (8)
    ``xbar' = Abar xbar + Bbar u0 + gbar``, ``y = Cbar xbar`` (d = 0).

    * Started exact (``z = xbar - H y``) it stays exact whatever xbar, u0 and the
      nonlinearity gbar are: the error rate is 0 (the coefficients of z, u0, y and
      gbar in (10) vanish), to 1e-9 of the terms' size, at 5 random points;
    * an error e moves as ``e' = (Abar - H Cbar Abar - L1 Cbar) e``, eq. (12).

    Only the plant matrices and the gains' own M, N, G, L, H, L1 enter: a wrong M, N, G
    or L of ``observer_matrices`` fails here, while comparing ``Gains.from_design`` with
    ``observer_matrices`` could not.
    """
    A, Bb, C = MODEL.Abar, MODEL.Bbar, MODEL.Cbar
    rng = np.random.default_rng(seed)

    def error_rate(xbar, e, u0, gbar):
        xhat = xbar - e
        y = C @ xbar
        z = xhat - g.H @ y
        xbar_dot = A @ xbar + Bb @ u0 + gbar
        z_dot = g.M @ z + g.G @ u0 + g.N @ gbar + g.L @ y
        return xbar_dot - (z_dot + g.H @ (C @ xbar_dot))

    for _ in range(5):
        xbar, u0, gbar, e = (
            rng.normal(size=6),
            rng.normal(size=2),
            rng.normal(size=6),
            rng.normal(size=6),
        )
        scale = max(np.abs(g.M).max(), np.abs(g.L).max(), 1.0) * 10.0
        np.testing.assert_allclose(
            error_rate(xbar, np.zeros(6), u0, gbar), 0.0, rtol=0, atol=1e-9 * scale
        )
        want = (A - g.H @ C @ A - g.L1 @ C) @ e
        np.testing.assert_allclose(
            error_rate(xbar, e, u0, np.zeros(6)), want, rtol=0, atol=1e-9 * scale
        )


def hurwitz(A: np.ndarray) -> bool:
    return bool(np.max(np.linalg.eigvals(A).real) < 0.0)


PAPER_CE = np.hstack([np.eye(4), np.ones((4, 2))])


@pytest.fixture(scope="module")
def thm4_min():
    return S.theorem4(variant="matched", min_gamma=True)


@pytest.fixture(scope="module")
def thm2_min():
    return S.theorem2(min_gamma=True)


# -- structure of Theta (item 1 of docs/paper-notes.md) -----------------------


@pytest.mark.parametrize(
    "Y1",
    [
        y1_paper(),
        y1_from_lambda(MODEL.B, np.diag([2.0, 4.0])),
        np.random.default_rng(1).normal(size=(2, 4)),
    ],
)
def test_theta_kills_g_and_d(Y1):
    N1 = sliding_matrix(MODEL.B, Y1)
    Theta = theta_matrix(MODEL.B, N1)
    Bl = MODEL.Bl
    expected = np.zeros((4, 4))
    expected[:2, :2] = np.eye(2)
    expected[2:, :2] = Bl @ Y1[:, :2]
    np.testing.assert_allclose(Theta, expected, atol=1e-12)
    np.testing.assert_allclose(N1 @ MODEL.B, np.eye(2), atol=1e-12)
    x = np.random.default_rng(2).normal(size=(4, 20))
    g = np.zeros_like(x)
    g[2] = -LF * np.sin(x[0])
    # column 3 of Theta is zero up to the rounding of I - B N1 (~1e-15)
    assert np.max(np.abs(Theta @ g)) <= 1e-13 * np.max(np.abs(g))
    assert np.max(np.abs(Theta @ MODEL.D)) < 1e-13


# -- printed variants: structural infeasibility (item 2) ----------------------


@pytest.mark.parametrize("eps", [1e-3, 0.01, 5.0, 1e3])
def test_printed_x_block_top_left_bound_for_random_Z(eps):
    rng = np.random.default_rng(3)
    bound = S.printed_structural_bound(eps, LF)
    Theta = theta_matrix(MODEL.B, sliding_matrix(MODEL.B, y1_paper()))
    worst = math.inf
    for _ in range(2000):
        X = rng.normal(size=(4, 4)) * 10.0 ** rng.uniform(-4, 2)
        Z = X @ X.T + 1e-9 * np.eye(4)
        M1 = rng.normal(size=(2, 4)) * 10.0 ** rng.uniform(-2, 4)
        blk = S.printed_x_block(Z, M1, MODEL, Theta, eps)[:2, :2]
        worst = min(worst, np.linalg.eigvalsh(blk).min())
    # never below the bound (up to rounding of the largest terms)
    assert worst >= bound * (1.0 - 1e-9)


def test_printed_structural_bound_is_attained():
    """Z = [[a I, w I], [w I, c I]] with w = -1/(eps Lf^2), a -> 0 reaches eps^-1 (1 - Lf^-2)."""
    eps = 5.0
    w = -1.0 / (eps * LF**2)
    a, c = 1e-7, 1e3  # Z > 0 needs a c > w^2 = 1.5e-5; c does not enter the 2x2 block
    Z = np.block([[a * np.eye(2), w * np.eye(2)], [w * np.eye(2), c * np.eye(2)]])
    assert np.linalg.eigvalsh(Z).min() > 0.0
    Theta = theta_matrix(MODEL.B, sliding_matrix(MODEL.B, y1_paper()))
    blk = S.printed_x_block(Z, np.zeros((2, 4)), MODEL, Theta, eps)[:2, :2]
    np.testing.assert_allclose(np.linalg.eigvalsh(blk).min(), (1 - 1 / LF**2) / eps, rtol=1e-9)


def test_printed_theorem4_at_paper_values_is_structurally_infeasible():
    with pytest.raises(S.SynthesisError) as info:
        S.theorem4(variant="printed")
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("Theorem 4 (printed): gamma=1, eps1=50, eps2=5, eps3=0.015")
    assert "infeasible" in msg and "structural" in msg and "L_f = 7.19 > 1" in msg


@pytest.mark.parametrize("eps_s", [0.01, 1.0])
def test_printed_theorem3_is_structurally_infeasible(eps_s):
    with pytest.raises(S.SynthesisError) as info:
        S.theorem3(variant="printed", eps_s=eps_s)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("Theorem 3 (printed)")
    assert f"eps_s={eps_s:g}" in msg and "structural" in msg


def test_printed_theorem4_infeasible_even_with_a_huge_gamma():
    """The structural reason does not depend on gamma: gamma = 1e3 is infeasible too."""
    with pytest.raises(S.SynthesisError, match="structural"):
        S.theorem4(variant="printed", gamma=1e3, Lambda=2.0)


# -- gamma lower bounds (item 3) -----------------------------------------------


def test_gamma_lower_bounds_closed_form():
    assert S.gamma_lower_bound(4) == pytest.approx(math.sqrt(2.0) / B1, rel=1e-12)
    assert S.gamma_lower_bound(2) == pytest.approx(1.0 / (math.sqrt(2.0) * B1), rel=1e-12)
    # a Cx that also sees the velocities through the angle columns' complement
    Cx = np.eye(4)
    Cx[:, :2] = 0.0
    assert S.gamma_lower_bound(4, Cx=Cx) > S.gamma_lower_bound(4)


def test_observer_dc_gain_is_independent_of_the_observer(thm2_min, thm4_min):
    for g in (thm2_min.gains, thm4_min.gains, paper_gains()):
        Xi = np.eye(6) - g.H @ MODEL.Cbar
        Me = Xi @ MODEL.Abar - g.L1 @ MODEL.Cbar
        dc = -np.linalg.solve(Me, Xi @ MODEL.Dbar[:, :2])
        np.testing.assert_allclose(dc, S.observer_dc_gain(MODEL), atol=1e-9)


def test_theorem2_min_gamma_reaches_its_lower_bound(thm2_min):
    bound = S.gamma_lower_bound(2)
    # the solver's gamma^2 is accurate to ~1e-8: allow a relative 1e-5 below the bound
    assert thm2_min.gamma >= bound * (1.0 - 1e-5)
    assert thm2_min.gamma <= bound * (1.0 + 1e-3)  # tight: 1.9499 vs 1.9499
    g = thm2_min.gains
    Xi = np.eye(6) - g.H @ MODEL.Cbar
    Me = Xi @ MODEL.Abar - g.L1 @ MODEL.Cbar
    assert hurwitz(Me)
    sweep = hinf_sweep(Me, Xi @ MODEL.Dbar, np.eye(6))
    assert bound * (1 - 1e-6) <= sweep < thm2_min.gamma * (1 + 1e-6)


def test_theorem2_at_paper_gamma_is_infeasible_with_the_bound_as_reason():
    with pytest.raises(S.SynthesisError, match=r"gamma_s1 = 0.55 <= 1.95"):
        S.theorem2(gamma_s1=0.55)


def test_theorem4_matched_min_gamma(thm4_min):
    r = thm4_min
    bound = S.gamma_lower_bound(4)
    assert r.gamma >= bound
    # the Young/Lipschitz terms (eps1 = 50, eps3 = 0.015) make the LMI conservative:
    # minimal gamma 8.876 (2.28 x the bound); regression value, solver accuracy ~1e-6
    assert r.gamma == pytest.approx(8.8765, rel=1e-3)
    assert r.lmi_max_eig < 0.0
    assert np.linalg.eigvalsh(r.lmi).max() == pytest.approx(r.lmi_max_eig, abs=1e-12)
    g = r.gains
    A, Bw, Cz = composite_system(g, np.eye(4), PAPER_CE)
    assert hurwitz(A)
    sweep = hinf_sweep(A, Bw, Cz)
    assert bound * (1 - 1e-9) <= sweep < r.gamma


def test_theorem4_matched_at_paper_gamma_is_infeasible_with_the_bound_as_reason():
    with pytest.raises(S.SynthesisError) as info:
        S.theorem4(variant="matched", gamma=1.0)
    msg = str(info.value)
    assert msg.startswith("Theorem 4 (matched): gamma=1, eps1=50, eps3=0.015")
    assert "gamma = 1 <= 3.9" in msg and "\n" not in msg


# -- a verified Theorem 4 solution, checked independently ----------------------


@pytest.fixture(scope="module")
def thm4_fixed():
    return S.theorem4(variant="matched", gamma=12.0, eps1=500.0, eps3=1.0, Lambda=(2.0, 4.0))


def test_theorem4_solution_satisfies_the_proof_inequality_27(thm4_fixed):
    r = thm4_fixed
    Theta = theta_matrix(MODEL.B, r.gains.N1)
    P27 = S.theorem4_proof_matrix(
        r.variables, 12.0**2, MODEL, Theta, np.eye(4), PAPER_CE, "matched", 500.0, 5.0
    )
    # (24) < 0 implies (27) < 0 via the Young relation and Schur complements
    assert np.linalg.eigvalsh(P27).max() < 0.0


def test_theorem4_gains_recovered_and_eq11_applied(thm4_fixed):
    r = thm4_fixed
    v, g = r.variables, r.gains
    np.testing.assert_allclose(g.Kx @ v["Z"], v["M1"], atol=1e-8 * np.abs(v["M1"]).max())
    np.testing.assert_allclose(v["Q"] @ g.H[:4], v["M2"], atol=1e-8 * np.abs(v["M2"]).max())
    np.testing.assert_allclose(v["R"] @ g.H[4:], v["M4"], atol=1e-8 * np.abs(v["M4"]).max())
    np.testing.assert_allclose(v["Q"] @ g.L1[:4], v["M3"], atol=1e-8 * np.abs(v["M3"]).max())
    np.testing.assert_allclose(v["R"] @ g.L1[4:], v["M5"], atol=1e-8 * np.abs(v["M5"]).max())
    assert_nuio_unbiased(g)
    Theta = theta_matrix(MODEL.B, g.N1)
    assert hurwitz(Theta @ MODEL.A - MODEL.B @ g.Kx)
    assert hurwitz(g.M)
    np.testing.assert_allclose(g.N1 @ MODEL.B, np.eye(2), atol=1e-12)
    for name in ("Z", "Q", "R"):
        assert np.linalg.eigvalsh(v[name]).min() > 0.0


def test_theorem4_lmi_rebuilt_independently(thm4_fixed):
    """Rebuild (24) block by block here and compare with the module's matrix."""
    r = thm4_fixed
    v = r.variables
    Theta = theta_matrix(MODEL.B, r.gains.N1)
    A, B, D, eps1, eps3 = MODEL.A, MODEL.B, MODEL.D, 500.0, 1.0
    Z, Q, R = v["Z"], v["Q"], v["R"]
    P1 = np.zeros((6, 6))
    P1[:4, :4], P1[4:, 4:] = Q, R
    Xi = np.eye(6) - r.gains.H @ MODEL.Cbar
    n = 32
    off = np.cumsum([0, 4, 6, 4, 4, 4, 4, 6])  # x, e, dbar, zc, young1, young2, lipschitz
    T = np.zeros((n, n))

    def put(i, j, blk):
        T[off[i] : off[i] + blk.shape[0], off[j] : off[j] + blk.shape[1]] = blk
        if i != j:
            T[off[j] : off[j] + blk.shape[1], off[i] : off[i] + blk.shape[0]] = blk.T

    put(0, 0, (Theta @ A @ Z - B @ v["M1"]) + (Theta @ A @ Z - B @ v["M1"]).T)
    put(0, 1, np.hstack([np.zeros((4, 4)), B]))
    Mo = Xi @ MODEL.Abar - r.gains.L1 @ MODEL.Cbar
    put(1, 1, P1 @ Mo + Mo.T @ P1 + eps1 * LF**2 * MODEL.A0.T @ MODEL.A0)
    put(1, 2, P1 @ Xi @ MODEL.Dbar)
    put(0, 2, np.hstack([Theta @ D, np.zeros((4, 2))]))
    put(2, 2, -(12.0**2) * np.eye(4))
    put(0, 3, Z)  # Z Cx^T, Cx = I4
    put(1, 3, PAPER_CE.T)
    put(3, 3, -np.eye(4))
    put(0, 4, B @ v["M1"])
    put(4, 4, -Z / eps3)
    put(1, 5, np.vstack([np.eye(4), np.zeros((2, 4))]))
    put(5, 5, -eps3 * Z)
    put(1, 6, P1 @ Xi)
    put(6, 6, -eps1 * np.eye(6))
    lmi = (r.lmi + r.lmi.T) / 2
    np.testing.assert_allclose(lmi, T, atol=1e-7 * np.abs(T).max())


def test_provenance_fields(thm4_fixed):
    prov = thm4_fixed.gains.provenance
    for key in (
        "theorem",
        "variant",
        "parameters",
        "solver",
        "status",
        "lmi_max_eig",
        "solve_time_s",
        "gamma",
    ):
        assert key in prov
    assert prov["theorem"] == 4 and prov["variant"] == "matched" and prov["solver"] == "CLARABEL"
    assert prov["status"] == "optimal"
    assert prov["lmi_max_eig"] == thm4_fixed.lmi_max_eig < 0.0
    assert prov["gamma"] == pytest.approx(12.0)
    params = prov["parameters"]
    for key in ("gamma", "eps1", "eps2", "eps3", "Cx", "Ce", "Y1", "Lambda"):
        assert key in params
    np.testing.assert_allclose(params["Y1"], y1_from_lambda(MODEL.B, (2.0, 4.0)))
    # the provenance survives the JSON round trip
    again = Gains.from_dict(thm4_fixed.gains.to_dict())
    assert again.provenance["parameters"]["eps1"] == 500.0


# -- Theorems 2 + 3 -------------------------------------------------------------


def test_theorem3_matched_at_paper_values():
    r = S.theorem3(variant="matched")
    g = r.gains
    Theta = theta_matrix(MODEL.B, g.N1)
    Acl = Theta @ MODEL.A - MODEL.B @ g.Kx
    assert hurwitz(Acl)
    assert r.lmi_max_eig < 0.0
    # the (1,2) block is D (see docs): the LMI bounds the D d -> x gain by gamma_s2
    assert hinf_sweep(Acl, MODEL.D, np.eye(4)) < 0.7


def test_separated_design_combines_theorems_2_and_3():
    g, obs, ctl = S.separated_design(gamma_s1=2.5, gamma_s2=0.7, Lambda=1.0)
    np.testing.assert_array_equal(g.Kx, ctl.gains.Kx)
    np.testing.assert_array_equal(g.H, obs.gains.H)
    np.testing.assert_array_equal(g.L1, obs.gains.L1)
    np.testing.assert_allclose(g.N1, sliding_matrix(MODEL.B, y1_from_lambda(MODEL.B, 1.0)))
    assert g.provenance["theorem"] == "2+3"
    assert g.provenance["observer"]["theorem"] == 2 and g.provenance["controller"]["theorem"] == 3
    assert hurwitz(g.M)


def test_synthesize_entry_point():
    g = S.synthesize("integrated", "matched", min_gamma=True, eps1=500.0, eps3=1.0)
    assert g.provenance["theorem"] == 4 and g.provenance["gamma"] >= S.gamma_lower_bound(4)
    gs = S.synthesize("separated", "matched", gamma=3.0)
    assert gs.provenance["gamma"] == {"gamma_s1": 3.0, "gamma_s2": 3.0}
    with pytest.raises(S.SynthesisError, match="structural"):
        S.synthesize("integrated", "printed")
    with pytest.raises(ValueError, match="design"):
        S.synthesize("both", "matched")
    with pytest.raises(ValueError, match="variant"):
        S.synthesize("integrated", "typo")


def test_verification_rejects_a_non_negative_lmi():
    with pytest.raises(S.SynthesisError, match=r"re-verified largest eigenvalue \+1\.0e\+00 >= 0"):
        lmi.verify("4", "matched", {"gamma": 1.0}, np.diag([-1.0, 1.0]), {}, {})
    with pytest.raises(S.SynthesisError, match="Z smallest eigenvalue"):
        lmi.verify("4", "matched", {}, -np.eye(2), {"Z": np.diag([1.0, -1e-3])}, {})


# -- the printed gains (Section 6) -----------------------------------------------


def test_printed_gains_satisfy_eq11_to_their_printed_precision():
    """M, N, G, L printed to 4 decimals vs eq. (11) from the printed H and L1.

    Every printed entry carries a rounding error r <= 0.5e-4 (L1 is rebuilt from
    the printed M, so it carries r too). Propagating through eq. (11):
    N = Xi: |dN| <= r; G = Xi Bbar and M = Xi Abar - L1 Cbar: |d_ij| <= r (1 + sum_k |Abar_kj|);
    L = L1 + M H: |dL_ij| <= r (2 + sum_k |M_ik| + sum_k |H_kj|).
    """
    p = paper_gains()
    om = observer_matrices(p.H, p.L1, MODEL)
    r = 0.5e-4
    np.testing.assert_allclose(p.N, om["N"], rtol=0, atol=r)
    tol_m = r * (1 + np.abs(MODEL.Abar).sum(axis=0))[None, :] * np.ones((6, 1))
    assert np.all(np.abs(p.M - om["M"]) <= tol_m)
    tol_g = tol_m[:, 4:]  # G = Xi Bbar: the last two columns of Xi Abar
    assert np.all(np.abs(p.G - om["G"]) <= tol_g)
    tol_l = r * (2 + np.abs(p.M).sum(axis=1)[:, None] + np.abs(p.H).sum(axis=0)[None, :])
    assert np.all(np.abs(p.L - om["L"]) <= tol_l)
    # the largest discrepancy is of the size rounding predicts (about 1e-3 in L), not larger
    assert 1e-4 < np.abs(p.L - om["L"]).max() < tol_l.max()


def test_printed_sliding_motion_is_not_asymptotically_stable():
    from heli_mj_controllers.analysis import sliding_motion_eigs

    lam = sliding_motion_eigs(MODEL.B, y1_paper())
    np.testing.assert_allclose(np.sort(lam.real), [0.0, 0.2 * B1], atol=1e-12)
    np.testing.assert_allclose(lam.imag, 0.0, atol=1e-12)
    lam = sliding_motion_eigs(MODEL.B, y1_from_lambda(MODEL.B, (2.0, 4.0)))
    np.testing.assert_allclose(np.sort(lam.real), [-4.0, -2.0], atol=1e-12)


def test_printed_n1_is_the_printed_y1_surface():
    np.testing.assert_allclose(paper_gains().N1, sliding_matrix(MODEL.B, y1_paper()), atol=0.5e-4)


# -- the corrected designs -------------------------------------------------------


def test_corrected_integrated_design():
    g = S.corrected_gains()
    prov = g.provenance
    assert prov["theorem"] == 4 and prov["variant"] == "matched"
    assert prov["gamma"] == pytest.approx(1.1 * prov["gamma_min"], rel=1e-12)
    assert prov["gamma_min"] >= S.gamma_lower_bound(4)
    assert prov["lmi_max_eig"] < 0.0
    # The observer is eq. (11)'s (an independent check of M, N, G, L). A fresh solve
    # compared with the cached one ran the same function twice (plumbing); the solve's
    # stability across runs and machines is the shipped-file test below.
    assert_nuio_unbiased(g, seed=1)
    Theta = theta_matrix(MODEL.B, g.N1)
    lam_c = np.linalg.eigvals(Theta @ MODEL.A - MODEL.B @ g.Kx)
    lam_o = np.linalg.eigvals(g.M)
    # the pole regions of CORRECTED_DESIGN hold
    assert lam_c.real.max() < -0.5 and np.abs(lam_c).max() < 10.0
    assert lam_o.real.max() < -20.0 and np.abs(lam_o).max() < 40.0
    # Remark 3
    omega = np.linalg.norm(g.N1 @ MODEL.A - g.Kx, 2)
    assert g.phi >= np.linalg.norm(np.radians([30.0, 18.0, 0.0, 0.0]))
    assert g.varphi > omega * g.phi
    assert (g.varphi + g.epsilon) / g.theta0 == pytest.approx(20.0)
    A, Bw, Cz = composite_system(g, np.eye(4), PAPER_CE)
    assert hinf_sweep(A, Bw, Cz) < prov["gamma"]


def test_corrected_separated_design():
    g = S.corrected_separated_gains()
    prov = g.provenance
    assert prov["theorem"] == "2+3"
    assert prov["gamma"]["gamma_s1"] == pytest.approx(1.1 * prov["gamma_min"]["gamma_s1"])
    assert prov["gamma_min"]["gamma_s1"] >= S.gamma_lower_bound(2) * (1 - 1e-5)
    Theta = theta_matrix(MODEL.B, g.N1)
    assert hurwitz(Theta @ MODEL.A - MODEL.B @ g.Kx)
    assert np.linalg.eigvals(g.M).real.max() < -20.0
    assert g.varphi > np.linalg.norm(g.N1 @ MODEL.A - g.Kx, 2) * g.phi


def test_corrected_gains_are_copies():
    a = S.corrected_gains()
    a.Kx[:] = 0.0
    assert np.abs(S.corrected_gains().Kx).max() > 0.0


@pytest.mark.parametrize("design", ["integrated", "separated"])
def test_the_shipped_corrected_gains_are_what_the_synthesis_gives(design):
    """controllers/data/corrected_*.json (what --gains corrected runs) = a fresh synthesis.

    An interior-point solver's last digits depend on the platform's BLAS; agreement to 1e-6
    of each matrix's scale is far below what moves any metric (tests/test_loop.py).
    """
    from heli_mj_controllers.gains import MATRIX_KEYS, SCALAR_KEYS, corrected_gains

    shipped = corrected_gains(design)
    fresh = S.corrected_gains() if design == "integrated" else S.corrected_separated_gains()
    for key in MATRIX_KEYS:
        a, b = getattr(shipped, key), getattr(fresh, key)
        assert np.abs(a - b).max() <= 1e-6 * max(1.0, np.abs(b).max()), key
    for key in SCALAR_KEYS:
        assert getattr(shipped, key) == pytest.approx(getattr(fresh, key), rel=1e-6), key


# -- the floor gamma_min(eps1) of Theorem 4 (docs/paper-notes.md) ---------------------

# Rows of the 32x32 matched LMI (24): x 0-3, e_x 4-7, e_f 8-9, d 10-11, fdot 12-13,
# z_c 14-17, B M1 column 18-21, [I4; 0] column 22-25, P1 Xi column 26-31.
FLOOR_ROWS = [8, 9, *range(10, 18), *range(26, 32)]


def reduced_floor_matrix(M4, R, gamma2, eps1: float, numeric: bool):
    """The principal submatrix of (24) on e_f, d, fdot, z_c and the P1 Xi column, written
    again from the blocks of (24) (J22's e_f block, J23, J24, J27 and Pi3)."""
    import cvxpy as cp

    B, C, D = MODEL.B, MODEL.C, MODEL.D
    Cef = PAPER_CE[:, 4:]
    Z = np.zeros
    blocks = [
        [-(M4 @ C @ B + (M4 @ C @ B).T), -M4 @ C @ D, R, Cef.T, -M4 @ C, R],
        [(-M4 @ C @ D).T, -gamma2 * np.eye(2), Z((2, 2)), Z((2, 4)), Z((2, 4)), Z((2, 2))],
        [R.T, Z((2, 2)), -gamma2 * np.eye(2), Z((2, 4)), Z((2, 4)), Z((2, 2))],
        [Cef, Z((4, 2)), Z((4, 2)), -np.eye(4), Z((4, 4)), Z((4, 2))],
        [(-M4 @ C).T, Z((4, 2)), Z((4, 2)), Z((4, 4)), -eps1 * np.eye(4), Z((4, 2))],
        [R.T, Z((2, 2)), Z((2, 2)), Z((2, 4)), Z((2, 4)), -eps1 * np.eye(2)],
    ]
    return np.block(blocks) if numeric else cp.bmat(blocks)


def test_theorem4_floor_submatrix_is_a_principal_submatrix_of_the_lmi(thm4_min):
    """Physics (of the LMI): the 16x16 matrix the floor is derived from is exactly the
    principal submatrix of (24) at a solution, rebuilt here from the printed blocks; it
    is negative definite there, as a principal submatrix of a negative definite matrix must be."""
    v, g2 = thm4_min.variables, thm4_min.gamma**2
    sub = thm4_min.lmi[np.ix_(FLOOR_ROWS, FLOOR_ROWS)]
    rebuilt = reduced_floor_matrix(v["M4"], v["R"], g2, 50.0, numeric=True)
    assert np.abs(sub - rebuilt).max() < 1e-9 * max(1.0, np.abs(sub).max())
    assert np.linalg.eigvalsh((sub + sub.T) / 2).max() < 0.0


@pytest.mark.parametrize("eps1", [35.0, 50.0, 500.0, 5e4])
def test_theorem4_floor_closed_form_against_the_reduced_sdp(eps1):
    """Physics (of the LMI): the closed form 2/b1 / sqrt(1 - 4/(b1^2 eps1)) equals the
    minimal gamma of the reduced 16x16 LMI solved as its own SDP (M4, R free), to 1e-6."""
    import cvxpy as cp

    closed = (2.0 / B1) / math.sqrt(1.0 - 4.0 / (B1**2 * eps1))
    assert S.theorem4_gamma_floor(eps1) == pytest.approx(closed, rel=1e-12)
    M4 = cp.Variable((2, 4))
    R = cp.Variable((2, 2), symmetric=True)
    g2 = cp.Variable(nonneg=True)
    X = reduced_floor_matrix(M4, R, g2, eps1, numeric=False)
    prob = cp.Problem(cp.Minimize(g2), [(X + X.T) / 2 << -1e-9 * np.eye(16), R >> 1e-9 * np.eye(2)])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL
    assert math.sqrt(g2.value) == pytest.approx(closed, rel=1e-6)


def test_theorem4_floor_has_no_gamma_below_sigma_squared():
    """Physics: for eps1 <= sigma^2 = 4/b1^2 = 30.4 no gamma makes (24) feasible, and the
    solver agrees at eps1 = 25 (the floor's claim, checked on the full LMI)."""
    sigma2 = 4.0 / B1**2
    assert sigma2 == pytest.approx(30.4169, rel=1e-5)
    assert S.theorem4_gamma_floor(sigma2 * 0.999) == math.inf
    assert S.theorem4_gamma_floor(1e12) == pytest.approx(2.0 / B1, rel=1e-9)
    with pytest.raises(S.SynthesisError, match="solver status infeasible") as info:
        S.theorem4(variant="matched", min_gamma=True, eps1=25.0)
    # a certificate of infeasibility, not a solver crash (clarabel 0.11 crashed here with
    # the fixed settings and the message still matched "infeasible" through other words)
    assert info.value.verdict == S.INFEASIBLE


def _failing_solver(monkeypatch, calls: list | None = None):
    """Every CLARABEL attempt ends as cvxpy's SolverError would (what clarabel 0.11 did)."""

    def fail(problem, options):
        if calls is not None:
            calls.append(dict(options))
        return "error: Solver 'CLARABEL' failed."

    monkeypatch.setattr(lmi, "solve_once", fail)


def test_a_solver_crash_is_solver_failed_not_infeasible(monkeypatch):
    """A solver that gives neither a solution nor a certificate is retried with the other
    settings and then reported as "solver failed", never as infeasible."""
    calls: list = []
    _failing_solver(monkeypatch, calls)
    with pytest.raises(S.SynthesisError) as info:
        S.theorem4(variant="matched", min_gamma=True, eps1=50.0)
    assert info.value.verdict == S.SOLVER_FAILED
    msg = str(info.value)
    assert "solver failed" in msg and "infeasible" not in msg
    assert calls == [S.SOLVER_OPTIONS, *S.SOLVER_RETRY_OPTIONS]
    # the verdict survives pickling (study workers send errors across processes)
    import pickle

    assert pickle.loads(pickle.dumps(info.value)).verdict == S.SOLVER_FAILED


def test_a_solver_crash_on_a_structurally_infeasible_lmi_is_still_infeasible(monkeypatch):
    """The structural reason proves infeasibility whatever the solver does."""
    _failing_solver(monkeypatch)
    with pytest.raises(S.SynthesisError, match="structural") as info:
        S.theorem4(variant="printed")
    assert info.value.verdict == S.INFEASIBLE


def test_the_retry_settings_find_the_certificate_the_fixed_settings_miss(monkeypatch):
    """clarabel 0.11 ends on NumericalError at eps1 = 25 with the fixed settings; whatever
    the installed version, some attempt of the sequence must certify infeasibility."""
    import cvxpy as cp

    statuses = []
    orig = lmi.solve_once

    def spy(problem, options):
        statuses.append(orig(problem, options))
        return statuses[-1]

    monkeypatch.setattr(lmi, "solve_once", spy)
    with pytest.raises(S.SynthesisError) as info:
        S.theorem4(variant="matched", min_gamma=True, eps1=25.0)
    assert info.value.verdict == S.INFEASIBLE
    assert statuses[-1] in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)
    assert all(st.startswith("error") for st in statuses[:-1])


@pytest.mark.parametrize("eps1, eps3", [(50.0, 0.015), (500.0, 0.015), (5e4, 0.0015)])
def test_theorem4_min_gamma_hugs_the_floor(eps1, eps3):
    """Physics: the computed minimal gamma of the full matched LMI lies above the floor and
    within 1 % of it at the paper's small eps3 (the gap: 0.7 % at eps1 = 50, 0.05 % at 5e4)."""
    floor = S.theorem4_gamma_floor(eps1)
    r = S.theorem4(variant="matched", min_gamma=True, eps1=eps1, eps3=eps3)
    assert floor < r.gamma < floor * 1.01


# -- every LMI block against its formula, at random variables -----------------------
#
# A solver solution is a poor place to test an LMI's assembly: there the terms that make
# it feasible are tiny (a sign error in one of them moves the matrix by ~1e-6). Here the
# decision variables are random (symmetric positive definite Lyapunov matrices, random
# gains, weights and performance matrices), the matrix is written again from the gains it
# stands for (Kx, H, L1 recovered as the theorems define them, P1 = diag(Q, R),
# Xi = I6 - H Cbar), and every block must match, both from the numpy and from the cvxpy
# assembly (evaluated at the same values). Tolerance: 1e-11 of the matrix's largest entry,
# the round-off of writing the same products in another order.


A0TA0 = np.diag([1.0, 1.0, 1.0, 1.0, 0.0, 0.0])  # A0 = [I4, 0]: A0^T A0 = diag(I4, 0)


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    X = rng.normal(size=(n, n))
    return X @ X.T + 0.5 * np.eye(n)


def _he(X: np.ndarray) -> np.ndarray:
    return X + X.T


def _random_theta(rng: np.random.Generator) -> np.ndarray:
    return theta_matrix(MODEL.B, sliding_matrix(MODEL.B, rng.normal(size=(2, 4))))


def _with_values(values: dict[str, np.ndarray | float]) -> dict:
    """cvxpy variables holding ``values`` (symmetric where the value is)."""
    import cvxpy as cp

    out = {}
    for key, val in values.items():
        if np.ndim(val) == 0:
            out[key] = cp.Variable(nonneg=True)
        else:
            sym = val.shape[0] == val.shape[1] and np.allclose(val, val.T)
            out[key] = cp.Variable(val.shape, symmetric=sym)
        out[key].value = val
    return out


def _assert_blocks(got: np.ndarray, expected: list[list[np.ndarray]], names: list[str]) -> None:
    """Each block of ``got`` (split like ``expected``) equals its formula; the message names it."""
    sizes = [row[0].shape[0] for row in expected]
    T = np.block(expected)
    assert got.shape == T.shape
    tol = 1e-11 * np.abs(T).max()
    off = np.concatenate([[0], np.cumsum(sizes)])
    for i in range(len(sizes)):
        for j in range(len(sizes)):
            blk = got[off[i] : off[i + 1], off[j] : off[j + 1]]
            np.testing.assert_allclose(
                blk, expected[i][j], rtol=0, atol=tol, err_msg=f"block ({names[i]}, {names[j]})"
            )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_theorem2_lmi_blocks_at_random_variables(seed):
    """Theorem 2: [[He(Qs (Xi Abar - L1 Cbar)), Qs Xi Dbar, Cs1^T], [., -g2 I4, 0], [., ., -I6]]
    with H = Qs^-1 Ms1, L1 = Qs^-1 Ms2 (the theorem's change of variables)."""
    rng = np.random.default_rng(seed)
    Qs, Ms1, Ms2 = _spd(rng, 6), rng.normal(size=(6, 4)), rng.normal(size=(6, 4))
    g2, Cs1 = rng.uniform(0.5, 5.0), rng.normal(size=(6, 6))
    H, L1 = np.linalg.solve(Qs, Ms1), np.linalg.solve(Qs, Ms2)
    Xi = np.eye(6) - H @ MODEL.Cbar
    Mo = Xi @ MODEL.Abar - L1 @ MODEL.Cbar
    z = np.zeros
    T = [
        [_he(Qs @ Mo), Qs @ Xi @ MODEL.Dbar, Cs1.T],
        [(Qs @ Xi @ MODEL.Dbar).T, -g2 * np.eye(4), z((4, 6))],
        [Cs1, z((6, 4)), -np.eye(6)],
    ]
    names = ["e", "dbar", "z"]
    _assert_blocks(S.theorem2_lmi(Qs, Ms1, Ms2, g2, MODEL, Cs1, numeric=True), T, names)
    v = _with_values({"Qs": Qs, "Ms1": Ms1, "Ms2": Ms2, "g2": g2})
    expr = S.theorem2_lmi(v["Qs"], v["Ms1"], v["Ms2"], v["g2"], MODEL, Cs1, numeric=False)
    _assert_blocks(expr.value, T, names)


@pytest.mark.parametrize("variant", ["printed", "matched"])
@pytest.mark.parametrize("seed", [0, 1])
def test_theorem3_lmi_blocks_at_random_variables(variant, seed):
    """Theorem 3: Pi11 = He((Theta A - B Kx) Ps) (+ eps_s^-1 Theta Theta^T printed) with
    Kx = Ms3 Ps^-1; the disturbance column D as printed, Ps Cs2^T, and (printed) the
    Lipschitz column Ps with block -(eps_s L_f^2)^-1 I4."""
    rng = np.random.default_rng(10 + seed)
    Ps, Ms3 = _spd(rng, 4), rng.normal(size=(2, 4))
    g2, eps_s, Cs2, Theta = (
        rng.uniform(0.5, 5.0),
        rng.uniform(0.1, 0.7),
        rng.normal(size=(4, 4)),
        _random_theta(rng),
    )
    Kx = Ms3 @ np.linalg.inv(Ps)
    A, B, D = MODEL.A, MODEL.B, MODEL.D
    z = np.zeros
    pi11 = _he((Theta @ A - B @ Kx) @ Ps)
    if variant == "printed":
        pi11 = pi11 + Theta @ Theta.T / eps_s
        T = [
            [pi11, D, Ps @ Cs2.T, Ps],
            [D.T, -g2 * np.eye(2), z((2, 4)), z((2, 4))],
            [Cs2 @ Ps, z((4, 2)), -np.eye(4), z((4, 4))],
            [Ps, z((4, 2)), z((4, 4)), -np.eye(4) / (eps_s * LF**2)],
        ]
        names = ["x", "d", "z", "lipschitz"]
    else:
        T = [
            [pi11, D, Ps @ Cs2.T],
            [D.T, -g2 * np.eye(2), z((2, 4))],
            [Cs2 @ Ps, z((4, 2)), -np.eye(4)],
        ]
        names = ["x", "d", "z"]
    args = (MODEL, Theta, Cs2, variant, eps_s)
    _assert_blocks(S.theorem3_lmi(Ps, Ms3, g2, *args, numeric=True), T, names)
    v = _with_values({"Ps": Ps, "Ms3": Ms3, "g2": g2})
    _assert_blocks(S.theorem3_lmi(v["Ps"], v["Ms3"], v["g2"], *args, numeric=False).value, T, names)


def _theorem4_point(seed: int) -> dict:
    """Random Z, Q, R > 0 and gains Kx, H, L1; the variables M1 .. M5 they stand for."""
    rng = np.random.default_rng(20 + seed)
    Z, Q, R = _spd(rng, 4), _spd(rng, 4), _spd(rng, 2)
    Kx, H, L1 = rng.normal(size=(2, 4)), rng.normal(size=(6, 4)), rng.normal(size=(6, 4))
    v = {
        "Z": Z,
        "Q": Q,
        "R": R,
        "M1": Kx @ Z,
        "M2": Q @ H[:4],
        "M3": Q @ L1[:4],
        "M4": R @ H[4:],
        "M5": R @ L1[4:],
    }
    P1 = np.zeros((6, 6))
    P1[:4, :4], P1[4:, 4:] = Q, R
    return {
        "v": v,
        "Kx": Kx,
        "H": H,
        "L1": L1,
        "P1": P1,
        "g2": rng.uniform(1.0, 50.0),
        "eps1": rng.uniform(0.2, 0.8),
        "eps2": rng.uniform(2.0, 6.0),
        "eps3": rng.uniform(0.1, 0.6),
        "Cx": rng.normal(size=(4, 4)),
        "Ce": rng.normal(size=(4, 6)),
        "Theta": _random_theta(rng),
    }


@pytest.mark.parametrize("variant", ["printed", "matched"])
@pytest.mark.parametrize("seed", [0, 1])
def test_theorem4_lmi_blocks_at_random_variables(variant, seed):
    """(24) written again from the gains: x-block He((Theta A - B Kx) Z) (+ eps2^-1 Theta
    Theta^T printed), coupling [0, B], observer block He(P1 (Xi Abar - L1 Cbar)) +
    eps1 L_f^2 A0^T A0, P1 Xi Dbar, Ce^T, the Young columns B Kx Z (-Z / eps3) and
    [I4; 0] (-eps3 Z), the Lipschitz column P1 Xi (-eps1 I6) and, printed only, Z
    (-(eps2 L_f^2)^-1 I4). Xi_{2,3} (which a sign slip in one of its four terms would
    break) is the off-diagonal block of the observer block."""
    pt = _theorem4_point(seed)
    v, P1, Kx, Theta = pt["v"], pt["P1"], pt["Kx"], pt["Theta"]
    A, B, D, Z = MODEL.A, MODEL.B, MODEL.D, v["Z"]
    eps1, eps2, eps3, g2, Cx, Ce = (pt[k] for k in ("eps1", "eps2", "eps3", "g2", "Cx", "Ce"))
    Xi = np.eye(6) - pt["H"] @ MODEL.Cbar
    Mo = Xi @ MODEL.Abar - pt["L1"] @ MODEL.Cbar
    z = np.zeros
    xx = _he((Theta @ A - B @ Kx) @ Z)
    if variant == "printed":
        xx = xx + Theta @ Theta.T / eps2
    cols = [  # (x column, e column, diagonal block, size)
        (np.hstack([Theta @ D, z((4, 2))]), P1 @ Xi @ MODEL.Dbar, -g2 * np.eye(4)),
        (Z @ Cx.T, Ce.T, -np.eye(4)),
        (B @ Kx @ Z, z((6, 4)), -Z / eps3),
        (z((4, 4)), np.vstack([np.eye(4), z((2, 4))]), -eps3 * Z),
        (z((4, 6)), P1 @ Xi, -eps1 * np.eye(6)),
    ]
    names = ["x", "e", "dbar", "zc", "young B M1", "young [I4; 0]", "lipschitz P1 Xi"]
    if variant == "printed":
        cols.append((Z, z((6, 4)), -np.eye(4) / (eps2 * LF**2)))
        names.append("lipschitz Z")
    ee = _he(P1 @ Mo) + eps1 * LF**2 * A0TA0
    xe = np.hstack([z((4, 4)), B])
    T = [[xx, xe] + [c[0] for c in cols], [xe.T, ee] + [c[1] for c in cols]]
    for i, (cx, ce, d) in enumerate(cols):
        T.append(
            [cx.T, ce.T]
            + [d if i == j else z((d.shape[0], c[2].shape[0])) for j, c in enumerate(cols)]
        )
    args = (MODEL, Theta, Cx, Ce, variant, eps1, eps2, eps3)
    got = S.theorem4_lmi(v, g2, *args, numeric=True)
    assert got.shape == (S.theorem4_lmi_size(variant),) * 2
    _assert_blocks(got, T, names)
    cv = _with_values({**v, "g2": g2})
    _assert_blocks(S.theorem4_lmi(cv, cv["g2"], *args, numeric=False).value, T, names)
    # the observer product of the pole regions is the same P1 (Xi Abar - L1 Cbar)
    np.testing.assert_allclose(
        S.observer_lyapunov_product(v, MODEL, numeric=True),
        P1 @ Mo,
        rtol=0,
        atol=1e-11 * np.abs(P1 @ Mo).max(),
    )
    np.testing.assert_allclose(
        S.observer_lyapunov_product(cv, MODEL, numeric=False).value,
        P1 @ Mo,
        rtol=0,
        atol=1e-11 * np.abs(P1 @ Mo).max(),
    )


@pytest.mark.parametrize("variant", ["printed", "matched"])
@pytest.mark.parametrize("seed", [0, 1])
def test_theorem4_proof_matrix_blocks_at_random_variables(variant, seed):
    """(27): [[J11, B [Kx, I2], [Theta D, 0], Z Cx^T], [., J22, P1 Xi Dbar, Ce^T],
    [., ., -g2 I4, 0], [., ., ., -I4]] with J11 = He((Theta A - B Kx) Z) (+ eps2^-1 Theta
    Theta^T + eps2 L_f^2 Z Z printed) and J22 = He(P1 (Xi Abar - L1 Cbar)) +
    eps1^-1 P1 Xi Xi^T P1 + eps1 L_f^2 A0^T A0, from the gains the variables stand for."""
    pt = _theorem4_point(seed)
    v, P1, Kx, Theta = pt["v"], pt["P1"], pt["Kx"], pt["Theta"]
    A, B, D, Z = MODEL.A, MODEL.B, MODEL.D, v["Z"]
    eps1, eps2, g2, Cx, Ce = (pt[k] for k in ("eps1", "eps2", "g2", "Cx", "Ce"))
    Xi = np.eye(6) - pt["H"] @ MODEL.Cbar
    Mo = Xi @ MODEL.Abar - pt["L1"] @ MODEL.Cbar
    z = np.zeros
    J11 = _he((Theta @ A - B @ Kx) @ Z)
    if variant == "printed":
        J11 = J11 + Theta @ Theta.T / eps2 + eps2 * LF**2 * Z @ Z
    J22 = _he(P1 @ Mo) + P1 @ Xi @ Xi.T @ P1 / eps1 + eps1 * LF**2 * A0TA0
    BK = B @ np.hstack([Kx, np.eye(2)])
    D1 = np.hstack([Theta @ D, z((4, 2))])
    PXD = P1 @ Xi @ MODEL.Dbar
    T = [
        [J11, BK, D1, Z @ Cx.T],
        [BK.T, J22, PXD, Ce.T],
        [D1.T, PXD.T, -g2 * np.eye(4), z((4, 4))],
        [Cx @ Z, Ce, z((4, 4)), -np.eye(4)],
    ]
    got = S.theorem4_proof_matrix(v, g2, MODEL, Theta, Cx, Ce, variant, eps1, eps2)
    _assert_blocks(got, T, ["x", "e", "dbar", "zc"])


# -- the structural facts, at values other than the paper's --------------------------


def test_structural_bound_and_reason_closed_forms():
    """``eps^-1 (1 - L_f^-2)`` by hand (eps = 0.5, L_f = 2: 1.5; eps = 4, L_f = 3: 2/9), and
    the reason it gives exactly as documented: only for the printed Theorems 3 and 4 and
    only when L_f > 1 (at L_f = 1 the bound is 0, which proves nothing)."""
    assert S.printed_structural_bound(0.5, 2.0) == pytest.approx(1.5, rel=1e-15)
    assert S.printed_structural_bound(4.0, 3.0) == pytest.approx(2.0 / 9.0, rel=1e-15)
    expected = (
        "the top-left 2x2 block of the x-block is >= {name}^-1 (1 - 1/L_f^2) I2 = 1.5 I2 "
        "> 0 for every Z > 0 because L_f = 2 > 1 (the Lipschitz bound on Theta g(x) == 0)"
    )
    assert S.structural_infeasibility(3, "printed", 0.5, 2.0) == expected.format(name="eps_s")
    assert S.structural_infeasibility(4, "printed", 0.5, 2.0) == expected.format(name="eps2")
    assert S.structural_infeasibility(4, "printed", 0.5, 1.5) is not None
    for theorem, variant, lf in (
        (3, "matched", 2.0),
        (4, "matched", 7.0),
        (2, "printed", 7.0),
        (3, "printed", 1.0),
        (4, "printed", 0.5),
    ):
        assert S.structural_infeasibility(theorem, variant, 0.5, lf) is None


def test_printed_x_block_at_random_variables():
    """``He(Theta A Z - B M1) + eps^-1 Theta Theta^T + eps L_f^2 Z Z`` at random Z > 0, M1,
    Theta and eps, written here, and equal to the Schur complement of the printed Theorem 3
    matrix's Lipschitz column (``Pi11 + eps L_f^2 Ps Ps`` with Ps = Z, Ms3 = M1); 1e-11."""
    rng = np.random.default_rng(40)
    for _ in range(5):
        Z, M1, Theta, eps = (
            _spd(rng, 4),
            rng.normal(size=(2, 4)),
            _random_theta(rng),
            rng.uniform(0.1, 0.9),
        )
        T = _he(Theta @ MODEL.A @ Z - MODEL.B @ M1) + Theta @ Theta.T / eps + eps * LF**2 * Z @ Z
        got = S.printed_x_block(Z, M1, MODEL, Theta, eps)
        np.testing.assert_allclose(got, T, rtol=0, atol=1e-11 * np.abs(T).max())
        L3 = S.theorem3_lmi(Z, M1, 1.0, MODEL, Theta, np.eye(4), "printed", eps, numeric=True)
        schur = L3[:4, :4] - L3[:4, 10:] @ np.linalg.solve(L3[10:, 10:], L3[10:, :4])
        np.testing.assert_allclose(got, schur, rtol=0, atol=1e-11 * np.abs(T).max())


def test_gamma_lower_bounds_for_other_performance_outputs():
    """For random Cs1 (6x6), Cx (4x4), Ce (4x6) the bounds are the DC-gain singular values,
    computed here from an actual observer's DC gain (the printed H, L1: ``-(Xi Abar -
    L1 Cbar)^-1 Xi Dbar``) and, for Theorem 4, with the projector onto the complement of the
    range of ``Cx[:, :2]`` built from a QR factorisation; 1e-9 relative."""
    g = paper_gains()
    Xi = np.eye(6) - g.H @ MODEL.Cbar
    dc = -np.linalg.solve(Xi @ MODEL.Abar - g.L1 @ MODEL.Cbar, Xi @ MODEL.Dbar[:, :2])
    rng = np.random.default_rng(41)
    for _ in range(4):
        Cs1, Cx, Ce = rng.normal(size=(6, 6)), rng.normal(size=(4, 4)), rng.normal(size=(4, 6))
        smax = np.linalg.svd(Cs1 @ dc, compute_uv=False)[0]
        assert S.gamma_lower_bound(2, Cs1=Cs1) == pytest.approx(smax, rel=1e-9)
        q, _ = np.linalg.qr(Cx[:, :2])
        out = (np.eye(4) - q @ q.T) @ Ce @ dc
        smax = np.linalg.svd(out, compute_uv=False)[0]
        assert S.gamma_lower_bound(4, Cx=Cx, Ce=Ce) == pytest.approx(smax, rel=1e-9)
    # the bound holds for any number of performance outputs, not only the paper's four
    Cx, Ce = rng.normal(size=(3, 4)), rng.normal(size=(3, 6))
    q, _ = np.linalg.qr(Cx[:, :2])
    smax = np.linalg.svd((np.eye(3) - q @ q.T) @ Ce @ dc, compute_uv=False)[0]
    assert S.gamma_lower_bound(4, Cx=Cx, Ce=Ce) == pytest.approx(smax, rel=1e-9)
    # the output matrices are taken in float64 whatever they come as (float32 here): the
    # same bound to round-off as the float64 copies of the same numbers (a float32
    # pseudo-inverse would be off by ~1e-7)
    Cs1, Cx, Ce = (rng.normal(size=shape).astype(np.float32) for shape in ((6, 6), (3, 4), (3, 6)))
    assert S.gamma_lower_bound(2, Cs1=Cs1) == pytest.approx(
        S.gamma_lower_bound(2, Cs1=Cs1.astype(float)), rel=1e-13
    )
    assert S.gamma_lower_bound(4, Cx=Cx, Ce=Ce) == pytest.approx(
        S.gamma_lower_bound(4, Cx=Cx.astype(float), Ce=Ce.astype(float)), rel=1e-13
    )
    with pytest.raises(ValueError, match="gamma_lower_bound: theorem must be 2 or 4, got 3"):
        S.gamma_lower_bound(3)
