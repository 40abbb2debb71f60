"""The events of a run, as ``(t, level, text)`` lines for the MCAP ``/log`` topic.

:func:`run_events` reads a finished (or interrupted) :class:`~heli_mj.records.trajectory.Trajectory`
and its fault :class:`~heli_mj_controllers.faults.Scenario` and returns, sorted by time:

==================  =======================================================  =========
event               when                                                     level
==================  =======================================================  =========
fault on / off      each component's ``onset`` and ``end`` (within the run)   warning /
                                                                             info
stop contact        first and one-past-last row of each run of ``contact``   warning /
                    (elevation, pitch)                                       info
saturation          each run of rows with ``|u_i| >= u_max`` (motor ``i``)   warning /
                                                                             info
command limited     each run of rows where the command path changed the      info
                    controller's output (``u_ctrl_i != u0_i``)
==================  =======================================================  =========

An episode is a maximal run of consecutive rows where the condition holds. It starts at
the time of its first row and ends at the time of the first row after it. An episode
still going at the last row has no end event. ``|u| >= u_max - 1e-9`` is the saturation
test of :mod:`heli_mj.records.metrics` (``sat_fraction``). A chattering controller can
saturate thousands of times, so at most ``max_episodes`` episodes per kind and motor are
listed, followed by one line with the total count and the fraction of the run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .trajectory import MOTORS, Trajectory

__all__ = ["AXES", "episodes", "run_events"]

AXES = ("elevation", "pitch")
"""Names of the two ``contact`` columns (mechanical stops)."""
_COMMAND_TOL = 1e-9  # V: below this the command path did not change the command
_SAT_TOL = 1e-9  # V: as heli_mj.records.metrics


def episodes(flag: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True in ``flag`` (n,) as ``(first row, one past the last row)``."""
    f = np.asarray(flag, dtype=bool).reshape(-1)
    edges = np.diff(np.concatenate([[False], f, [False]]).astype(np.int8))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _episode_events(
    t: np.ndarray,
    flag: np.ndarray,
    start_text: str,
    end_text: str,
    start_level: str,
    end_level: str,
    what: str,
    max_episodes: int,
) -> list[tuple[float, str, str]]:
    n = len(t)
    eps = episodes(flag)
    out: list[tuple[float, str, str]] = []
    for first, stop in eps[:max_episodes]:
        out.append((float(t[first]), start_level, start_text))
        if stop < n:
            duration = float(t[stop] - t[first])
            out.append((float(t[stop]), end_level, f"{end_text} (after {duration:.3f} s)"))
    if len(eps) > max_episodes:
        share = np.count_nonzero(flag) / n
        first = eps[max_episodes][0]
        out.append(
            (
                float(t[first]),
                "info",
                f"{what}: {len(eps)} episodes in all ({100 * share:.1f} % of the run); "
                f"only the first {max_episodes} are listed",
            )
        )
    return out


def _fault_text(component: Any) -> str:
    kind = component.kind
    if kind == "drift":
        detail = "coeffs " + ", ".join(f"{c:g}" for c in component.coeffs)
    elif kind == "oscillation":
        detail = (
            f"amplitude {component.amplitude:g} V, omega {component.omega:g} rad/s, "
            f"offset {component.offset:g} V"
        )
    elif kind == "stuck":
        detail = f"stuck at {component.value:g} V"
    else:
        detail = f"effectiveness {component.effectiveness:g}"
    return f"{kind} ({detail})"


def run_events(
    traj: Trajectory, scenario: Any = None, u_max: float | None = None, *, max_episodes: int = 20
) -> list[tuple[float, str, str]]:
    """The run's events (module docstring), sorted by time.

    Args:
        traj: The run's record (``t``, ``contact``, ``u``, ``u_ctrl``, ``u0``).
        scenario: The fault scenario (``components`` with ``motor``, ``kind``, ``onset``,
            ``end``); ``None`` for no fault events.
        u_max: Voltage limit, V; ``None`` for no saturation events.
        max_episodes: Episodes listed per kind and motor (or axis).

    Returns:
        ``[(t, level, text)]``, level ``"info"`` or ``"warning"``.
    """
    n = traj.n
    if n == 0:
        return []
    t = np.asarray(traj.t, dtype=float)
    t_end = float(t[-1])
    events: list[tuple[float, str, str]] = []
    for c in getattr(scenario, "components", ()) or ():
        motor = MOTORS[int(c.motor)]
        if c.onset <= t_end:
            events.append((float(c.onset), "warning", f"fault on: {motor} motor, {_fault_text(c)}"))
        if math.isfinite(c.end) and c.end <= t_end:
            events.append((float(c.end), "info", f"fault off: {motor} motor, {c.kind}"))
    contact = np.asarray(traj.contact, dtype=bool).reshape(n, 2)
    for i, axis in enumerate(AXES):
        events += _episode_events(
            t,
            contact[:, i],
            f"{axis} at its stop",
            f"{axis} off its stop",
            "warning",
            "info",
            f"{axis} stop contact",
            max_episodes,
        )
    if u_max is not None:
        u = np.asarray(traj.u, dtype=float).reshape(n, 2)
        with np.errstate(invalid="ignore"):
            at_limit = np.abs(u) >= u_max - _SAT_TOL
        for i, motor in enumerate(MOTORS):
            events += _episode_events(
                t,
                at_limit[:, i],
                f"{motor} motor saturated (|u| = {u_max:g} V)",
                f"{motor} motor out of saturation",
                "warning",
                "info",
                f"{motor} motor saturation",
                max_episodes,
            )
    u_ctrl = np.asarray(traj.u_ctrl, dtype=float).reshape(n, 2)
    u0 = np.asarray(traj.u0, dtype=float).reshape(n, 2)
    with np.errstate(invalid="ignore"):
        limited = np.abs(u_ctrl - u0) > _COMMAND_TOL  # NaN (no record) is not a change
    for i, motor in enumerate(MOTORS):
        events += _episode_events(
            t,
            limited[:, i],
            f"{motor} command changed by the command path",
            f"{motor} command passed unchanged again",
            "info",
            "info",
            f"{motor} command limited",
            max_episodes,
        )
    # stable sort: at equal times, faults first, then stops, saturation, command path
    return sorted(events, key=lambda e: e[0])
