"""References with derivatives up to the 4th: the extended layout, and smooth profiles.

The loop hands every controller ``r`` (6,) ``[eps_r, p_r, eps_r', p_r', lambda_r,
lambda_r']`` (:mod:`heli_mj.tasks.reference`). A controller that declares
``reference_order = n`` (2 to 4; flatness and feed-forward designs) gets instead the
extended reference of ``6 + 3 (n - 1)`` entries: today's six first, unchanged, then per
order ``k = 2 .. n`` the k-th derivatives of ``[eps_r, p_r, lambda_r]``::

    index  0      1     2       3      4         5
           eps_r  p_r   eps_r'  p_r'   lambda_r  lambda_r'
    index  6        7      8            (2nd)   9 10 11 (3rd)   12 13 14 (4th)
           eps_r''  p_r''  lambda_r''

A scenario's profiles are piecewise linear: between knots their 2nd to 4th derivatives
are exactly 0 (at a knot they are impulses, which no sampled controller can use); a
reference given as a Python callable (:func:`as_reference_function`) delivers whatever
it computes, e.g. :class:`SmoothProfile`, whose transitions are rest-to-rest polynomials
of degree 9 with every derivative up to the 4th continuous and computed in closed form.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

MAX_ORDER = 4
#: Index in the extended reference of derivative ``k`` (0..4) of axis ``a`` (0 elevation,
#: 1 pitch, 2 travel); orders 0 and 1 keep today's layout.
_INDEX = ((0, 1, 4), (2, 3, 5), (6, 7, 8), (9, 10, 11), (12, 13, 14))


def width(order: int) -> int:
    """Entries of the reference a controller of ``reference_order = order`` gets."""
    return 6 + 3 * (max(int(order), 1) - 1)


def index(axis: int, derivative: int) -> int:
    """Where derivative ``derivative`` (0..4) of ``axis`` (0 elevation, 1 pitch, 2 travel)
    sits in the extended reference."""
    return _INDEX[derivative][axis]


def reference_order(controller: object) -> int:
    """The ``reference_order`` a controller declares (1 if none); ``ValueError`` if bad."""
    order = getattr(controller, "reference_order", 1)
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= MAX_ORDER:
        raise ValueError(f"reference_order must be an integer from 1 to {MAX_ORDER}, got {order!r}")
    return order


# Rest-to-rest transition s(tau), tau in [0, 1]: s(0) = 0, s(1) = 1, derivatives 1..4
# zero at both ends: s = tau^5 (126 - 420 tau + 540 tau^2 - 315 tau^3 + 70 tau^4).
_S = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=np.float64)  # ascending


def _poly_derivatives(tau: float) -> tuple[float, float, float, float, float]:
    """``s(tau)`` and its first four derivatives in tau (closed form, module docstring)."""
    out = []
    c: np.ndarray = _S
    for _ in range(5):
        out.append(float(np.polynomial.polynomial.polyval(tau, c)))
        c = np.polynomial.polynomial.polyder(c)
    return (out[0], out[1], out[2], out[3], out[4])


@dataclass(frozen=True)
class SmoothProfile:
    """Knots ``(t s, value rad)`` per axis joined by rest-to-rest transitions (C4).

    Between consecutive knots ``(t0, v0)``, ``(t1, v1)`` the value is
    ``v0 + (v1 - v0) s((t - t0) / (t1 - t0))`` with ``s`` of degree 9 (module docstring):
    it starts and ends at rest, so every derivative up to the 4th is continuous. Before
    the first knot the first value holds, after the last the last. Called as ``f(t)`` it
    returns the extended reference (15,) (:func:`width` of order 4).
    """

    knots: tuple[tuple[str, tuple[tuple[float, float], ...]], ...]

    @classmethod
    def from_degrees(cls, axes: Mapping[str, Sequence[Sequence[float]]]) -> SmoothProfile:
        from heli_mj.tasks.reference import AXES

        out = []
        for axis, knots in axes.items():
            if axis not in AXES:
                raise ValueError(f"unknown axis {axis!r}; expected one of {', '.join(AXES)}")
            pts = tuple((float(t), math.radians(float(v))) for t, v in knots)
            if not pts or any(b[0] <= a[0] for a, b in zip(pts, pts[1:], strict=False)):
                raise ValueError(f"{axis}: knots need strictly increasing times")
            out.append((axis, pts))
        return cls(tuple(out))

    def __call__(self, t: float) -> np.ndarray:
        from heli_mj.tasks.reference import AXES

        r = np.zeros(width(MAX_ORDER))
        for axis, knots in self.knots:
            a = AXES.index(axis)
            d: tuple[float, ...] = (knots[0][1], 0.0, 0.0, 0.0, 0.0)
            if t >= knots[-1][0]:
                d = (knots[-1][1], 0.0, 0.0, 0.0, 0.0)
            else:
                for (t0, v0), (t1, v1) in zip(knots, knots[1:], strict=False):
                    if t0 <= t < t1:
                        T = t1 - t0
                        s = _poly_derivatives((t - t0) / T)
                        d = (v0 + (v1 - v0) * s[0], *((v1 - v0) * s[k] / T**k for k in range(1, 5)))
                        break
            for k in range(5):
                r[index(a, k)] = d[k]
        return r


ReferenceFunction = Callable[[float], np.ndarray]


def as_reference_function(reference: object) -> ReferenceFunction:
    """``reference`` checked as a callable ``f(t) -> (6,) or (15,)`` (``ValueError`` if not)."""
    if not callable(reference):
        raise ValueError(
            f"reference: expected a Reference or a callable f(t), got {type(reference).__name__}"
        )
    probe = np.asarray(reference(0.0), dtype=np.float64)
    if probe.shape not in ((6,), (width(MAX_ORDER),)):
        raise ValueError(
            f"reference: f(0) has shape {probe.shape}; expected (6,) or "
            f"({width(MAX_ORDER)},) (docs/controllers.md, 'The reference')"
        )
    return reference


__all__ = [
    "MAX_ORDER",
    "ReferenceFunction",
    "SmoothProfile",
    "as_reference_function",
    "index",
    "reference_order",
    "width",
]
