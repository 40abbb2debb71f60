r"""Bounds that decide a synthesis before any solve (:mod:`heli_mj_controllers.synthesis`).

The structural infeasibility of the printed variants (the Lipschitz bound on
:math:`\Theta g(x) \equiv 0`), the DC gain of the observer and the lower bounds on
:math:`\gamma` that follow from it (no LMI can reach a smaller one), and the one line
that reports a :math:`\gamma` below its bound.
"""

from __future__ import annotations

import math

import numpy as np

from heli_mj_controllers.lmi import he
from heli_mj_controllers.model import (
    DesignModel,
    design_model,
)
from heli_mj_controllers.params import NOMINAL, HeliParams

# ---------------------------------------------------------------------------
# Structural facts (docs/paper-notes.md derives them).
# ---------------------------------------------------------------------------


def printed_structural_bound(eps: float, lipschitz: float) -> float:
    r"""Lower bound on the top-left 2x2 block of the printed x-block, for every Z > 0.

    The x-block of the printed Theorems 3 and 4 after the Schur complement is
    :math:`\mathrm{He}(\Theta A Z - B M_1) + \varepsilon^{-1}\Theta\Theta^\top
    + \varepsilon L_f^2 Z Z`. Its top-left 2x2 principal block is
    :math:`W + W^\top + \varepsilon^{-1} I_2 + \varepsilon L_f^2 (Z_{11}^2 + W^\top W)`
    with :math:`W = Z_{21}`; for a unit vector v and t = |W v|,
    :math:`v^\top(\cdot)v \ge -2t + \varepsilon^{-1} + \varepsilon L_f^2 t^2
    \ge \varepsilon^{-1}(1 - L_f^{-2})`.

    Returns:
        :math:`\varepsilon^{-1}(1 - L_f^{-2})`: positive (so the LMI is infeasible)
        whenever :math:`L_f > 1`.
    """
    return (1.0 - 1.0 / lipschitz**2) / eps


def printed_x_block(
    Z: np.ndarray, M1: np.ndarray, model: DesignModel, Theta: np.ndarray, eps: float
) -> np.ndarray:
    """The x-block of the printed Theorem 3/4 after the Schur complement (numpy)."""
    Lf = model.lipschitz
    return he(Theta @ model.A @ Z - model.B @ M1) + Theta @ Theta.T / eps + eps * Lf**2 * Z @ Z


def structural_infeasibility(
    theorem: int, variant: str, eps: float, lipschitz: float
) -> str | None:
    """The structural reason why the printed Theorem 3 or 4 cannot be feasible, if any.

    Args:
        theorem: 3 or 4 (Theorem 2 has no Lipschitz term on the plant).
        variant: ``"printed"`` or ``"matched"`` (the matched variant has no such reason).
        eps: eps_s (Theorem 3) or eps2 (Theorem 4).
        lipschitz: L_f.

    Returns:
        A one-line reason, or ``None``.
    """
    if variant != "printed" or theorem not in (3, 4) or lipschitz <= 1.0:
        return None
    name = "eps_s" if theorem == 3 else "eps2"
    bound = printed_structural_bound(eps, lipschitz)
    return (
        f"the top-left 2x2 block of the x-block is >= {name}^-1 (1 - 1/L_f^2) I2 = {bound:.3g} I2 > 0 "
        f"for every Z > 0 because L_f = {lipschitz:.3g} > 1 (the Lipschitz bound on Theta g(x) == 0)"
    )


def observer_dc_gain(model: DesignModel) -> np.ndarray:
    r"""DC gain from the lumped disturbance :math:`\tilde d` to the observer error e (6x2).

    For constant :math:`\tilde d` the error (12)/(21) settles at
    ``e = [0; -Bl^{-1} d]`` for ANY H, L1, because ``B = D Bl``: a matched
    disturbance is indistinguishable from an actuator fault.
    """
    return np.vstack([np.zeros((4, 2)), -np.linalg.inv(model.Bl)])


