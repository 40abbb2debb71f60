"""A row of ``heli-mj bench``'s table and the one timing rule its rows use (best of
``repeat``: the least disturbed run on a shared machine)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass
class Row:
    """One row: its wall time (s) for ``sim_s`` simulated seconds, and the ``ratio`` its
    ``target`` reads (against a reference measured in the same run)."""

    name: str
    wall_s: float
    sim_s: float = 0.0
    note: str = ""
    ratio: float | None = None  # the figure a target reads
    target: tuple[str, float] | None = None  # (">=" or "<=", value)

    @property
    def rtf(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 and self.sim_s else float("nan")

    @property
    def met(self) -> bool | None:
        if self.target is None or self.ratio is None:
            return None
        op, value = self.target
        return self.ratio >= value if op == ">=" else self.ratio <= value


def best(fn: Callable[[], Any], repeat: int) -> float:
    """The least wall time (s) of ``repeat`` calls of ``fn``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)
