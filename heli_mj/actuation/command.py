r"""The command path: from the controller's output to the command the fault acts on.

A real controller's output goes through a computation delay, a DAC and an amplifier
before the motors; each can bound or reshape it. Per control period ``k``, from the
controller's output ``u_ctrl[k]`` (2,):

1. computation delay of ``delay_periods`` whole periods: ``w[k] = u_ctrl[k - d]``
   (0 V before the first computed command arrives);
2. command limit (DAC range times amplifier gain): ``clip(w, -limit, limit)``;
3. slew-rate limit: ``u0[k]`` moves from ``u0[k-1]`` (0 V before the run) by at most
   ``slew Ts`` volts.

``u0`` is then the command: the actuator fault adds to it and the plant saturates the
sum at ``u_max`` (Section 2), as without a command path. The paper has no command
path (``u0 = u_ctrl``, unbounded): :data:`PAPER`, the default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heli_mj_controllers._jit import jit

MC_LIMIT, MC_SLEW, MC_DELAY, MC_TS, MC_LEN = 0, 1, 2, 3, 4
MS_LAST, MS_STARTED, MS_LINE = 0, 2, 3


@dataclass(frozen=True)
class CommandPath:
    """Delay, limit and slew of the command (see the module docstring).

    Attributes:
        limit_V: Largest command magnitude, V (``inf``: none, the paper).
        slew_V_per_s: Largest rate of change of the command, V/s (``inf``: none).
        delay_periods: Computation delay in whole control periods.
    """

    limit_V: float = math.inf
    slew_V_per_s: float = math.inf
    delay_periods: int = 0

    def constants(self, Ts: float) -> np.ndarray:
        c = np.zeros(MC_LEN)
        c[MC_LIMIT], c[MC_SLEW], c[MC_DELAY], c[MC_TS] = (
            self.limit_V,
            self.slew_V_per_s,
            self.delay_periods,
            Ts,
        )
        return c

    def state_size(self) -> int:
        return MS_LINE + 2 * (self.delay_periods + 1)


PAPER = CommandPath()


@jit
def limit(u: float, bound: float) -> float:
    """``clip(u, -bound, bound)``; an infinite bound returns ``u`` itself."""
    if u > bound:
        return bound
    if u < -bound:
        return -bound
    return u


@jit
def slew(u: float, last: float, max_step: float) -> float:
    """``u`` moved from ``last`` by at most ``max_step``."""
    if u > last + max_step:
        return last + max_step
    if u < last - max_step:
        return last - max_step
    return u


@jit
def command(k: int, u_ctrl: np.ndarray, c: np.ndarray, st: np.ndarray, u0_out: np.ndarray) -> None:
    """The command ``u0[k]`` (2,) from the controller's output, into ``u0_out``."""
    delay = int(c[MC_DELAY])
    bound = c[MC_LIMIT]
    if delay == 0:
        w0 = u_ctrl[0]
        w1 = u_ctrl[1]
    else:
        slots = delay + 1
        st[MS_LINE + 2 * (k % slots)] = u_ctrl[0]
        st[MS_LINE + 2 * (k % slots) + 1] = u_ctrl[1]
        if k < delay:
            w0 = 0.0
            w1 = 0.0
        else:
            src = MS_LINE + 2 * ((k + 1) % slots)
            w0 = st[src]
            w1 = st[src + 1]
    if not math.isinf(bound):
        w0 = limit(w0, bound)
        w1 = limit(w1, bound)
    rate = c[MC_SLEW]
    if not math.isinf(rate):
        step = rate * c[MC_TS]
        w0 = slew(w0, st[MS_LAST], step)
        w1 = slew(w1, st[MS_LAST + 1], step)
    st[MS_LAST] = w0
    st[MS_LAST + 1] = w1
    u0_out[0] = w0
    u0_out[1] = w1
