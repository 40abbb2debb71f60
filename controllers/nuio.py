r"""Nonlinear unknown input observer (NUIO) of eqs. (9) and (11), sampled.

.. math::

    \dot z = M z + G u_0 + N \bar g(A_0 \hat{\bar x}) + L y, \qquad \hat{\bar x} = z + H y,

with :math:`M = \Xi\bar A - L_1\bar C`, :math:`N = \Xi`, :math:`G = \Xi\bar B`,
:math:`L = L_1 + M H` and :math:`\Xi = I_6 - H\bar C`. The estimate
:math:`\hat{\bar x} = [\hat x;\ \hat f]` holds the state and the composite fault.

The observer runs at a fixed sample time ``Ts``: over one period ``y``, ``u0`` and
the nonlinear term are held (zero-order hold) and the linear part is integrated
exactly, ``z[k+1] = Phi z[k] + Gam (G u0[k] + N gbar[k] + L y[k])`` with
``Phi = expm(M Ts)`` and ``Gam = int_0^Ts expm(M tau) dtau``. This is stable for
any Hurwitz ``M`` whatever the gains, unlike forward Euler.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import expm

from heli_mj_controllers._jit import jit
from heli_mj_controllers.gains import Gains


def discretize(M: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation: ``Phi = expm(M Ts)``, ``Gam = int_0^Ts expm(M s) ds``.

    Cached on the bytes of ``M`` and ``Ts``: a study builds one controller per run
    from the same gains (copies are returned, so callers may modify them).
    """
    M = np.ascontiguousarray(M, dtype=np.float64)
    Phi, Gam = _discretize_cached(M.tobytes(), M.shape, float(Ts))
    return Phi.copy(), Gam.copy()


@functools.lru_cache(maxsize=64)
def _discretize_cached(
    data: bytes, shape: tuple[int, ...], Ts: float
) -> tuple[np.ndarray, np.ndarray]:
    M = np.frombuffer(data, dtype=np.float64).reshape(shape)
    n = M.shape[0]
    aug = np.zeros((2 * n, 2 * n))
    aug[:n, :n] = M
    aug[:n, n:] = np.eye(n)
    E = expm(aug * Ts)
    return E[:n, :n].copy(), E[:n, n:].copy()


def nuio_estimate(z: np.ndarray, y: np.ndarray, H: np.ndarray, out: np.ndarray) -> None:
    """The augmented estimate ``xbar_hat = z + H y`` (6,), written into ``out``.

    ``H`` is the 6 x 4 gain flattened row-major (24,), as all matrices of the pure
    functions here: flat views cost nothing in compiled code, 2-D reshapes do. Only
    the first four entries of ``y`` are read (the paper's outputs).
    """
    for i in range(6):
        acc = z[i]
        for j in range(4):
            acc += H[4 * i + j] * y[j]
        out[i] = acc


nuio_estimate = jit(nuio_estimate)


def nuio_update(
    z: np.ndarray,
    y: np.ndarray,
    u0: np.ndarray,
    xbar_hat: np.ndarray,
    Phi: np.ndarray,
    Gam: np.ndarray,
    G: np.ndarray,
    N: np.ndarray,
    L: np.ndarray,
    gravity_gain: float,
    drive: np.ndarray,
    z_next: np.ndarray,
) -> None:
    """One sample of eq. (9): ``z[k+1]`` from ``z[k]``, ``y[k]``, ``u0[k]``, into ``z_next``.

    Matrices are flattened row-major: ``Phi``, ``Gam``, ``N`` (36,), ``G`` (12,), ``L``
    (24,). ``gbar(A0 xbar_hat) = [0, 0, -gravity_gain sin(xhat_1), 0, 0, 0]`` so
    ``N gbar`` is ``-gravity_gain sin(xhat_1)`` times column 3 of ``N``. ``drive`` (6,)
    is scratch space for ``G u0 + N gbar + L y``; ``z_next`` may not alias ``z``.
    """
    gb = -gravity_gain * math.sin(xbar_hat[0])
    for i in range(6):
        acc = G[2 * i] * u0[0] + G[2 * i + 1] * u0[1] + N[6 * i + 2] * gb
        for j in range(4):
            acc += L[4 * i + j] * y[j]
        drive[i] = acc
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += Phi[6 * i + j] * z[j] + Gam[6 * i + j] * drive[j]
        z_next[i] = acc


nuio_update = jit(nuio_update)


class NUIO:
    """Sampled NUIO; ``gravity_gain`` is the design model's m_h g L_a / J_eps."""

    def __init__(self, gains: Gains, gravity_gain: float, Ts: float) -> None:
        if not Ts > 0.0:
            raise ValueError(f"NUIO: sample time must be positive, got {Ts!r}")
        self.gains = gains
        self.gravity_gain = float(gravity_gain)
        self.Ts = float(Ts)
        self.Phi, self.Gam = discretize(gains.M, self.Ts)
        self.z = np.zeros(6)
        self.xbar_hat = np.zeros(6)
        self._drive = np.zeros(6)

    def reset(self) -> None:
        """z(0) = 0 as in Section 6 ("initial values of other parameters are all set to zero")."""
        self.z = np.zeros(6)
        self.xbar_hat = np.zeros(6)

    def estimate(self, y: np.ndarray) -> np.ndarray:
        """The estimate at the current sample, from the current measurement."""
        self.xbar_hat = np.empty(6)
        nuio_estimate(
            self.z, np.ascontiguousarray(y, dtype=np.float64), self.gains.H.ravel(), self.xbar_hat
        )
        return self.xbar_hat

    def update(self, y: np.ndarray, u0: np.ndarray) -> None:
        """Advance to the next sample with ``y`` and ``u0`` held over the period."""
        g = self.gains
        z_next = np.empty(6)
        nuio_update(
            self.z,
            np.ascontiguousarray(y, dtype=np.float64),
            np.ascontiguousarray(u0, dtype=np.float64),
            self.xbar_hat,
            self.Phi.ravel(),
            self.Gam.ravel(),
            g.G.ravel(),
            g.N.ravel(),
            g.L.ravel(),
            self.gravity_gain,
            self._drive,
            z_next,
        )
        self.z = z_next
