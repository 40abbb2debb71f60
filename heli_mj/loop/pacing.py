"""Real-time pacing: hold the loop to the wall clock (``--realtime [FACTOR]``).

For a controller on real hardware or in another process that expects time to pass as
it does on the rig, or a person watching the live view, :class:`Pacer` holds the
simulated time ``t`` to ``FACTOR`` times the wall-clock time since the run started: the
loop runs in blocks of about :data:`GRANULARITY_S` of simulated time and sleeps after
each block until the wall clock has caught up. A block that ends later than its
deadline by more than one control period (scaled by the factor) is an *overrun*: the
simulation could not keep up (a slow controller, a loaded machine). The numbers of the
run do not depend on the pacing (nothing is skipped or dropped, the loop only waits),
so a paced run equals an unpaced one to the last bit; ``metrics.json`` gets
``realtime_factor``, ``realtime_blocks``, ``realtime_overruns`` and
``realtime_max_lag_s`` (the largest delay behind the wall clock, s).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

#: Simulated time per paced block, s: small enough to look smooth, large enough that
#: the sleep's own jitter (about 0.1 ms on Linux) is a small part of it.
GRANULARITY_S = 0.01
MAX_FACTOR = 1000.0


class Pacer:
    """Paces a loop to ``factor`` x real time (``factor`` 1: real time; 2: twice as fast).

    Args:
        factor: simulated seconds per wall-clock second, in (0, 1000].
        clock, sleep: the wall clock and the sleep (tests pass fakes).
    """

    def __init__(
        self,
        factor: float = 1.0,
        *,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], Any] = time.sleep,
    ) -> None:
        if (
            isinstance(factor, bool)
            or not isinstance(factor, int | float)
            or not (math.isfinite(factor) and 0.0 < factor <= MAX_FACTOR)
        ):
            raise ValueError(
                f"realtime factor must be a number in (0, {MAX_FACTOR:g}], got {factor!r}"
            )
        self.factor = float(factor)
        self._clock, self._sleep = clock, sleep
        self._t0: float | None = None
        self._Ts = 0.0
        self.blocks = 0
        self.overruns = 0
        self.max_lag_s = 0.0

    def block_size(self, Ts: float) -> int:
        """Control periods per paced block for the period ``Ts`` (s)."""
        return max(1, int(round(GRANULARITY_S / Ts)))

    def start(self, Ts: float) -> None:
        """The run starts now (its period is ``Ts``, s)."""
        self._Ts = float(Ts)
        self._t0 = self._clock()

    def wait(self, rows: int) -> None:
        """After ``rows`` periods: sleep until the wall clock reaches their simulated time."""
        if self._t0 is None:
            raise RuntimeError("Pacer.wait before start")
        self.blocks += 1
        deadline = self._t0 + rows * self._Ts / self.factor
        lag = self._clock() - deadline
        if lag < 0.0:
            self._sleep(-lag)
            return
        self.max_lag_s = max(self.max_lag_s, lag)
        if lag > self._Ts / self.factor:
            self.overruns += 1

    def metrics(self) -> dict[str, float | int]:
        """The ``metrics.json`` keys of the pacing."""
        return {
            "realtime_factor": self.factor,
            "realtime_blocks": self.blocks,
            "realtime_overruns": self.overruns,
            "realtime_max_lag_s": self.max_lag_s,
        }
