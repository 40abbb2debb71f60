"""When a motor counts as faulty: one rule for plots, the paper's figures and the video.

A motor is faulty while a fault component of the run's scenario acts on it: from the
component's ``onset`` (included) to its ``end`` (excluded), whatever the fault's value at
that moment. Case 3's faults start at 0 s with the value 0 (a drift from 0, a sine), so a
rule read off the recorded value put the onset at the first nonzero row (``0.001 s``) and
the video said "no fault" at ``t = 0`` while the run plots said ``0 s``. Only without a
scenario is the recorded fault read (``heli_mj.records.fault_markers.markers_from_faults``).
"""

from __future__ import annotations

from typing import Any

from heli_mj.records.trajectory import MOTORS


def fault_episodes(scenario: Any) -> dict[str, list[tuple[float, float]]]:
    """Per motor, the intervals ``[start, end)`` in which some fault component is active.

    Overlapping or touching components of one motor make one episode.

    Args:
        scenario: A :class:`heli_mj_controllers.faults.Scenario` (anything with ``components``
            having ``motor``, ``onset`` and ``end``).
    """
    out: dict[str, list[tuple[float, float]]] = {name: [] for name in MOTORS}
    for m, name in enumerate(MOTORS):
        spans = sorted((c.onset, c.end) for c in scenario.components if c.motor == m)
        for start, end in spans:
            if out[name] and start <= out[name][-1][1]:
                out[name][-1] = (out[name][-1][0], max(out[name][-1][1], end))
            else:
                out[name].append((start, end))
    return out


def faulty_at(scenario: Any, t: float) -> tuple[bool, ...]:
    """Per motor (front, back): is a fault component of ``scenario`` active at ``t``?"""
    episodes = fault_episodes(scenario)
    return tuple(any(a <= t < b for a, b in episodes[name]) for name in MOTORS)
