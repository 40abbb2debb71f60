r"""Adaptive sliding-mode FTC law of eqs. (13)-(17) with the smooth sign.

.. math::

    s = N_1\hat x,\qquad u_0 = -K\hat{\bar x} - \rho\,\frac{s}{\|s\| + \theta_0},
    \qquad \rho = \hat\eta + \varphi + \epsilon,\qquad \dot{\hat\eta} = \sigma\|s\|,

with :math:`K = [K_x\ K_f]`, :math:`K_f = I_2`, so :math:`K\hat{\bar x} = K_x\hat x + \hat f`
(eq. (15) prints ``K x_hat``; ``K`` is 2x6 and acts on the augmented estimate).
Near :math:`s = 0` the switching term is a linear feedback of gain
:math:`\rho/\theta_0` on ``s``.

``phi`` (the radius of the region of Remark 3) does not enter the law; it only
enters the design condition ``varphi > omega * phi`` checked in
:mod:`heli_mj_controllers.analysis`.

The functions are pure and numba-compatible (:mod:`heli_mj_controllers._jit`): they write
into output arrays and loop explicitly over the flattened 2 x 4 gains, which keeps one
controller sample far cheaper than small-matrix BLAS calls.
"""

from __future__ import annotations

import math

import numpy as np

from heli_mj_controllers._jit import jit


def smooth_sign_pair(s0: float, s1: float, theta0: float) -> tuple[float, float]:
    """:func:`smooth_sign` of ``s = [s0, s1]`` as two numbers (no array: what
    :func:`smc_law` computes each sample)."""
    den = math.sqrt(s0 * s0 + s1 * s1) + theta0
    return s0 / den, s1 / den


smooth_sign_pair = jit(smooth_sign_pair)


def smooth_sign(s: np.ndarray, theta0: float) -> np.ndarray:
    """``s / (||s|| + theta0)``, the differentiable sign of eq. (15)."""
    out = np.empty(2)
    out[0], out[1] = smooth_sign_pair(s[0], s[1], theta0)
    return out


smooth_sign = jit(smooth_sign)


def smc_law(
    xhat: np.ndarray,
    fhat: np.ndarray,
    eta_hat: float,
    Kx: np.ndarray,
    N1: np.ndarray,
    varphi: float,
    epsilon: float,
    theta0: float,
    fault_compensation: bool,
    switching: bool,
    u_out: np.ndarray,
    s_out: np.ndarray,
) -> None:
    """The command ``u0`` and the sliding variable ``s`` at one sample, into the outputs.

    ``xhat`` (4,) is the state estimate (or its error from a reference), ``fhat`` (2,)
    the fault estimate, ``Kx`` and ``N1`` the 2 x 4 gains flattened row-major (8,). ``fault_compensation`` and ``switching`` are both True for the
    FE/FTC designs; the nominal design sets both False and reduces to ``u0 = -Kx xhat``.
    """
    s0 = 0.0
    s1 = 0.0
    for j in range(4):
        s0 += N1[j] * xhat[j]
        s1 += N1[4 + j] * xhat[j]
    for r in range(2):
        acc = 0.0
        for j in range(4):
            acc += Kx[4 * r + j] * xhat[j]
        u_out[r] = -acc
        if fault_compensation:
            u_out[r] -= fhat[r]
    if switching:
        rho = eta_hat + varphi + epsilon
        sign0, sign1 = smooth_sign_pair(s0, s1, theta0)
        u_out[0] -= rho * sign0
        u_out[1] -= rho * sign1
    s_out[0] = s0
    s_out[1] = s1


smc_law = jit(smc_law)


def eta_update(eta_hat: float, s: np.ndarray, sigma: float, Ts: float) -> float:
    """Eq. (17) over one sample: ``eta_hat + sigma ||s|| Ts`` (forward Euler, exact for held s)."""
    return eta_hat + sigma * math.sqrt(s[0] * s[0] + s[1] * s[1]) * Ts


eta_update = jit(eta_update)
