r"""Linear(ised) analysis of an FE/FTC design: what the LMIs do not see.

The LMIs of Theorems 2-4 certify the continuous-time models (20)-(23); the
controller that runs is different in three ways, all taken into account here:

* the smooth sign of (15), :math:`u_n = -\rho\, s/(\|s\| + \theta_0)`, is linear
  feedback of gain :math:`\rho/\theta_0` near ``s = 0``;
* every measured output goes through the first-order filter of Section 6
  (:math:`f_0 = 7` Hz; the printed :math:`1/(2\pi f_0 s + 1)` has a 44 s time
  constant, a typo for :math:`1/(s/(2\pi f_0) + 1)`, see ``docs/paper-notes.md``);
* the controller runs at a fixed period ``Ts`` (1 ms).

Discrete-time model (the same definitions as the simulators), with
:math:`a = e^{-T_s/\tau}`, :math:`\tau = 1/(2\pi f_0)`:

.. math::

    y_k &= a\,y_{k-1} + (1-a)(x_k + n_k),\qquad n_k \sim N(0, \sigma_n^2 I_4) \\
    \hat{\bar x}_k &= z_k + H y_k, \qquad s_k = N_1 \hat x_k \\
    u_{0,k} &= -K_x \hat x_k - \hat f_k - (\rho_0/\theta_0)\, s_k,
        \qquad \rho_0 = \varphi + \epsilon\ (\hat\eta = 0) \\
    z_{k+1} &= \Phi z_k + \Gamma\,(G u_{0,k} + N \bar g_{lin}\hat{\bar x}_k + L y_k),
        \qquad \Phi = e^{M T_s},\ \Gamma = \textstyle\int_0^{T_s} e^{M t}\,dt \\
    x_{k+1} &= A_d x_k + B_d u_{0,k}\quad\text{(ZOH of eq. (1) linearised at } x = 0, u = 0)

where :math:`\bar g_{lin}` and the plant linearisation replace
:math:`g_1(x) = -L_f \sin x_1` by :math:`-L_f x_1` (eqs. (5), (8), (9)).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg

from heli_mj_controllers.gains import Gains
from heli_mj_controllers.model import design_model, sliding_motion_matrix, theta_matrix
from heli_mj_controllers.params import NOMINAL, HeliParams, initial_state

TS = 1e-3  #: control period, s
F0 = 7.0  #: measurement filter cut-off, Hz (Section 6)
NOISE_STD = 1e-3  #: measurement noise standard deviation per output (Section 6)


def filter_time_constant(f0: float = F0) -> float:
    """tau = 1/(2 pi f0) of the measurement filter, s (22.7 ms at 7 Hz)."""
    return 1.0 / (2.0 * math.pi * f0)


def literal_filter_hz(f0: float = F0) -> float:
    """The corner (Hz) of the printed filter ``1/(2 pi f0 s + 1)`` read literally.

    Its time constant is ``2 pi f0`` s (44.0 s at 7 Hz), so its corner is
    ``1/(2 pi * 2 pi f0) = 1/(4 pi^2 f0)`` Hz (3.6 mHz); a sensor chain with this
    ``filter_hz`` runs the literal reading (docs/paper-notes.md).
    """
    return 1.0 / (4.0 * math.pi**2 * f0)


def linearised_plant(params: HeliParams = NOMINAL) -> tuple[np.ndarray, np.ndarray]:
    """(A_lin, B) of eq. (1) at x = 0, u = 0: A plus the gravity stiffness -L_f in row 3."""
    model = design_model(params)
    A = model.A.copy()
    A[2, 0] = -params.gravity_gain
    return A, model.B.copy()


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: (expm(A Ts), int_0^Ts expm(A t) dt B)."""
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * Ts)
    return E[:n, :n], E[:n, n:]


def smc_linear_gain(gains: Gains) -> float:
    """rho0/theta0 = (varphi + epsilon)/theta0, 1/s: the smooth sign near s = 0 (eta_hat = 0)."""
    return (gains.varphi + gains.epsilon) / gains.theta0


