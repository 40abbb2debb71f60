"""A cascaded PID: elevation by the common voltage, pitch by an angle loop around a rate loop.

A user's controller, written as one would write it for heli-mj (see ``lqr.py`` beside
it for the interface). Run it with::

    heli-mj run --controller examples/controllers/pid.py:make

The two motors act through their sum and difference: u_common = (u1 + u2) / 2 lifts,
u_diff = (u1 - u2) / 2 pitches (eq. (1): eps'' = 2 b1 u_common - gg eps, p'' = 2 b2 u_diff).

- Elevation: a PID on e = eps_r - eps, u_common = Kp e + Ki int e - Kd eps' (derivative
  on the measured rate, so a reference step does not kick), gains from placing the
  closed-loop poles of 2 b1 (Kp + Ki/s + Kd s) around the double integrator at
  (s + w_e)^3 with w_e = 4 rad/s.
- Pitch, as a lab does it: an outer P loop turns the angle error into a rate reference,
  p'_r = Kp_out (p_r - p), and an inner PI loop tracks it, u_diff = Kp_in (p'_r - p') +
  Ki_in int (p'_r - p'), with the inner loop 5x faster than the outer one.

The integrators reject constant actuator faults; varying ones show through. Both
commands are limited to the voltage limit, with the integrators held while limited
(anti-windup).
"""

from __future__ import annotations

import numpy as np


class CascadedPID:
    name = "pid"
    signal_shapes = {"int_elevation": (), "int_pitch_rate": (), "pitch_rate_ref": ()}

    def __init__(self, gains: dict[str, float], u_max: float, Ts: float) -> None:
        self.g = gains
        self.u_max = u_max
        self.Ts = Ts
        self.reset()

    def reset(self) -> None:
        self.ie = 0.0
        self.ip = 0.0
        self.rate_ref = 0.0

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        g = self.g
        e = r[0] - y[0]
        common = g["kp_e"] * e + g["ki_e"] * self.ie - g["kd_e"] * y[2]
        self.rate_ref = g["kp_out"] * (r[1] - y[1]) + r[3]
        ep = self.rate_ref - y[3]
        diff = g["kp_in"] * ep + g["ki_in"] * self.ip
        u = np.array([common + diff, common - diff])
        limited = np.clip(u, -self.u_max, self.u_max)
        if np.all(limited == u):  # anti-windup: integrate only while not limited
            self.ie += self.Ts * e
            self.ip += self.Ts * ep
        return limited

    def signals(self) -> dict[str, float]:
        return {
            "int_elevation": self.ie,
            "int_pitch_rate": self.ip,
            "pitch_rate_ref": self.rate_ref,
        }


def design(params, w_e: float = 4.0, w_out: float = 4.0) -> dict[str, float]:
    b1 = params.K_f * params.L_a / params.J_eps
    b2 = params.K_f * params.L_h / params.J_p
    gg = params.m_h * params.g * params.L_a / params.J_eps
    # s^3 + 2 b1 Kd s^2 + (2 b1 Kp - gg) s + 2 b1 Ki = (s + w_e)^3
    kd_e = 3 * w_e / (2 * b1)
    kp_e = (3 * w_e**2 + gg) / (2 * b1)
    ki_e = w_e**3 / (2 * b1)
    w_in = 5 * w_out  # inner rate loop: s^2 + 2 b2 Kp s + 2 b2 Ki = (s + w_in)^2
    return {
        "kp_e": kp_e,
        "ki_e": ki_e,
        "kd_e": kd_e,
        "kp_out": w_out,
        "kp_in": 2 * w_in / (2 * b2),
        "ki_in": w_in**2 / (2 * b2),
    }


def make(params, Ts: float) -> CascadedPID:
    """The factory heli-mj calls: ``make(params, Ts)``."""
    return CascadedPID(design(params), params.u_max, Ts)
