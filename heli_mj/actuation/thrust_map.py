r"""The voltage-to-thrust map of one motor: a pure function of numbers, compiled.

A motor's thrust is ``K_f`` times an *equivalent voltage* ``q(v)`` of the applied voltage
``v`` (after the command limit). The linear map (every preset before the trento rig,
and the default) is ``q(v) = v``. The C1 piecewise map of the Trento/LAAS benchmark
(Brentari, Bosetti, Queinnec, Zaccarian 2018, LAAS report 18040, Section IV-A, Table I)
is quadratic at low speed and linear above a knee, with its own knee and slope in
reverse::

    q(v) = v - v_k / 2              v >= v_k          (linear: a DC motor with its load)
    q(v) = v^2 / (2 v_k)            0 <= v <= v_k     (quadratic: load torque negligible)
    q(v) = -r v^2 / (2 v_r)         -v_r <= v <= 0
    q(v) = r (v + v_r / 2)          v <= -v_r

with ``v_k`` the forward knee, ``v_r`` the reverse knee (V per motor) and ``r`` the
ratio of the reverse to the forward slope. ``q`` and ``q'`` are continuous at both
knees (``q'(v_k) = 1``, ``q'(-v_r) = r``): the benchmark's conditions
``p2 = 2 p1 v_th`` and ``p3 = -p1 v_th^2``.

The benchmark fits its map to the *total* voltage ``v_s = v1 + v2`` of two equal
motors, ``f~_s = F(v_s)``, so one motor gives ``f~_i = F(2 v_i) / 2``: its forward knee
per motor is ``v_sp / 2`` and its slope per motor volt ``p2+`` (in scaled units; the
benchmark's input scale ``c`` turns a scaled force into newtons). :func:`benchmark_map`
converts the printed coefficients.

``v_k = 0`` means linear in that direction (``q(v) = v`` forward, ``r v`` in reverse).
"""

from __future__ import annotations

from heli_mj_controllers._jit import jit


@jit
def equivalent_voltage(v: float, knee: float, knee_reverse: float, reverse_ratio: float) -> float:
    """``q(v)`` of the module docstring, V; ``knee`` 0 (forward) is linear, as is
    ``knee_reverse`` 0 (reverse, with slope ``reverse_ratio``)."""
    if v >= 0.0:
        if knee <= 0.0 or v >= knee:
            return v - 0.5 * knee
        return v * v / (2.0 * knee)
    if knee_reverse <= 0.0 or v <= -knee_reverse:
        return reverse_ratio * (v + 0.5 * knee_reverse)
    return -reverse_ratio * v * v / (2.0 * knee_reverse)


def benchmark_map(
    p2_pos: float, v_sp: float, p2_neg: float, v_sn: float
) -> tuple[float, float, float, float]:
    """``(slope, knee, knee_reverse, reverse_ratio)`` per motor from the benchmark's
    total-voltage map: its linear slopes ``p2`` and its knees ``v_sp > 0``, ``v_sn < 0``
    (V of total voltage); ``p1 = p2 / (2 v_th)`` and ``p3 = -p1 v_th^2`` follow (C1).

    ``slope`` is the forward slope in scaled units per motor volt (``p2+``); the knees
    per motor are half the total-voltage knees.
    """
    return p2_pos, 0.5 * v_sp, -0.5 * v_sn, p2_neg / p2_pos


__all__ = ["benchmark_map", "equivalent_voltage"]