def _loop(
    gains: Gains, params: HeliParams, Ts: float, f0: float, with_filter: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Acl, Bn, Cu, Du): X_{k+1} = Acl X_k + Bn n_k, u0_k = Cu X_k + Du n_k.

    State X_k = [x_k, y_{k-1}, z_k] with the filter, [x_k, z_k] without (then y_k = x_k + n_k).
    """
    Alin, B = linearised_plant(params)
    Ad, Bd = zoh(Alin, B, Ts)
    Phi, Gam = zoh(gains.M, np.eye(6), Ts)
    k_smc = smc_linear_gain(gains)
    Ku = np.hstack([gains.Kx + k_smc * gains.N1, np.eye(2)])  # u0 = -Ku xbar_hat
    Gl = np.zeros((6, 6))
    Gl[2, 0] = -params.gravity_gain  # gbar(A0 xbar) linearised
    a = math.exp(-Ts / filter_time_constant(f0)) if with_filter else 0.0
    nf = 4 if with_filter else 0
    n = 4 + nf + 6
    ix, iy, iz = slice(0, 4), slice(4, 4 + nf), slice(4 + nf, n)
    # y_k = Fy X_k + (1 - a) n_k
    Fy = np.zeros((4, n))
    Fy[:, ix] = (1.0 - a) * np.eye(4)
    if with_filter:
        Fy[:, iy] = a * np.eye(4)
    Fn = (1.0 - a) * np.eye(4)
    # xbar_hat_k = z_k + H y_k
    Sz = np.zeros((6, n))
    Sz[:, iz] = np.eye(6)
    Fxh = Sz + gains.H @ Fy
    Fxh_n = gains.H @ Fn
    Cu = -Ku @ Fxh
    Du = -Ku @ Fxh_n
    Acl = np.zeros((n, n))
    Bn = np.zeros((n, 4))
    Acl[ix] = Ad @ np.eye(4, n) + Bd @ Cu
    Bn[ix] = Bd @ Du
    if with_filter:
        Acl[iy] = Fy
        Bn[iy] = Fn
    drive = gains.G @ Cu + gains.N @ Gl @ Fxh + gains.L @ Fy
    drive_n = gains.G @ Du + gains.N @ Gl @ Fxh_n + gains.L @ Fn
    Acl[iz] = Phi @ Sz + Gam @ drive
    Bn[iz] = Gam @ drive_n
    return Acl, Bn, Cu, Du


def closed_loop_matrix(
    gains: Gains,
    params: HeliParams = NOMINAL,
    Ts: float = TS,
    f0: float = F0,
    with_filter: bool = True,
) -> np.ndarray:
    """Discrete closed-loop matrix of plant + (filter) + NUIO + linearised SMC (module docstring).

    Args:
        gains: The design.
        params: Plant parameters.
        Ts: Control period, s.
        f0: Filter cut-off, Hz.
        with_filter: Include the measurement filter (14 states) or not (10 states).
    """
    return _loop(gains, params, Ts, f0, with_filter)[0]


def spectral_radius(Acl: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


def continuous_eigs(Acl: np.ndarray, Ts: float = TS) -> np.ndarray:
    """Equivalent continuous eigenvalues log(z)/Ts, sorted by real part (z = 0 gives -inf)."""
    z = np.linalg.eigvals(Acl).astype(complex)
    with np.errstate(divide="ignore"):
        lam = np.log(z) / Ts
    return lam[np.argsort(lam.real)]


def continuous_closed_loop_eigs(gains: Gains, params: HeliParams = NOMINAL) -> np.ndarray:
    r"""Eigenvalues of the continuous loop without filter, from its block-triangular form.

    With ``f = 0`` the estimation error obeys :math:`\dot e = (M + \Xi \bar g_{lin}) e`
    and the plant :math:`\dot x = (A_{lin} - B(K_x + k N_1))x + B K_u e`, so the
    eigenvalues are those of the two diagonal blocks (``k`` = :func:`smc_linear_gain`).
    """
    Alin, B = linearised_plant(params)
    Gl = np.zeros((6, 6))
    Gl[2, 0] = -params.gravity_gain
    k = smc_linear_gain(gains)
    lam = np.concatenate(
        [
            np.linalg.eigvals(Alin - B @ (gains.Kx + k * gains.N1)),
            np.linalg.eigvals(gains.M + gains.N @ Gl),
        ]
    )
    return lam[np.argsort(lam.real)]


def noise_gain(
    gains: Gains,
    params: HeliParams = NOMINAL,
    Ts: float = TS,
    f0: float = F0,
    noise_std: float = NOISE_STD,
    with_filter: bool = True,
) -> np.ndarray:
    """Steady-state RMS of u0 (per motor, V) driven by the measurement noise alone.

    Solves the discrete Lyapunov equation ``P = Acl P Acl^T + Bn S Bn^T`` with
    ``S = noise_std^2 I4``; returns ``sqrt(diag(Cu P Cu^T + Du S Du^T))``, or
    ``inf`` when the loop is unstable.
    """
    Acl, Bn, Cu, Du = _loop(gains, params, Ts, f0, with_filter)
    if spectral_radius(Acl) >= 1.0:
        return np.full(2, np.inf)
    S = noise_std**2 * np.eye(4)
    P = scipy.linalg.solve_discrete_lyapunov(Acl, Bn @ S @ Bn.T)
    var = np.diag(Cu @ P @ Cu.T + Du @ S @ Du.T)
    return np.sqrt(var)


def sliding_motion_eigs(B: np.ndarray, Y1: np.ndarray) -> np.ndarray:
    """Eigenvalues of the angle dynamics on s = 0, d/dt [eps, p] = Bl Y1[:, :2] [eps, p]."""
    lam = np.linalg.eigvals(sliding_motion_matrix(B, Y1))
    return lam[np.argsort(lam.real)]


def y1_of(gains: Gains, params: HeliParams = NOMINAL) -> np.ndarray:
    """Recover Y1 from N1 = [-Y1[:, :2], Bl^-1] (the last two columns of Y1 do not matter)."""
    del params
    return np.hstack([-gains.N1[:, :2], np.zeros((2, 2))])


def smc_conditions(gains: Gains, params: HeliParams = NOMINAL, x0: Any = None) -> dict[str, Any]:
    r"""Checks of Section 4 / Remark 3 for the SMC constants.

    Returns:
        ``omega`` = :math:`\|N_1 A - K_x\|`, ``x0_norm``, ``phi_covers_x0``
        (:math:`\phi \ge \|x(0)\|`), ``omega_phi``, ``varphi_ok``
        (:math:`\varphi > \omega\phi`), and ``linear_gain`` = rho0/theta0 (1/s).
    """
    model = design_model(params)
    x0 = np.asarray(initial_state() if x0 is None else x0, dtype=float)
    omega = float(np.linalg.norm(gains.N1 @ model.A - gains.Kx, 2))
    x0n = float(np.linalg.norm(x0))
    return {
        "omega": omega,
        "x0_norm": x0n,
        "phi": gains.phi,
        "phi_covers_x0": bool(gains.phi >= x0n),
        "omega_phi": omega * gains.phi,
        "varphi": gains.varphi,
        "varphi_ok": bool(gains.varphi > omega * gains.phi),
        "linear_gain": smc_linear_gain(gains),
    }


def design_report(
    gains: Gains, params: HeliParams = NOMINAL, Ts: float = TS, f0: float = F0, x0: Any = None
) -> dict[str, Any]:
    """Everything above for one design, as plain Python numbers (JSON-ready)."""
    model = design_model(params)
    Theta = theta_matrix(model.B, gains.N1)
    Acl_f = closed_loop_matrix(gains, params, Ts, f0, with_filter=True)
    Acl_n = closed_loop_matrix(gains, params, Ts, f0, with_filter=False)

    def cplx(values: np.ndarray) -> list[list[float]]:
        return [[float(v.real), float(v.imag)] for v in values]

    return {
        "sliding_motion_eigs": cplx(sliding_motion_eigs(model.B, y1_of(gains, params))),
        "controller_eigs": cplx(
            np.sort_complex(np.linalg.eigvals(Theta @ model.A - model.B @ gains.Kx))
        ),
        "observer_eigs": cplx(np.sort_complex(np.linalg.eigvals(gains.M))),
        "continuous_closed_loop_eigs": cplx(continuous_closed_loop_eigs(gains, params)),
        "spectral_radius_with_filter": spectral_radius(Acl_f),
        "spectral_radius_without_filter": spectral_radius(Acl_n),
        "slowest_continuous_eig_with_filter": float(np.max(continuous_eigs(Acl_f, Ts).real)),
        "noise_rms_u0_V": [float(v) for v in noise_gain(gains, params, Ts, f0)],
        "filter_bandwidth_rad_s": 2.0 * math.pi * f0,
        "smc": smc_conditions(gains, params, x0),
        "Ts": Ts,
        "f0": f0,
    }
