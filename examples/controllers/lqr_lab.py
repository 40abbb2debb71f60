"""Quanser's lab LQR with integral action, ported from its published structure.

Written from ``docs/controllers.md`` and the rig description alone (``make(params, Ts,
rig)``): the test of those docs. Run it with::

    heli-mj run --rig quanser --controller examples/controllers/lqr_lab.py:make --no-video
    heli-mj run --rig quanser --controller examples/controllers/lqr_lab.py:make --no-video \\
        --case examples/scenarios/lab.toml

The lab's form (Quanser's 3-DOF helicopter laboratory): the state in the lab's order
``z = [eps, p, lambda, eps', p', lambda', int(eps - eps_r), int(lambda - lambda_r)]``,
inputs as the sum and difference of the motor voltages about the operating point,
``V_s = v_f + v_b - 2 V_op`` and ``V_d = v_f - v_b``, and the linear model about level
hover (docs/controllers.md, "Conventions")::

    eps''    = (K_f L_a / J_eps) V_s - (g m_h L_a / J_eps) eps
    p''      = (K_f L_h / J_p) V_d
    lambda'' = -(2 K_f L_a V_op / J_lambda(0)) p          (positive pitch: travel back)

``V_op`` is the rig's trim voltage (``rig.trim_voltage_V``). The law is
``[V_s, V_d] = -K (z - z_r)`` with K from the continuous LQR (python-control), plus the
lab's trim feed-forward ``rig.trim_at_V(eps_r)`` on each motor, and the motor voltages
``v_f = (2 V_ff + V_s + V_d) / 2``, ``v_b = (2 V_ff + V_s - V_d) / 2``.

A rig without trim (the paper's balanced rig, ``V_op = 0``) has no travel authority at
level hover (the thrust that tilts is zero), so travel is uncontrollable in the linear
model: the design then drops travel and its integrator and integrates the pitch error
instead (the offset the travel integrator removes on the lab's rig), leaving travel free
as the paper's task does. The integrators are held while a motor saturates
(anti-windup). It knows nothing of faults.
"""

from __future__ import annotations

import control
import numpy as np

#: Weights of the lab's form: angles (rad), rates (rad/s), integrals (rad s), and the
#: sum/difference voltages (V); Bryson-style, chosen here (not the lab's numbers).
Q_DIAG = {
    "eps": 200.0,
    "p": 20.0,
    "lambda": 10.0,
    "deps": 5.0,
    "dp": 1.0,
    "dlambda": 5.0,
    "ieps": 50.0,
    "ilambda": 1.0,
    "ip": 5.0,
}
R_DIAG = (0.05, 0.05)
TRIM_MIN_V = 0.05  # below this the rig has no travel authority at level (the paper rig)


def design(rig, q: dict[str, float] | None = None) -> tuple[np.ndarray, bool]:
    """``(K, with_travel)``: the LQR gain on the lab's state (module docstring)."""
    q = {**Q_DIAG, **(q or {})}
    p = rig.params
    b1 = rig.thrust.K_f_N_per_V * p.L_a / rig.J_eps_kg_m2
    b2 = rig.thrust.K_f_N_per_V * p.L_h / rig.J_p_kg_m2
    gg = rig.gravity_m_s2 * p.m_h * p.L_a / rig.J_eps_kg_m2
    with_travel = abs(rig.trim_voltage_V) >= TRIM_MIN_V
    names = (
        ["eps", "p", "lambda", "deps", "dp", "dlambda", "ieps", "ilambda"]
        if with_travel
        else ["eps", "p", "deps", "dp", "ieps", "ip"]
    )
    n = len(names)
    i = {name: k for k, name in enumerate(names)}
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    A[i["eps"], i["deps"]] = A[i["p"], i["dp"]] = 1.0
    A[i["deps"], i["eps"]] = -gg
    B[i["deps"], 0] = b1
    B[i["dp"], 1] = b2
    A[i["ieps"], i["eps"]] = 1.0
    if with_travel:
        A[i["lambda"], i["dlambda"]] = 1.0
        A[i["dlambda"], i["p"]] = (
            -2.0 * rig.thrust.K_f_N_per_V * p.L_a * rig.trim_voltage_V / rig.J_lambda(0.0)
        )
        A[i["ilambda"], i["lambda"]] = 1.0
    else:
        A[i["ip"], i["p"]] = 1.0
    K, _, _ = control.lqr(A, B, np.diag([q[name] for name in names]), np.diag(R_DIAG))
    return np.asarray(K), with_travel


class LabLQR:
    """The lab's LQR with integral action (module docstring)."""

    name = "lqr-lab"
    signal_shapes = {"integral": (2,), "sum_diff_V": (2,)}

    def __init__(self, K: np.ndarray, with_travel: bool, rig) -> None:
        self.K = np.asarray(K, dtype=float)
        self.with_travel = with_travel
        self.rig = rig
        self.Ts = rig.Ts_s
        self.u_max = (
            rig.u_max_V if rig.command_limit_V is None else min(rig.u_max_V, rig.command_limit_V)
        )
        self.reset()

    def reset(self) -> None:
        self.ie = 0.0  # int(eps - eps_r), rad s
        self.il = 0.0  # int(lambda - lambda_r), rad s (without travel: int(p - p_r))
        self.vs_vd = np.zeros(2)

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        eps, p, deps, dp, lam, dlam = y.tolist()
        eps_r, p_r, deps_r, dp_r, lam_r, dlam_r = r.tolist()
        if self.with_travel:
            z = np.array(
                (
                    eps - eps_r,
                    p - p_r,
                    lam - lam_r,
                    deps - deps_r,
                    dp - dp_r,
                    dlam - dlam_r,
                    self.ie,
                    self.il,
                )
            )
        else:
            z = np.array((eps - eps_r, p - p_r, deps - deps_r, dp - dp_r, self.ie, self.il))
        vs, vd = (-self.K @ z).tolist()
        v_ff = self.rig.trim_at_V(eps_r)  # the lab's feed-forward, per motor
        u = np.array((v_ff + (vs + vd) / 2.0, v_ff + (vs - vd) / 2.0))
        if np.abs(u).max() < self.u_max:  # anti-windup: integrate only when not saturated
            self.ie += self.Ts * (eps - eps_r)
            self.il += self.Ts * ((lam - lam_r) if self.with_travel else (p - p_r))
        self.vs_vd = np.array((vs, vd))
        return u

    def signals(self) -> dict[str, np.ndarray]:
        return {"integral": np.array((self.ie, self.il)), "sum_diff_V": self.vs_vd}


def make(params, Ts: float, rig) -> LabLQR:
    """The factory heli-mj calls with the rig's description (``docs/controllers.md``)."""
    K, with_travel = design(rig)
    return LabLQR(K, with_travel, rig)
