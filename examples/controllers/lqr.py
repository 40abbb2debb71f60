"""An LQR with integral action, designed with python-control on the linearised model.

A user's controller, written as one would write it for heli-mj: a class with ``Ts``,
``reset()`` and ``step(t, y, r)``, and a factory ``make(params, Ts)`` that heli-mj calls
with the design model's parameters. Run it with::

    heli-mj run --controller examples/controllers/lqr.py:make

Design. Linearising eq. (1) at eps = p = 0 (hover needs no thrust in the paper's
balanced rig) gives, with x = [eps, p, eps', p'] and u = [u_front, u_back] in volts,

    eps'' = b1 (u1 + u2) - (m_h g L_a / J_eps) eps,    p'' = b2 (u1 - u2),

with b1 = K_f L_a / J_eps and b2 = K_f L_h / J_p. Two integrators of the angle errors,
q' = [eps - eps_r, p - p_r], give integral action: a constant actuator fault or bias
is rejected in steady state. ``control.lqr`` on the augmented (6-state) model with
Q = diag(1/eps_max^2, 1/p_max^2, 0.1, 0.1, q_i, q_i) and R = I/u_max^2 (Bryson's rule)
gives K; the law is u = -K [x - x_r; q], computed every sample and integrated with
forward Euler at Ts. It knows nothing of faults: it is the non-FTC baseline.

Speed. ``step`` runs 1000 times a simulated second, so it is written in plain Python
floats: each numpy call on a 6-vector costs about a microsecond of overhead, and the
numpy form of the same law (``-K @ np.concatenate([e, q])``) spent 15 us a period in
them, more than the physics (``docs/controllers.md``, "A fast Python controller").
"""

from __future__ import annotations

import math

import control
import numpy as np


class LQRIntegral:
    """u = -K [y[:4] - r[:4]; integral of the angle errors] (see the module docstring)."""

    name = "lqr"
    signal_shapes = {"integral": (2,), "error": (4,)}

    def __init__(self, K: np.ndarray, Ts: float) -> None:
        self.K = np.asarray(K, dtype=float)
        self._k = [tuple(row) for row in self.K.tolist()]  # Python floats, row by row
        self.Ts = Ts
        self.reset()

    def reset(self) -> None:
        self.q = [0.0, 0.0]
        self.e = [0.0, 0.0, 0.0, 0.0]

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        y0, y1, y2, y3, _, _ = y.tolist()
        r0, r1, r2, r3, _, _ = r.tolist()
        e0, e1, e2, e3 = y0 - r0, y1 - r1, y2 - r2, y3 - r3
        q0, q1 = self.q
        (a0, a1, a2, a3, a4, a5), (b0, b1, b2, b3, b4, b5) = self._k
        u = np.array(
            (
                -(a0 * e0 + a1 * e1 + a2 * e2 + a3 * e3 + a4 * q0 + a5 * q1),
                -(b0 * e0 + b1 * e1 + b2 * e2 + b3 * e3 + b4 * q0 + b5 * q1),
            )
        )
        self.e = [e0, e1, e2, e3]
        self.q = [q0 + self.Ts * e0, q1 + self.Ts * e1]
        return u

    def signals(self) -> dict[str, list[float]]:
        return {"integral": self.q, "error": self.e}


def design(
    params, *, eps_max_deg: float = 5.0, p_max_deg: float = 10.0, q_integral: float = 50.0
) -> np.ndarray:
    b1 = params.K_f * params.L_a / params.J_eps
    b2 = params.K_f * params.L_h / params.J_p
    gg = params.m_h * params.g * params.L_a / params.J_eps
    A = np.zeros((6, 6))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 0] = -gg
    A[4, 0] = A[5, 1] = 1.0  # the integrators of the angle errors
    B = np.zeros((6, 2))
    B[2] = [b1, b1]
    B[3] = [b2, -b2]
    Q = np.diag(
        [
            1 / math.radians(eps_max_deg) ** 2,
            1 / math.radians(p_max_deg) ** 2,
            0.1,
            0.1,
            q_integral,
            q_integral,
        ]
    )
    R = np.eye(2) / params.u_max**2
    K, _, _ = control.lqr(A, B, Q, R)
    return np.asarray(K)


def make(params, Ts: float) -> LQRIntegral:
    """The factory heli-mj calls: ``make(params, Ts)``."""
    return LQRIntegral(design(params), Ts)
