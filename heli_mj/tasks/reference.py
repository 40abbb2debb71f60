"""Reference profiles: piecewise-linear commands for elevation, pitch and travel.

A profile is a list of knots ``(t_i, value_i)`` per axis; between knots the
reference is linear, with the slope as its rate; two knots at the same time make a
step. Before the first knot the reference holds the first value, after the last the
last value (rate 0). The evaluation :func:`reference_at` reads a (K, 5) table of
segments ``[axis, t0, t1, v0, v1]`` (axis 0 elevation, 1 pitch, 2 travel; angles in
rad) and writes ``r = [eps_r, p_r, eps_r', p_r', lambda_r, lambda_r']`` in the order
of the state. An empty table is the paper's regulation task (``r = 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_mj_controllers._jit import jit

AXES = ("elevation", "pitch", "travel")
_VALUE = (0, 1, 4)  # r index of each axis' value; its rate sits at _RATE
_RATE = (2, 3, 5)


@jit
def reference_at(t: float, table: np.ndarray, r: np.ndarray) -> None:
    """The reference at time ``t`` into ``r`` (6,) (see the module docstring)."""
    for i in range(6):
        r[i] = 0.0
    for axis in range(3):
        vi = 0 if axis == 0 else (1 if axis == 1 else 4)
        ri = 2 if axis == 0 else (3 if axis == 1 else 5)
        seen = False
        for j in range(table.shape[0]):
            if int(table[j, 0]) != axis:
                continue
            t0, t1, v0, v1 = table[j, 1], table[j, 2], table[j, 3], table[j, 4]
            if t < t0:
                if not seen:
                    r[vi] = v0  # before the first knot: hold the first value
                break  # in a gap between segments: the previous end value holds
            seen = True
            if t < t1:
                slope = (v1 - v0) / (t1 - t0)
                r[vi] = v0 + slope * (t - t0)
                r[ri] = slope
                break
            r[vi] = v1  # past this segment: its end value, until a later one applies
            r[ri] = 0.0


def empty_table() -> np.ndarray:
    return np.zeros((0, 5))


def reference_value(fn: Any, t: float) -> np.ndarray:
    """A Python reference's value ``fn(t)`` as a float array, checked: 6 numbers (values
    and rates) or 15 (up to the 4th derivative, :mod:`heli_mj.tasks.derivatives`), all
    finite; ``ValueError`` (one line) otherwise."""
    v = np.asarray(fn(t), dtype=np.float64)
    if v.shape not in ((6,), (15,)) or not np.all(np.isfinite(v)):
        raise ValueError(
            f"reference: f({t:.4f}) must be 6 or 15 finite numbers, got shape {v.shape}"
        )
    return v


def sampled(fn: Any, Ts: float, n: int) -> np.ndarray:
    """A Python reference ``fn(t) -> (6,) or (15,)`` (docs/controllers.md, "The reference")
    sampled at the ``n`` periods ``t_k = k Ts``, ``k = 0 .. n - 1``: an (n, 6) array that the
    compiled loop reads row by row (:func:`heli_mj.loop.kernel.observe`), so a callable
    reference runs in an environment's compiled step. Entries beyond the 6th (higher
    derivatives) are not kept: an environment observes ``r`` alone. ``ValueError`` (one
    line) for a value that is not 6 or 15 finite numbers."""
    out = np.empty((n, 6))
    for k in range(n):
        out[k] = reference_value(fn, k * Ts)[:6]
    return out


@dataclass(frozen=True)
class Reference:
    """A piecewise-linear reference: knots ``(t s, value rad)`` per axis (module docstring).

    ``profile``: the built-in profile it is, if any (written back by name).
    """

    knots: tuple[tuple[str, tuple[tuple[float, float], ...]], ...]
    profile: str | None = None

    @classmethod
    def from_degrees(
        cls, axes: dict[str, list[list[float]]], profile: str | None = None
    ) -> Reference:
        return cls(
            tuple(
                (axis, tuple((float(t), math.radians(v)) for t, v in knots))
                for axis, knots in axes.items()
            ),
            profile,
        )

    def has_axis(self, axis: str) -> bool:
        return any(a == axis for a, _ in self.knots)

    def table(self) -> np.ndarray:
        """The (K, 5) segment table of :func:`reference_at` (steps have no segment)."""
        rows = []
        for axis, knots in self.knots:
            a = AXES.index(axis)
            if len(knots) == 1:
                t, v = knots[0]
                rows.append((a, t, t + 1.0, v, v))
            for (t0, v0), (t1, v1) in zip(knots, knots[1:], strict=False):
                if t1 > t0:
                    rows.append((a, t0, t1, v0, v1))
            # after the last knot its value holds (reference_at), also across a final step
            t_end, v_end = knots[-1]
            if len(knots) > 1 and knots[-2][0] == t_end:
                rows.append((a, t_end, t_end + 1.0, v_end, v_end))
        return np.array(rows, dtype=np.float64).reshape(-1, 5)

    def at(self, t: float) -> np.ndarray:
        """``r(t)`` (6,) in the order of the state."""
        r = np.zeros(6)
        reference_at(float(t), self.table(), r)
        return r

    def to_dict(self) -> dict[str, object]:
        if self.profile is not None:
            return {"profile": self.profile}
        return {
            f"{axis}_deg": [[t, math.degrees(v)] for t, v in knots] for axis, knots in self.knots
        }


# The lab profile: what a 3-DOF helicopter lab handout asks of the controller in a minute
# (docs/tracking.md): hold level, step elevation up by 10 deg, turn the helicopter 60 deg
# in travel with a 6 deg/s ramp, hold, come back, step down.
_PROFILES: dict[str, dict[str, list[list[float]]]] = {
    "lab": {
        "elevation": [[0, 0], [10, 0], [10, 10], [45, 10], [45, 0], [60, 0]],
        "travel": [[0, 0], [15, 0], [25, 60], [35, 60], [45, 0], [60, 0]],
    },
}


def builtin_profiles() -> tuple[str, ...]:
    return tuple(_PROFILES)


def builtin_profile(name: str) -> Reference:
    """A built-in reference profile (``lab``)."""
    return Reference.from_degrees(_PROFILES[name], profile=name)