def gamma_lower_bound(
    theorem: int,
    params: HeliParams = NOMINAL,
    *,
    Cs1: np.ndarray | None = None,
    Cx: np.ndarray | None = None,
    Ce: np.ndarray | None = None,
) -> float:
    r"""Lower bound on the H-infinity level of Theorem 2 or 4 from the DC gains.

    Theorem 2: :math:`\gamma_{s1} > \sigma_{\max}(C_{s1}\, e_{dc})` with
    ``e_dc`` from :func:`observer_dc_gain` (``1/(sqrt(2) b1)`` for ``Cs1 = I6``).

    Theorem 4: at DC the plant settles at ``x = [-(Bl Kx1)^{-1} d; 0]`` whatever
    Kx is; only the angle columns of ``Cx`` see it. Projecting out their range,
    :math:`\gamma > \sigma_{\max}((I - P_a) C_e e_{dc})` for every Kx, where
    :math:`P_a` is the orthogonal projector onto the range of ``Cx[:, :2]``
    (``sqrt(2)/b1`` for the paper's ``Cx = I4``, ``Ce = [I4, 1_{4x2}]``).
    """
    model = design_model(params)
    e_dc = observer_dc_gain(model)
    if theorem == 2:
        Cs1 = np.eye(6) if Cs1 is None else np.asarray(Cs1, dtype=float)
        return float(np.linalg.norm(Cs1 @ e_dc, 2))
    if theorem == 4:
        Cx = np.eye(4) if Cx is None else np.asarray(Cx, dtype=float)
        Ce = paper_ce() if Ce is None else np.asarray(Ce, dtype=float)
        Ca = Cx[:, :2]
        proj = np.eye(Cx.shape[0]) - Ca @ np.linalg.pinv(Ca)
        return float(np.linalg.norm(proj @ Ce @ e_dc, 2))
    raise ValueError(f"gamma_lower_bound: theorem must be 2 or 4, got {theorem}")


def theorem4_gamma_floor(
    eps1: float, params: HeliParams = NOMINAL, *, Ce: np.ndarray | None = None
) -> float:
    r"""Smallest gamma for which the matched LMI (24) can be feasible at this ``eps1``.

    The principal submatrix of (24) on the rows ``e_f`` (2), ``d`` (2), ``fdot`` (2),
    ``z_c`` (4) and the ``P1 Xi`` column (6) holds only ``M4``, ``R`` and gamma:

    .. math::

        \begin{bmatrix}
          -\mathrm{He}(m B_l) & -m & R & C_{ef}^\top & [-M_4 C,\ R] \\
          \star & -\gamma^2 I_2 & 0 & 0 & 0 \\
          \star & \star & -\gamma^2 I_2 & 0 & 0 \\
          \star & \star & \star & -I_4 & 0 \\
          \star & \star & \star & \star & -\varepsilon_1 I_6
        \end{bmatrix} < 0,
        \qquad m = M_4 C D,\ M_4 C B = m B_l .

    Its Schur complement needs ``He(m Bl) - c m m^T > Cef^T Cef`` with
    ``c = gamma^-2 + eps1^-1`` (the ``R`` and ``M4 C (I - D D^T)`` terms only add to the
    left side's burden). The left side is at most ``Bl^T Bl / c`` (at ``m = Bl^T / c``),
    so the LMI needs :math:`c\,\sigma^2 < 1` with :math:`\sigma = \|C_{ef} B_l^{-1}\|_2`:

    .. math::

        \gamma > \gamma_{\min}(\varepsilon_1) = \frac{\sigma}{\sqrt{1 - \sigma^2/\varepsilon_1}},

    and no gamma at all when ``eps1 <= sigma^2``. For the paper's ``Ce = [I4, 1_{4x2}]``,
    ``sigma = 2/b1`` (5.515; ``sigma^2`` = 30.4). The floor holds for every Y1, eps3, Cx
    and pole region (none of them enters the submatrix); docs/paper-notes.md compares it
    with the computed minimal gammas.

    Returns:
        The floor, or ``inf`` when ``eps1 <= sigma^2``.
    """
    model = design_model(params)
    Ce = paper_ce() if Ce is None else np.asarray(Ce, dtype=float)
    sigma = float(np.linalg.norm(Ce[:, 4:] @ np.linalg.inv(model.Bl), 2))
    if eps1 <= sigma**2:
        return math.inf
    return sigma / math.sqrt(1.0 - sigma**2 / eps1)


def gamma_bound_reason(name: str, gamma: float, bound: float) -> str:
    """One-line reason for an H-infinity level at or below :func:`gamma_lower_bound`."""
    return (
        f"{name} = {gamma:g} <= {bound:.4g}, the DC-gain lower bound (B = D Bl: the observer "
        f"cannot tell a constant matched disturbance from a fault)"
    )


def paper_ce() -> np.ndarray:
    """Ce = [Cex, Cef] = [I4, 1_{4x2}] (Section 6)."""
    return np.hstack([np.eye(4), np.ones((4, 2))])
