r"""The benchmark's C1 piecewise voltage-to-thrust map (Brentari et al. 2018, Sec. IV-A, Table I).

The scaled total thrust :math:`\tilde f_s` of a total voltage :math:`v_s = v_1 + v_2`:

.. math::

    \tilde f_s(v_s) = \begin{cases}
        p_2^- v_s + p_3^-  & v_s \le v_{sn} \\
        p_1^- v_s^2        & v_{sn} \le v_s \le 0 \\
        p_1^+ v_s^2        & 0 \le v_s \le v_{sp} \\
        p_2^+ v_s + p_3^+  & v_s \ge v_{sp}
    \end{cases}

quadratic at low speed and linear beyond the thresholds; value and slope continuous at
the thresholds (C1) give :math:`p_2 = 2 p_1 v_t`, :math:`p_3 = -p_1 v_t^2`, so each side
has two free parameters, ``p1`` and the threshold ``v_t``. Reverse thrust has
:math:`p_1^- < 0` (the map is negative for :math:`v_s < 0`). The benchmark normalises the
map so that :math:`\tilde f_s(10\,\mathrm V) = 1`. Pure functions of floats and arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PiecewiseThrustMap:
    """The four free parameters, with the benchmark's names (``p1-``, ``v_sn``, ``p1+``, ``v_sp``).

    Units: ``p1_neg``, ``p1_pos`` in 1/V^2 (of the scaled thrust), ``v_sn`` < 0 and ``v_sp``
    > 0 in V of total voltage.
    """

    p1_neg: float
    """``p1-``: the quadratic coefficient of reverse thrust, 1/V^2 (negative)."""
    v_sn: float
    """Threshold of the reverse branch, V (negative)."""
    p1_pos: float
    """``p1+``: the quadratic coefficient of forward thrust, 1/V^2."""
    v_sp: float
    """Threshold of the forward branch, V (positive)."""

    @property
    def p2_neg(self) -> float:
        return 2.0 * self.p1_neg * self.v_sn

    @property
    def p3_neg(self) -> float:
        return -self.p1_neg * self.v_sn**2

    @property
    def p2_pos(self) -> float:
        return 2.0 * self.p1_pos * self.v_sp

    @property
    def p3_pos(self) -> float:
        return -self.p1_pos * self.v_sp**2

    def __call__(self, v_s: np.ndarray | float) -> np.ndarray:
        return scaled_thrust(v_s, self.p1_neg, self.v_sn, self.p1_pos, self.v_sp)

    def scaled(self, factor: float) -> PiecewiseThrustMap:
        """The same shape times ``factor`` (thresholds unchanged)."""
        return PiecewiseThrustMap(self.p1_neg * factor, self.v_sn, self.p1_pos * factor, self.v_sp)

    def normalised(self, v_ref: float = 10.0) -> PiecewiseThrustMap:
        """Scaled so that the map is 1 at ``v_ref`` (the benchmark's normalisation)."""
        return self.scaled(1.0 / float(self(v_ref)))

    def motor_settings(self) -> dict[str, float]:
        """The map's shape as the plant's per-motor ``--set`` values (``thrust_knee_V``,
        ``thrust_knee_reverse_V``, ``thrust_reverse_ratio``), by the plant's own
        conversion (:func:`heli_mj.actuation.thrust_map.benchmark_map`); the thrust per
        motor is then ``2 p2+`` (scaled units per V) times the plant's equivalent voltage
        of half the total voltage."""
        from heli_mj.actuation.thrust_map import benchmark_map

        _, knee, knee_reverse, ratio = benchmark_map(self.p2_pos, self.v_sp, self.p2_neg, self.v_sn)
        return {
            "thrust_knee_V": knee,
            "thrust_knee_reverse_V": knee_reverse,
            "thrust_reverse_ratio": ratio,
        }

    def to_dict(self) -> dict[str, float]:
        return {
            "p1-": self.p1_neg,
            "v_sn": self.v_sn,
            "p1+": self.p1_pos,
            "v_sp": self.v_sp,
            "p2-": self.p2_neg,
            "p3-": self.p3_neg,
            "p2+": self.p2_pos,
            "p3+": self.p3_pos,
        }


#: Table I of the benchmark (normalised: 1 at 10 V).
BENCHMARK = PiecewiseThrustMap(p1_neg=-0.0120542, v_sn=-1.0, p1_pos=0.0277778, v_sp=2.0)


def branch(v: np.ndarray, v_t: float) -> np.ndarray:
    """The map of one side with ``p1 = 1``: ``v^2`` up to ``|v_t|``, the C1 line beyond.

    ``v`` and ``v_t`` have the same sign (the side's); the result is ``p1``-free, so the
    side's map is ``p1 * branch(v, v_t)`` (linear in ``p1``).
    """
    v = np.asarray(v, dtype=np.float64)
    inner = np.abs(v) <= abs(v_t)
    return np.where(inner, v * v, 2.0 * v_t * v - v_t * v_t)


def scaled_thrust(
    v_s: np.ndarray | float, p1_neg: float, v_sn: float, p1_pos: float, v_sp: float
) -> np.ndarray:
    """:math:`\\tilde f_s(v_s)` of the module docstring (any shape; 0 at 0)."""
    v = np.asarray(v_s, dtype=np.float64)
    return np.where(v >= 0.0, p1_pos * branch(v, v_sp), p1_neg * branch(v, v_sn))
