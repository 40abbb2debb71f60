"""What every plant shares: the divergence rules and the interface the loop uses.

A plant advances by one control period at a time with the actuator input ``v``
held (zero-order hold). ``v = u0 + fa`` is the command after the fault; the plant
saturates it itself (the analytic plant with ``sat``, MuJoCo through ``ctrlrange``).
Its state is ``x = [eps, p, eps', p', lambda, lambda']`` (rad, rad/s).

Each plant hands the loop (:mod:`heli_mj.loop`) what one period needs through
:meth:`Plant.kernel` (a :class:`PlantKernel` of arrays), and declares the signals it
records each period in ``extra_signals``. The Python methods ``reset``/``step`` run
the very same compiled period function, one period at a time (environments, tests).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from heli_mj_controllers._jit import jit

#: The analytic plant's nominal RK4 step (s): its default, and the largest step
#: :func:`heli_mj.settings.analytic_step` picks. (The MuJoCo rig's is the MJCF's own,
#: :func:`heli_mj.plants.rig.mjcf_timestep`.)
ANALYTIC_STEP_S = 1e-3


def largest_step(period: float, at_most: float) -> float:
    """The largest step <= ``at_most`` that divides ``period`` into whole steps (s)."""
    return period / math.ceil(period / at_most - 1e-9)


def steps_per_period(period: float, step: float, what: str = "plant") -> int:
    """The whole number of plant steps of ``step`` s in a control period of ``period`` s:
    the one rule of step consistency (settings, both plants); ``ValueError`` naming both
    if ``period`` is not such a whole number (or ``step`` is not positive)."""
    ratio = period / step if step > 0 else 0.0  # step <= 0 (or NaN): refused below
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError(
            f"control period {period} s must be a whole number of {what} steps of {step} s"
        )
    return int(round(ratio))


RATE_LIMIT = 100.0  # rad/s: beyond this a run is declared diverged (runaway)
#: Travel, the axis without stops, runs away at a lower rate or after a few turns: an arm
#: turning at 2 turns/s (720 deg/s), or 3 whole turns (1080 deg) away from travel 0,
#: is a controller that lost travel (e.g. a travel loop of the wrong sign: an outside PID
#: spun the rig 2207 deg in 20 s), never a task. The paper's runs stay within 20 deg and
#: 0.1 rad/s, the lab profile within 60 deg and 6 deg/s: the thresholds sit 18 to 120 times
#: beyond them, so no paper or built-in result changes.
TRAVEL_TURNS_LIMIT = 3.0  # turns: |lambda| > 3 * 2 pi rad is a runaway
TRAVEL_RATE_LIMIT = 4.0 * math.pi  # rad/s (2 turns/s): |lambda'| beyond it is a runaway

#: Divergence codes of the plants' period functions and :func:`divergence_code`.
STATE_NOT_FINITE, RATE_RUNAWAY, ANGLE_RUNAWAY, CONTROL_NOT_FINITE, TRAVEL_RUNAWAY = 1, 2, 3, 4, 5
TRAVEL_TURNS = 6
MUJOCO_WARNING = 10  # + the mjtWarning index


def divergence_reason(code: int) -> str | None:
    """The one-line reason of a divergence code (None for 0: the run is sane)."""
    if code == 0:
        return None
    if code >= MUJOCO_WARNING:
        import mujoco

        try:
            name = mujoco.mjtWarning(code - MUJOCO_WARNING).name
        except ValueError:
            name = f"#{code - MUJOCO_WARNING}"
        return f"MuJoCo warning {name}"
    return {
        STATE_NOT_FINITE: "state is not finite",
        RATE_RUNAWAY: f"runaway: a rate exceeded {RATE_LIMIT} rad/s",
        ANGLE_RUNAWAY: "runaway: an angle exceeded pi",
        CONTROL_NOT_FINITE: "controller output is not finite",
        TRAVEL_RUNAWAY: f"runaway: travel rate exceeded {TRAVEL_RATE_LIMIT:.4g} rad/s "
        f"({TRAVEL_RATE_LIMIT / (2 * math.pi):g} turns/s)",
        TRAVEL_TURNS: f"runaway: travel exceeded {TRAVEL_TURNS_LIMIT:g} turns "
        f"({360 * TRAVEL_TURNS_LIMIT:g} deg)",
    }.get(code, f"diverged (code {code})")


@jit
def divergence_code(x: np.ndarray, u0a: float, u0b: float, stops: bool, travel: bool = True) -> int:
    """0 while the run is sane, else a divergence code (see :func:`divergence_reason`).

    ``x`` is the state (4 or 6 entries); without stops, an angle beyond pi is a runaway
    too. ``u0a``, ``u0b``: the controller's output this period; a non-finite output is
    the cause (and is reported) before the non-finite state it leads to. ``travel``: the
    travel runaway rules apply (False for a controller that leaves travel free in a task
    without a travel reference, as the paper's designs do: there travel may spin).
    """
    if not (math.isfinite(u0a) and math.isfinite(u0b)):
        return CONTROL_NOT_FINITE
    for i in range(4):
        if not math.isfinite(x[i]):
            return STATE_NOT_FINITE
    if abs(x[2]) > RATE_LIMIT or abs(x[3]) > RATE_LIMIT:
        return RATE_RUNAWAY
    if (not stops) and (abs(x[0]) > math.pi or abs(x[1]) > math.pi):
        return ANGLE_RUNAWAY
    if x.shape[0] > 5 and travel:
        if not (math.isfinite(x[4]) and abs(x[5]) <= TRAVEL_RATE_LIMIT):
            return TRAVEL_RUNAWAY
        if abs(x[4]) > TRAVEL_TURNS_LIMIT * 2.0 * math.pi:
            return TRAVEL_TURNS
    return 0


@dataclass
class PlantKernel:
    """What the compiled period function of a plant reads and writes (all arrays).

    ``pf``: float parameters; ``x``: the state (6,), updated each period. A MuJoCo
    plant adds the views of ``MjData`` the period touches, its warning counters and
    indices (``mj``), and the addresses of ``mj_step``, the model and the data
    (``addresses``); the analytic plant passes placeholders of the same types.
    """

    is_mujoco: bool
    pf: np.ndarray
    x: np.ndarray
    stops: bool
    mj: tuple
    addresses: tuple[int, int, int] = (0, 0, 0)


class Plant(Protocol):
    """What the loop and the environments use of a plant (the analytic and the MuJoCo
    plant are both one; mypy checks it where they are built)."""

    @property
    def name(self) -> str:
        """``"analytic"`` or ``"mujoco"``."""
        ...

    @property
    def dt_control(self) -> float:
        """The control period, s."""
        ...

    @property
    def extra_signals(self) -> Mapping[str, tuple[int, ...]]:
        """Name -> trailing shape of the signals it records each period."""
        ...

    def reset(self, x0: np.ndarray) -> None:
        """Start at ``x0`` (4 or 6 entries; travel 0 if absent), t = 0."""
        ...

    def state(self) -> np.ndarray:
        """The true state (6,) now."""
        ...

    def kernel(self) -> PlantKernel:
        """The arrays the loop's period function uses (valid until the next reset)."""
        ...

    def step(self, t: float, v: np.ndarray) -> None:
        """Advance one control period with ``v`` held (the loop's own period function)."""
        ...

    def contact(self) -> np.ndarray:
        """Bool (2,): elevation / pitch at a stop now (before the first period: at reset)."""
        ...


def full_state(x0: np.ndarray) -> np.ndarray:
    """``x0`` as a 6-state: ``[eps, p, eps', p']`` gets travel 0 at rest."""
    x0 = np.asarray(x0, dtype=np.float64).ravel()
    if x0.shape == (4,):
        return np.concatenate([x0, np.zeros(2)])
    if x0.shape == (6,):
        return x0.copy()
    raise ValueError(
        f"x0: expected 4 or 6 values [eps, p, eps', p'(, lambda, lambda')], found {x0.shape[0]}"
    )
