"""Metrics of the tracking task: how well a run follows its reference.

Computed only for runs whose scenario has a reference (the paper's regulation runs keep
exactly the metrics they had). Angles in degrees, times in seconds, inputs in volts:

- ``rms_err_{elevation,pitch,travel}_deg``: RMS of ``x - r`` over the run (pitch
  against the pitch reference the controller tracked, when it reports one as its
  ``pitch_ref`` signal: the travel loop's; else the profile's).
- ``max_abs_err_travel_deg``: the largest travel error.
- ``steps``: one entry per step of the elevation (and pitch) profile: its time, size,
  ``overshoot_pct`` (beyond the new level, in % of the step), and ``settling_s``, the
  time after the step until the error stays within the band ``max(0.5 deg, 5 % of the
  step)`` up to the next step (null if it never does).
- ``time_at_stops_s`` and ``effort_rms_V`` (RMS of the applied inputs, both motors).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from heli_mj.records.trajectory import Trajectory

BAND_DEG = 0.5
BAND_FRACTION = 0.05


def _rms(a: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(a * a))) if a.size else None


def steps_of(reference: Any, axis: str) -> list[tuple[float, float, float]]:
    """``(t, from, to)`` in deg of every step (two knots at one time) of ``axis``."""
    out = []
    for name, knots in reference.knots:
        if name != axis:
            continue
        for (t0, v0), (t1, v1) in zip(knots, knots[1:], strict=False):
            if t1 == t0 and v1 != v0:
                out.append((t0, math.degrees(v0), math.degrees(v1)))
    return out


def step_response(
    t: np.ndarray,
    y_deg: np.ndarray,
    t_step: float,
    level_from: float,
    level_to: float,
    t_next: float,
) -> dict[str, Any]:
    """Overshoot and settling of one step of ``y`` (deg) from ``t_step`` to ``t_next``."""
    size = level_to - level_from
    sel = (t >= t_step) & (t < t_next)
    out: dict[str, Any] = {
        "t_s": t_step,
        "from_deg": level_from,
        "to_deg": level_to,
        "overshoot_pct": None,
        "settling_s": None,
    }
    if not np.any(sel) or size == 0:
        return out
    y = y_deg[sel]
    beyond = (y - level_to) * math.copysign(1.0, size)
    out["overshoot_pct"] = float(max(0.0, beyond.max()) / abs(size) * 100.0)
    band = max(BAND_DEG, BAND_FRACTION * abs(size))
    outside = np.flatnonzero(np.abs(y - level_to) > band)
    ts = t[sel]
    if outside.size == 0:
        out["settling_s"] = 0.0
    elif outside[-1] + 1 < y.size:
        out["settling_s"] = float(ts[outside[-1] + 1] - t_step)
    return out


def tracking_metrics(traj: Trajectory, reference: Any, duration: float) -> dict[str, Any]:
    """The tracking metrics of ``traj`` against ``reference`` (see the module docstring)."""
    t = traj.t
    x = np.degrees(traj.x)
    r = np.degrees(traj.r)
    p_ref = traj.signals.get("pitch_ref")
    pitch_target = np.degrees(p_ref) if p_ref is not None else r[:, 1]
    err = x - r
    out: dict[str, Any] = {
        "rms_err_elevation_deg": _rms(err[:, 0]),
        "rms_err_pitch_deg": _rms(x[:, 1] - pitch_target),
        "rms_err_travel_deg": _rms(err[:, 4]),
        "max_abs_err_travel_deg": float(np.abs(err[:, 4]).max()) if traj.n else None,
        "time_at_stops_s": float(
            np.count_nonzero(np.any(traj.contact, axis=1))
            * float(traj.meta.get("dt_control", traj.dt))
        ),
        "effort_rms_V": _rms(traj.u.ravel()),
        "steps": [],
    }
    for axis, col in (("elevation", 0), ("pitch", 1)):
        steps = steps_of(reference, axis)
        for i, (ts, a, b) in enumerate(steps):
            t_next = steps[i + 1][0] if i + 1 < len(steps) else duration
            entry = step_response(t, x[:, col], ts, a, b, t_next)
            entry["axis"] = axis
            out["steps"].append(entry)
    return out
