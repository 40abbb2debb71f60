r"""Analytic elevation/pitch model of the paper: eq. (1), its state-space form (5)
and the fault-augmented form (8), with the sliding-surface matrices of eq. (13).

.. math::

    J_\varepsilon \ddot\varepsilon = K_f L_a \cos p\,(F_f + F_b) - m_h g L_a \sin\varepsilon + w_\varepsilon,
    \qquad J_p \ddot p = K_f L_h (F_f - F_b) + w_p .

The dynamics are pure functions of arrays so that the simulation loops can be
compiled (numba) or vectorised without change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heli_mj_controllers._jit import jit
from heli_mj_controllers.params import NOMINAL, HeliParams


@dataclass(frozen=True)
class DesignModel:
    """Matrices of eqs. (5) and (8) at one parameter set (all ``float64`` arrays)."""

    A: np.ndarray  # (4, 4)
    B: np.ndarray  # (4, 2)
    C: np.ndarray  # (4, 4), C = I4: the paper measures the whole state
    D: np.ndarray  # (4, 2)
    Abar: np.ndarray  # (6, 6) = [[A, B], [0, 0]]
    Bbar: np.ndarray  # (6, 2) = [B; 0]
    Cbar: np.ndarray  # (4, 6) = [C, 0]
    Dbar: np.ndarray  # (6, 4) = [[D, 0], [0, I2]]
    A0: np.ndarray  # (4, 6) = [I4, 0]
    lipschitz: float  # L_f of g(x), Remark 2

    @property
    def Bl(self) -> np.ndarray:
        """Lower 2x2 block of B (invertible): B = [0; Bl] = D Bl."""
        return self.B[2:, :]


def design_model(params: HeliParams = NOMINAL) -> DesignModel:
    """The matrices of eqs. (5) and (8) for ``params``."""
    b1, b2 = params.b1, params.b2
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    B = np.array([[0.0, 0.0], [0.0, 0.0], [b1, b1], [b2, -b2]])
    C = np.eye(4)
    D = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    Abar = np.zeros((6, 6))
    Abar[:4, :4] = A
    Abar[:4, 4:] = B
    Bbar = np.vstack([B, np.zeros((2, 2))])
    Cbar = np.hstack([C, np.zeros((4, 2))])
    Dbar = np.zeros((6, 4))
    Dbar[:4, :2] = D
    Dbar[4:, 2:] = np.eye(2)
    A0 = np.hstack([np.eye(4), np.zeros((4, 2))])
    return DesignModel(A, B, C, D, Abar, Bbar, Cbar, Dbar, A0, params.lipschitz)


def pseudo_inverse(B: np.ndarray) -> np.ndarray:
    """B^dagger = (B^T B)^{-1} B^T."""
    return np.linalg.solve(B.T @ B, B.T)


def sliding_matrix(B: np.ndarray, Y1: np.ndarray) -> np.ndarray:
    """N1 = B^dagger - Y1 (I4 - B B^dagger) of eq. (13); N1 B = I2 for any Y1."""
    Bd = pseudo_inverse(B)
    return Bd - Y1 @ (np.eye(B.shape[0]) - B @ Bd)


def theta_matrix(B: np.ndarray, N1: np.ndarray) -> np.ndarray:
    """Theta = I4 - B N1 of eq. (20)."""
    return np.eye(B.shape[0]) - B @ N1


def y1_paper() -> np.ndarray:
    """The printed sliding-surface design Y1 = 0.1_{2x4} (Section 6)."""
    return np.full((2, 4), 0.1)


def y1_from_lambda(B: np.ndarray, Lambda: np.ndarray) -> np.ndarray:
    """Y1 = [-Bl^{-1} Lambda, 0], which puts the sliding motion at x' = -Lambda x.

    On s = N1 x = 0 the angles obey d/dt [eps, p] = Bl Y1[:, :2] [eps, p]
    (see :func:`sliding_motion_matrix`), so this choice gives ``-Lambda``.
    """
    Lambda = np.atleast_2d(np.asarray(Lambda, dtype=float))
    if Lambda.shape == (1, 1):
        Lambda = Lambda[0, 0] * np.eye(2)
    if Lambda.shape == (1, 2):
        Lambda = np.diag(Lambda[0])
    if Lambda.shape != (2, 2):
        raise ValueError(
            f"Lambda: expected a scalar, 2 values or a 2x2 matrix, found shape {Lambda.shape}"
        )
    Bl = B[2:, :]
    return np.hstack([-np.linalg.solve(Bl, Lambda), np.zeros((2, 2))])


def sliding_motion_matrix(B: np.ndarray, Y1: np.ndarray) -> np.ndarray:
    """Reduced-order dynamics of the angles while s = N1 x = 0.

    With B = [0; Bl] and (I - B B^dagger) = diag(I2, 0), s = 0 means
    ``[eps', p'] = Bl Y1[:, :2] [eps, p]``.
    """
    Bl = B[2:, :]
    return Bl @ Y1[:, :2]


# ---------------------------------------------------------------------------
# Pure dynamics (numba-compatible: scalars and 1-D float64 arrays only).
# ---------------------------------------------------------------------------


def disturbance_torques(t: float, scale: float) -> tuple[float, float]:
    """The paper's external torques ``(w_eps, w_p) = scale (0.01 sin(10 t), 0.01 sin(5 t))``
    (N m) at ``t`` (s): their one definition, which every plant applies (compiled)."""
    return scale * 0.01 * math.sin(10.0 * t), scale * 0.01 * math.sin(5.0 * t)


disturbance_torques = jit(disturbance_torques)


def disturbance(t: float, amplitude: float = 1.0) -> np.ndarray:
    """:func:`disturbance_torques` as an array (N m), scaled by ``amplitude``."""
    out = np.empty(2)
    out[0], out[1] = disturbance_torques(t, amplitude)
    return out
