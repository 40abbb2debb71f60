"""Independent formulations that only the tests use (test oracles), kept out of the package.

* :func:`xdot`, :func:`g_nonlinear` and :func:`params_vector`: eq. (1) and the ``g(x)`` of
  eq. (5) written from the paper, apart from the plant the loop integrates
  (``heli_mj.plants.analytic.accelerations``), so that tests can hold one against the other
  and both against MuJoCo and closed forms.
* :func:`joint_inertia` and :func:`gravity_torque_elevation`: what MuJoCo itself computes
  for a rig model (``mj_fullM``, ``qfrc_bias``), to check the model files and presets.
* :func:`rate_text`: a success rate with its interval as one line, built from the study
  statistics' own pieces.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from heli_mj.jobs.study.stats import ci_text, percent
from heli_mj.plants.rig import RigIndex, set_state
from heli_mj_controllers.params import HeliParams


def params_vector(params: HeliParams) -> np.ndarray:
    """Pack the parameters used by :func:`xdot` into an array."""
    return np.array(
        [params.J_eps, params.J_p, params.K_f, params.m_h, params.L_a, params.L_h, params.g],
        dtype=np.float64,
    )


def xdot(x: np.ndarray, u: np.ndarray, w: np.ndarray, pv: np.ndarray) -> np.ndarray:
    """Right-hand side of eq. (1): x = [eps, p, eps', p'], u = applied volts, w = torques (N m)."""
    J_eps, J_p, K_f, m_h, L_a, L_h, g = pv[0], pv[1], pv[2], pv[3], pv[4], pv[5], pv[6]
    out = np.empty(4)
    out[0] = x[2]
    out[1] = x[3]
    out[2] = (
        K_f * L_a * math.cos(x[1]) * (u[0] + u[1]) - m_h * g * L_a * math.sin(x[0]) + w[0]
    ) / J_eps
    out[3] = (K_f * L_h * (u[0] - u[1]) + w[1]) / J_p
    return out


def g_nonlinear(x: np.ndarray, pv: np.ndarray) -> np.ndarray:
    """g(x) of eq. (5): [0, 0, -m_h g L_a sin(x1) / J_eps, 0]."""
    out = np.zeros(4)
    out[2] = -pv[3] * pv[6] * pv[4] * math.sin(x[0]) / pv[0]
    return out


def joint_inertia(model: mujoco.MjModel, eps: float = 0.0, p: float = 0.0) -> tuple[float, float]:
    """(J_eps, J_p): the elevation and pitch diagonal entries of mj_fullM at (eps, p), kg m^2."""
    index = RigIndex.of(model)
    data = mujoco.MjData(model)
    set_state(model, data, index, eps, p)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return float(M[index.elevation, index.elevation]), float(M[index.pitch, index.pitch])


def gravity_torque_elevation(model: mujoco.MjModel, eps: float, p: float = 0.0) -> float:
    """Gravity torque on the elevation hinge at rest, N m: ``-qfrc_bias`` (compare -m_h g L_a sin eps)."""
    index = RigIndex.of(model)
    data = mujoco.MjData(model)
    set_state(model, data, index, eps, p)
    return float(-data.qfrc_bias[index.elevation])


def rate_text(k: int, n: int, method: str = "wilson", confidence: float = 0.95) -> str:
    """``90.0 % (72/80; 95 % CI 81.5-94.8 %)``."""
    if n == 0:
        return "no runs"
    return (
        f"{percent(k / n)} % ({k}/{n}; {100 * confidence:g} % CI "
        f"{ci_text(k, n, method, confidence)})"
    )
