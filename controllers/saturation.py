"""Saturation of the motor inputs: the exact ``sat`` of Section 2 and the differentiable
``satbar`` of eq. (6) with its derivative, each for a scalar and for arrays.

``satbar`` is C1, ``|satbar - sat| <= eps0 / 2`` and ``0 <= d satbar / dv <= 1`` (Section
3.1; checked in ``tests/test_faults.py``). Note that ``satbar`` reaches
``u_max + eps0 / 2``, i.e. it overshoots the voltage limit. The fault scenarios
(:mod:`heli_mj_controllers.faults`, which re-exports these names) apply ``sat`` to the
faulty input.
"""

from __future__ import annotations

import numpy as np


def sat_scalar(v: float, u_max: float) -> float:
    """Exact saturation of Section 2 for one float (numba-compatible).

    Args:
        v: Actuator input, V.
        u_max: Voltage limit ``u_bar > 0``, V.

    Returns:
        ``sign(v) u_max`` if ``|v| >= u_max``, else ``v``.
    """
    if v >= u_max:
        return u_max
    if v <= -u_max:
        return -u_max
    return v


def satbar_scalar(v: float, u_max: float, eps0: float) -> float:
    """Smooth saturation of eq. (6) for one float (numba-compatible).

    Args:
        v: Actuator input, V.
        u_max: Voltage limit ``u_bar > 0``, V.
        eps0: Width ``epsilon_0 > 0`` of the quadratic blend, V.

    Returns:
        ``satbar(v)`` as printed in eq. (6).
    """
    a = abs(v)
    if a <= u_max:
        return v
    s = 1.0 if v > 0.0 else -1.0
    if a <= u_max + eps0:
        d = v - u_max * s
        return v - d * d * s / (2.0 * eps0)
    return (u_max + 0.5 * eps0) * s


def sat(v: np.ndarray | float, u_max: float) -> np.ndarray:
    """Exact saturation of Section 2, elementwise.

    Args:
        v: Actuator input(s), V.
        u_max: Voltage limit ``u_bar > 0``, V.

    Returns:
        Array of ``sign(v) u_max`` where ``|v| >= u_max`` and ``v`` elsewhere.
    """
    return np.clip(np.asarray(v, dtype=np.float64), -u_max, u_max)


def satbar(v: np.ndarray | float, u_max: float, eps0: float) -> np.ndarray:
    """Smooth saturation of eq. (6), elementwise.

    ``v`` for ``|v| <= u_max``; ``v - (v - u_max sign v)^2 sign(v) / (2 eps0)`` for
    ``u_max <= |v| <= u_max + eps0``; ``(u_max + eps0 / 2) sign v`` beyond.

    Args:
        v: Actuator input(s), V.
        u_max: Voltage limit ``u_bar > 0``, V.
        eps0: Width ``epsilon_0 > 0`` of the quadratic blend, V.

    Returns:
        Array of ``satbar(v)``, same shape as ``v``.
    """
    v = np.asarray(v, dtype=np.float64)
    a = np.abs(v)
    s = np.sign(v)
    d = v - u_max * s
    blend = v - d * d * s / (2.0 * eps0)
    return np.where(a <= u_max, v, np.where(a <= u_max + eps0, blend, (u_max + 0.5 * eps0) * s))


def satbar_derivative(v: np.ndarray | float, u_max: float, eps0: float) -> np.ndarray:
    """Analytic derivative ``d satbar / dv`` of eq. (6), elementwise.

    ``1`` inside, ``1 - (|v| - u_max) / eps0`` on the blend, ``0`` beyond.

    Args:
        v: Actuator input(s), V.
        u_max: Voltage limit ``u_bar > 0``, V.
        eps0: Width ``epsilon_0 > 0`` of the quadratic blend, V.

    Returns:
        Array of slopes in ``[0, 1]``, same shape as ``v``.
    """
    a = np.abs(np.asarray(v, dtype=np.float64))
    return np.clip(1.0 - (a - u_max) / eps0, 0.0, 1.0)
