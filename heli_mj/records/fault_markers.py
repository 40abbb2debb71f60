"""Fault markers of a run's figures: the moments where a motor's fault state changes.

From the run's scenario (:func:`fault_markers`: onsets, switches, ends, by the rule of
:mod:`heli_mj.records.fault_state`) or, without one, from where the recorded fault becomes
nonzero and zero again (:func:`markers_from_faults`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from heli_mj.records.trajectory import MOTORS, Trajectory

if TYPE_CHECKING:
    from heli_mj_controllers.faults import Scenario

__all__ = ["FaultMarker", "fault_markers", "markers_from_faults", "run_markers"]


@dataclass(frozen=True)
class FaultMarker:
    """A moment where the fault state of one or more motors changes.

    Attributes:
        t: Time, s.
        kind: ``"onset"`` (a healthy motor becomes faulty), ``"switch"`` (a faulty
            motor's fault changes: one component ends or starts while another is
            active) or ``"end"`` (a faulty motor becomes healthy).
        motors: The motors concerned, ``("front",)``, ``("back",)`` or both.
    """

    t: float
    kind: str
    motors: tuple[str, ...]

    @property
    def label(self) -> str:
        return f"fault {self.kind}"


def _group(events: list[tuple[float, str, int]]) -> list[FaultMarker]:
    """``(t, kind, motor)`` events -> markers, one per time and kind, motors in order."""
    grouped: dict[tuple[float, str], set[int]] = {}
    for t, kind, motor in events:
        grouped.setdefault((round(t, 9), kind), set()).add(motor)
    order = {"end": 0, "switch": 1, "onset": 2}
    return [
        FaultMarker(t, kind, tuple(MOTORS[m] for m in sorted(motors)))
        for (t, kind), motors in sorted(grouped.items(), key=lambda kv: (kv[0][0], order[kv[0][1]]))
    ]


def fault_markers(scenario: Scenario, t_end: float = math.inf) -> list[FaultMarker]:
    """Onsets, switches and ends of the scenario's faults before ``t_end``.

    A boundary of a component (its onset, or a finite end) on a motor is an onset if
    the motor was healthy just before and is faulty from then on, an end if the
    reverse, and a switch if it is faulty on both sides (case 2's front fault turns
    from a drift into an oscillation at 10 s). Boundaries at or after ``t_end`` (the
    end of the run) are left out.
    """
    events = []
    for m in range(len(MOTORS)):
        comps = [c for c in scenario.components if c.motor == m]
        times = sorted({c.onset for c in comps} | {c.end for c in comps if math.isfinite(c.end)})
        for b in times:
            if b >= t_end:
                continue
            before = any(c.onset < b <= c.end for c in comps)
            after = any(c.onset <= b < c.end for c in comps)
            if after and not before:
                events.append((b, "onset", m))
            elif before and not after:
                events.append((b, "end", m))
            elif before and after:
                events.append((b, "switch", m))
    return _group(events)


def markers_from_faults(
    t: np.ndarray, fa: np.ndarray, tol: float = 1e-9, min_gap_s: float = 0.1
) -> list[FaultMarker]:
    """Onsets and ends of a recorded actuator fault ``fa`` (n, 2): where ``|fa| > tol``
    starts and stops.

    A fault that only touches zero (case 3's back fault ``sin(t/2) + sin(t)/2`` has a
    double zero at ``2 pi``) is not ended: healthy stretches shorter than ``min_gap_s``
    between faulty ones are taken as faulty. Without the scenario a switch (one fault
    turning into another) cannot be told from the fault's own course, so there are none.
    """
    events = []
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    short = max(1, int(round(min_gap_s / dt))) if dt > 0 else 1
    for m in range(fa.shape[1]):
        active = np.abs(np.nan_to_num(fa[:, m])) > tol
        change = np.flatnonzero(np.diff(active.astype(np.int8))) + 1
        bounds = [0, *change.tolist(), active.size]
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            if not active[a] and a > 0 and b < active.size and b - a < short:
                active[a:b] = True  # a brief touch of zero inside a fault
        change = np.flatnonzero(np.diff(active.astype(np.int8))) + 1
        if active.size and active[0]:
            events.append((float(t[0]), "onset", m))
        for k in change:
            events.append((float(t[k]), "onset" if active[k] else "end", m))
    return _group(events)


def run_markers(traj: Trajectory, scenario: Scenario | None) -> list[FaultMarker]:
    """The markers of ``traj``: from ``scenario`` up to the run's end, else from its recorded fault."""
    if scenario is not None:
        t_end = float(traj.t[-1] + (traj.dt if traj.n > 1 else 0.0))
        return fault_markers(scenario, t_end)
    return markers_from_faults(traj.t, traj.fa)
