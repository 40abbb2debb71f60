r"""The benchmark's piecewise thrust map fitted to steady-state points.

At a steady state with the pitch level, the benchmark reads the scaled total thrust as
:math:`\tilde f_s(v_s) = \sin\varepsilon_{ss}` (Sec. IV-A). The two sides of the map
share no parameter (``v_s < 0`` uses ``p1-``, ``v_sn``; ``v_s > 0`` uses ``p1+``, ``v_sp``), so
each side is fitted alone: for a given threshold the map is linear in ``p1``
(:func:`~heli_mj.identify.thrust_map.branch`), so a fine scan over the threshold with the
closed-form ``p1`` finds the global minimum of the squared error in ``sin(eps)``, and
``least_squares`` polishes it. Nothing is normalised: the fitted map is in the rig's own
``sin(eps)`` units; :attr:`StaticFit.normalisation` is its value at 10 V (the benchmark's
is 1 by construction) and :attr:`StaticFit.normalised` the map divided by it, which is
what compares with the benchmark's Table I.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from heli_mj.identify.data import SteadyPoints
from heli_mj.identify.errors import IdentifyError
from heli_mj.identify.thrust_map import PiecewiseThrustMap, branch

V_REF = 10.0  # V: the benchmark's normalisation point


@dataclass(frozen=True)
class StaticFit:
    """The fitted map, its residuals and the points it was fitted to."""

    source: str
    map: PiecewiseThrustMap
    rms_sin: float
    """RMS of ``map(v_s) - sin(eps_ss)`` over all points."""
    rms_deg: float
    """RMS of ``asin(map(v_s)) - eps_ss``, deg (the map clipped to +-1)."""
    n_points: int
    v_range: tuple[float, float]

    @property
    def normalisation(self) -> float:
        """The map at 10 V (the benchmark normalises it to 1)."""
        return float(self.map(V_REF))

    @property
    def normalised(self) -> PiecewiseThrustMap:
        return self.map.normalised(V_REF)

    def to_dict(self) -> dict[str, object]:
        return {
            "source": self.source,
            "fitted": self.map.to_dict(),
            "normalised_at_10V": self.normalised.to_dict(),
            "motor_settings": self.map.motor_settings(),
            "map_at_10V": self.normalisation,
            "rms_sin": self.rms_sin,
            "rms_deg": self.rms_deg,
            "points": self.n_points,
            "v_range_V": list(self.v_range),
        }


def _side(v: np.ndarray, y: np.ndarray, sign: float) -> tuple[float, float]:
    """``(p1, v_t)`` of one side: threshold scan with the closed-form ``p1``, then polish."""
    vmax = float(np.abs(v).max())
    best = (math.inf, 0.0, sign * vmax)
    for vt in sign * np.linspace(vmax / 400.0, vmax, 400):
        h = branch(v, vt)
        hh = float(h @ h)
        if hh <= 0.0:
            continue
        p1 = float(h @ y) / hh
        sse = float(((p1 * h - y) ** 2).sum())
        if sse < best[0]:
            best = (sse, p1, float(vt))
    _, p1, vt = best
    lo_t, hi_t = (vmax / 1000.0, vmax) if sign > 0 else (-vmax, -vmax / 1000.0)
    res = least_squares(
        lambda z: z[0] * branch(v, z[1]) - y,
        [p1, min(max(vt, lo_t), hi_t)],
        bounds=([-np.inf, lo_t], [np.inf, hi_t]),
        method="trf",
        x_scale=[abs(p1) or 1.0, vmax],
    )
    if 0.5 * float((res.fun**2).sum()) <= 0.5 * best[0]:
        return float(res.x[0]), float(res.x[1])
    return p1, vt


def fit_static(points: SteadyPoints) -> StaticFit:
    """The piecewise map fitted to ``points`` (module docstring)."""
    v, eps = points.v_s, points.eps
    y = np.sin(eps)
    pos, neg = v > 0, v < 0
    for name, mask in (("positive", pos), ("negative", neg)):
        if mask.sum() < 2:
            raise IdentifyError(
                f"{points.source}: fewer than 2 points of {name} total voltage: "
                f"the {name} side of the thrust map is not identifiable"
            )
    p1p, vsp = _side(v[pos], y[pos], +1.0)
    p1n, vsn = _side(v[neg], y[neg], -1.0)
    m = PiecewiseThrustMap(p1_neg=p1n, v_sn=vsn, p1_pos=p1p, v_sp=vsp)
    f = m(v)
    rms_sin = float(np.sqrt(np.mean((f - y) ** 2)))
    rms_deg = float(np.degrees(np.sqrt(np.mean((np.arcsin(np.clip(f, -1, 1)) - eps) ** 2))))
    return StaticFit(
        points.source, m, rms_sin, rms_deg, int(v.shape[0]), (float(v.min()), float(v.max()))
    )
