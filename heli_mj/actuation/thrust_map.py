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

A measured map can be given instead as a table (:class:`ThrustTable`, a rig file's
``[thrust_table]``, docs/rigs.md): points ``(v_i, q_i)`` with increasing ``v_i``, ``q``
interpolated linearly between them and extrapolated linearly from the first and the last
segment beyond them (:func:`table_voltage`). The plants carry a table in their float
parameter vector as ``n, v_0 .. v_{N-1}, q_0 .. q_{N-1}`` with ``N = MAX_TABLE_POINTS``
(:meth:`ThrustTable.packed`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from heli_mj_controllers._jit import jit

MAX_TABLE_POINTS = 64
"""The most points a thrust table may have (the size of its block in a plant's parameters)."""
TABLE_BLOCK = 1 + 2 * MAX_TABLE_POINTS
"""Floats a table takes in a plant's parameter vector (:meth:`ThrustTable.packed`)."""
TABLE_EXCLUDES_C1 = (
    "the rig's thrust map is a table (its [thrust_table]); "
    "thrust_knee_V, thrust_knee_reverse_V and thrust_reverse_ratio "
    "shape the other map and cannot be set with it"
)
"""Why a plant refuses the C1 map's shape beside a rig's table (both plants say it)."""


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


@jit
def table_voltage(v: float, pf: np.ndarray, at: int) -> float:
    """``q(v)`` of the table packed in ``pf`` from index ``at`` (:meth:`ThrustTable.packed`):
    linear between its points, and beyond its ends along its first and last segment, V."""
    n = int(pf[at])
    xs = at + 1
    ys = at + 1 + MAX_TABLE_POINTS
    i = 0
    while i < n - 2 and pf[xs + i + 1] <= v:
        i += 1
    x0, x1 = pf[xs + i], pf[xs + i + 1]
    y0, y1 = pf[ys + i], pf[ys + i + 1]
    return y0 + (v - x0) * (y1 - y0) / (x1 - x0)


@dataclass(frozen=True)
class ThrustTable:
    """A measured voltage-to-thrust map of one motor (both motors alike) as points: the
    applied voltage ``voltage_V`` (strictly increasing, V per motor) and the equivalent
    voltage ``equivalent_V`` there (V: the motor's thrust is ``K_f q``, so a thrust ``F_i``
    measured in N at ``v_i`` is ``q_i = F_i / K_f``). 2 to :data:`MAX_TABLE_POINTS` points,
    all finite; a bad table raises ``ValueError`` with one line."""

    voltage_V: tuple[float, ...]
    equivalent_V: tuple[float, ...]

    def __post_init__(self) -> None:
        v, q = self.voltage_V, self.equivalent_V
        if len(v) != len(q):
            raise ValueError(
                f"voltage_V has {len(v)} points and the thrust column {len(q)}; "
                "expected one value per voltage"
            )
        if not 2 <= len(v) <= MAX_TABLE_POINTS:
            raise ValueError(f"{len(v)} points; expected 2 to {MAX_TABLE_POINTS}")
        for name, column in (("voltage_V", v), ("thrust", q)):
            for i, x in enumerate(column):
                if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                    raise ValueError(f"{name}[{i}]: expected a finite number, got {x!r}")
        for i in range(1, len(v)):
            if not v[i] > v[i - 1]:
                raise ValueError(
                    f"voltage_V[{i}] = {v[i]!r} does not exceed voltage_V[{i - 1}] = "
                    f"{v[i - 1]!r}; expected strictly increasing voltages"
                )

    def packed(self) -> np.ndarray:
        """The table as the plants carry it: ``n``, then the voltages and the equivalent
        voltages, each padded to :data:`MAX_TABLE_POINTS` (:data:`TABLE_BLOCK` floats)."""
        out = np.zeros(TABLE_BLOCK)
        n = len(self.voltage_V)
        out[0] = n
        out[1 : 1 + n] = self.voltage_V
        out[1 + MAX_TABLE_POINTS : 1 + MAX_TABLE_POINTS + n] = self.equivalent_V
        return out

    @functools.cached_property
    def _block(self) -> np.ndarray:
        return (
            self.packed()
        )  # packed once for equivalent_voltage, which a controller may call each period

    def equivalent_voltage(self, v: float) -> float:
        """``q(v)``, V (the plants' own compiled interpolation, :func:`table_voltage`)."""
        return float(table_voltage(float(v), self._block, 0))


__all__ = [
    "MAX_TABLE_POINTS",
    "TABLE_BLOCK",
    "TABLE_EXCLUDES_C1",
    "ThrustTable",
    "benchmark_map",
    "equivalent_voltage",
    "table_voltage",
]
