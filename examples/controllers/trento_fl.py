"""The controller of the Trento/LAAS benchmark, written from its equations as a user would.

Brentari, Bosetti, Queinnec, Zaccarian, *Benchmark model of Quanser's 3 DOF Helicopter*,
LAAS report 18040, 2018, Section V, Table III: feedback linearisation of the benchmark's
reduced control model (its eq. 5, Table I), with time-scale separation (travel and
elevation slow, pitch faster, the propellers fastest), on velocities from a high-gain
observer of the measured angles.

With ``q = [lambda, eps, theta]`` the control model reads
``q'' = -g(q) - R q' + T(eps) nu`` with the virtual input ``nu = [f_s sin(theta),
f_s cos(theta), f_d]`` (scaled forces), ``g = [0, (a_e1 + a_e2 cos theta) sin eps,
a_t cos eps sin theta]``, ``R = diag(c_l, c_e, c_t)`` and ``T = diag(-b_l cos eps, b_e,
b_t)``. Imposing three damped oscillators ``q'' = -Xi q' - Omega^2 (q - q_r)`` gives

    nu = T^-1 (g - Omega^2 (q - q_r) - (Xi - R) q') + [nu_l_ff, 0, 0],

solved first for travel and elevation; the pitch reference is ``theta_r = atan(nu_l /
nu_e)``, then the pitch row gives ``nu_t``; the inputs are ``f_s = nu_l sin theta + nu_e
cos theta`` and ``f_d = nu_t``, and each motor's voltage inverts the benchmark's thrust map
(``scaled_force_2_voltage.m`` of the benchmark; :func:`voltage`).

It reads only the measured angles ``y[0]``, ``y[1]``, ``y[4]`` (quantised by the sensor
chain when the run has encoders: ``--rig-chain`` on ``--rig trento`` gives 4189 counts per
revolution, a step of 2 pi / 4189 = 0.0015 rad as in the benchmark), and estimates the
velocities with the observer ``qhat'' = kv E^-2 (q - qhat)``, ``qhat' = v + kp E^-1 (q -
qhat)``, ``E = diag(e_l, e_e, e_t)``. The benchmark does not print ``kp`` and ``kv``; here
``kp = 2``, ``kv = 1`` put both observer poles of each axis at ``-1 / e``.

The model coefficients are the benchmark's (Table I), not ``params``: this is that
paper's controller on that paper's model, whatever rig it drives.
"""

from __future__ import annotations

import math

import numpy as np

# Table I (parameters.mat): the control model, 1/s and 1/s^2 per scaled unit.
C_L, B_L = 0.27372405, 0.25748517
A_E1, A_E2, C_E, B_E = 2.35558829, 0.79899417, 0.05373498, 0.56496232
A_T, C_T, B_T = 0.85866291, 0.04816904, 7.33999296
# Table I: the thrust map of the total voltage (scaled units per V; knees in V).
P2_POS, V_SP = 0.111111, 2.0
P2_NEG, V_SN = 0.0241083, -1.0
# Table III: the tuning.
OMEGA = np.array([0.37, 1.60, 2.80])
ZETA = np.array([0.80, 0.60, 0.90])
EPS_HG = np.array([0.10, 0.10, 0.05])
NU_L_FF = -0.08
KP, KV = 2.0, 1.0


def scaled_force(v_s: float) -> float:
    """The benchmark's map F(v_s) of the total voltage (Table I), scaled units."""
    p1p, p1n = P2_POS / (2.0 * V_SP), P2_NEG / (2.0 * V_SN)
    if v_s >= V_SP:
        return P2_POS * v_s - p1p * V_SP**2
    if v_s >= 0.0:
        return p1p * v_s * v_s
    if v_s >= V_SN:
        return p1n * v_s * v_s
    return P2_NEG * v_s - p1n * V_SN**2


def voltage(f_motor: float) -> float:
    """The voltage of one motor that gives the scaled force ``f_motor`` (one of two equal
    motors gives F(2 v) / 2): ``scaled_force_2_voltage(2 f)`` of the benchmark."""
    f = 2.0 * f_motor
    p1p, p1n = P2_POS / (2.0 * V_SP), P2_NEG / (2.0 * V_SN)
    if f >= 0.0:
        v_s = (f + p1p * V_SP**2) / P2_POS if f >= p1p * V_SP**2 else math.sqrt(f / p1p)
    else:
        v_s = (f + p1n * V_SN**2) / P2_NEG if f <= p1n * V_SN**2 else -math.sqrt(f / p1n)
    return 0.5 * v_s


class TrentoFL:
    """Feedback linearisation + high-gain observer (module docstring)."""

    name = "trento-fl"
    signal_shapes = {"qhat": (3,), "qdot_hat": (3,), "theta_ref": (), "nu": (3,)}

    def __init__(self, Ts: float) -> None:
        self.Ts = float(Ts)
        self.Xi = 2.0 * ZETA * OMEGA
        self.R = np.array([C_L, C_E, C_T])
        self.reset()

    def reset(self) -> None:
        self.qhat = None
        self.vhat = np.zeros(3)
        self.theta_ref = 0.0
        self.nu = np.zeros(3)

    def _observe(self, q: np.ndarray) -> None:
        if self.qhat is None:
            self.qhat = q.copy()
        err = q - self.qhat
        qhat = self.qhat + self.Ts * (self.vhat + KP / EPS_HG * err)
        self.vhat = self.vhat + self.Ts * (KV / EPS_HG**2 * err)
        self.qhat = qhat

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        q = np.array([y[4], y[0], y[1]])  # [lambda, eps, theta], the measured angles only
        self._observe(q)
        lam, eps, th = self.qhat
        dq = self.vhat
        lam_r, eps_r = r[4], r[0]
        w2 = OMEGA**2
        c = math.cos(eps)
        # travel and elevation: the slow rows
        nu_l = (-w2[0] * (lam - lam_r) - (self.Xi[0] - self.R[0]) * dq[0]) / (-B_L * c) + NU_L_FF
        g_e = (A_E1 + A_E2 * math.cos(th)) * math.sin(eps)
        nu_e = (g_e - w2[1] * (eps - eps_r) - (self.Xi[1] - self.R[1]) * dq[1]) / B_E
        theta_r = math.atan(nu_l / nu_e) if nu_e != 0.0 else math.copysign(math.pi / 2, nu_l)
        # pitch: the fast row, to the reference the slow rows ask for
        g_t = A_T * math.cos(eps) * math.sin(th)
        nu_t = (g_t - w2[2] * (th - theta_r) - (self.Xi[2] - self.R[2]) * dq[2]) / B_T
        f_s = nu_l * math.sin(th) + nu_e * math.cos(th)
        f_d = nu_t
        self.theta_ref = theta_r
        self.nu = np.array([nu_l, nu_e, nu_t])
        return np.array([voltage(0.5 * (f_s + f_d)), voltage(0.5 * (f_s - f_d))])

    def signals(self) -> dict[str, object]:
        return {
            "qhat": np.asarray(self.qhat, dtype=float),
            "qdot_hat": self.vhat.copy(),
            "theta_ref": float(self.theta_ref),
            "nu": self.nu.copy(),
        }


def make(params: object, Ts: float) -> TrentoFL:
    """The factory heli-mj calls (``--controller examples/controllers/trento_fl.py:make``)."""
    return TrentoFL(Ts)
