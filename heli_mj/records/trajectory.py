"""The record of one closed-loop run: one row per control period.

Every array has the control-period count ``n`` as its first dimension. Angles are
in rad, rates in rad/s, inputs and faults in V. Row ``k`` holds the signals at
``t[k] = k * dt_control``:

=============  =====  ================================================================
signal         shape  meaning
=============  =====  ================================================================
``x``          (6,)   true state ``[eps, p, eps', p', lambda, lambda']`` at ``t[k]``
                      (elevation, pitch, their rates, travel, travel rate)
``y``          (6,)   the measurement the controller saw (the sensor chain's output),
                      same order
``r``          (6,)   the reference, same order (zero for the paper's regulation task)
``u_ctrl``     (2,)   the controller's output ``[front, back]``
``u0``         (2,)   the command after the command path (DAC limit, slew, delay);
                      equal to ``u_ctrl`` without one (the paper's setting)
``v``          (2,)   the actuator input ``u0 + fa`` (the fault acts after the command)
``u``          (2,)   the applied input ``sat(v)``, held over ``[t[k], t[k+1])``
``contact``    (2,)   bool: elevation / pitch at a mechanical stop during the period
=============  =====  ================================================================

``fa = v - u0`` (the actuator fault) and ``f0 = u - u0`` (the composite fault of
eqs. (2)/(4)) are derived. ``signals`` holds the controller's named internal signals
(the FE/FTC designs: ``xhat`` (4,), ``fhat`` (2,), ``s`` (2,), ``eta_hat`` ()), ``extra``
the plant's (the MuJoCo rig: ``actuator_force`` (2,) N and ``limit_force`` (2,) N m,
read at the end of each period), and ``x_final`` the state after the last period.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

STATE = ("elevation", "pitch", "elevation_rate", "pitch_rate", "travel", "travel_rate")
"""Names of the six entries of ``x``, ``y`` and ``r`` (rad, rad, rad/s, rad/s, rad, rad/s)."""
MOTORS = ("front", "back")

# name -> trailing shape of each recorded float signal, in record-column order
SIGNALS: dict[str, tuple[int, ...]] = {
    "x": (6,),
    "y": (6,),
    "r": (6,),
    "u_ctrl": (2,),
    "u0": (2,),
    "v": (2,),
    "u": (2,),
}


def _size(shape: tuple[int, ...]) -> int:
    return int(np.prod(shape)) if shape else 1


class RecordLayout:
    """Columns of the float record: the core signals, then the controller's, then the plant's.

    Both loops write one row per control period into one ``(n, width)`` array; the
    :class:`Trajectory` of a run is made of column views of it (no copies).
    """

    def __init__(
        self,
        signals: Mapping[str, tuple[int, ...]] | None = None,
        extra: Mapping[str, tuple[int, ...]] | None = None,
    ) -> None:
        self.core: dict[str, tuple[int, tuple[int, ...]]] = {}
        self.signals: dict[str, tuple[int, tuple[int, ...]]] = {}
        self.extra: dict[str, tuple[int, tuple[int, ...]]] = {}
        col = 0
        for group, names in (
            (self.core, SIGNALS),
            (self.signals, signals or {}),
            (self.extra, extra or {}),
        ):
            for name, shape in names.items():
                shape = tuple(int(s) for s in shape)
                group[name] = (col, shape)
                col += _size(shape)
        self.width = col
        self.signal_offset = self.core["u"][0] + 2
        self.signal_width = sum(_size(s) for _, s in self.signals.values())
        self.extra_offset = self.signal_offset + self.signal_width
        self.extra_width = self.width - self.extra_offset

    @staticmethod
    def _view(rec: np.ndarray, start: int, shape: tuple[int, ...]) -> np.ndarray:
        block = rec[:, start : start + _size(shape)]
        return block.reshape(rec.shape[0], *shape) if shape else block[:, 0]

    def trajectory(self, rec: np.ndarray, contact: np.ndarray, n: int, Ts: float) -> Trajectory:
        """Column views of the first ``n`` rows of ``rec`` as a :class:`Trajectory`."""
        rec = rec[:n]

        def core(name: str) -> np.ndarray:
            start, shape = self.core[name]
            return self._view(rec, start, shape)

        return Trajectory(
            t=np.arange(n) * Ts,
            x=core("x"),
            y=core("y"),
            r=core("r"),
            u_ctrl=core("u_ctrl"),
            u0=core("u0"),
            v=core("v"),
            u=core("u"),
            contact=contact[:n],
            signals={k: self._view(rec, s, sh) for k, (s, sh) in self.signals.items()},
            extra={k: self._view(rec, s, sh) for k, (s, sh) in self.extra.items()},
        )


@dataclass
class Trajectory:
    """Arrays of one run (see the module docstring) plus free-form ``meta``."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    r: np.ndarray
    u_ctrl: np.ndarray
    u0: np.ndarray
    v: np.ndarray
    u: np.ndarray
    contact: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    x_final: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))
    meta: dict[str, Any] = field(default_factory=dict)
    diverged: bool = False
    interrupted: bool = False

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if self.n > 1 else float("nan")

    @property
    def fa(self) -> np.ndarray:
        """The actuator fault ``v - u0`` (V)."""
        return self.v - self.u0

    @property
    def f0(self) -> np.ndarray:
        """The composite fault ``u - u0 = sat(u0 + fa) - u0`` of eqs. (2)/(4) (V)."""
        return self.u - self.u0

    def signal(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """The controller signal ``name``, or NaN of ``shape`` per row if it has none."""
        value = self.signals.get(name)
        return value if value is not None else np.full((self.n, *shape), np.nan)

    @property
    def xhat(self) -> np.ndarray:
        """State estimate (n, 4) of an observer-based controller (NaN if it has none)."""
        return self.signal("xhat", (4,))

    @property
    def fhat(self) -> np.ndarray:
        """Fault estimate (n, 2) (NaN if the controller has none)."""
        return self.signal("fhat", (2,))

    @property
    def s(self) -> np.ndarray:
        """Sliding variable (n, 2) (NaN if the controller has none)."""
        return self.signal("s", (2,))

    @property
    def eta_hat(self) -> np.ndarray:
        """Adaptive gain (n,) (NaN if the controller has none)."""
        return self.signal("eta_hat", ())

    @property
    def travel(self) -> np.ndarray:
        """Travel angle (n,), rad."""
        return self.x[:, 4]

    def truncate(self, n: int) -> Trajectory:
        """The first ``n`` rows (a run that diverged or was interrupted)."""
        kw = {name: getattr(self, name)[:n] for name in SIGNALS}
        return Trajectory(
            t=self.t[:n],
            contact=self.contact[:n],
            **kw,
            signals={k: v[:n] for k, v in self.signals.items()},
            extra={k: v[:n] for k, v in self.extra.items()},
            x_final=self.x_final.copy(),
            meta=dict(self.meta),
            diverged=self.diverged,
            interrupted=self.interrupted,
        )

    @classmethod
    def empty(
        cls,
        n: int,
        extra: Mapping[str, tuple[int, ...]] | None = None,
        signals: Mapping[str, tuple[int, ...]] | None = None,
        Ts: float = 1e-3,
    ) -> Trajectory:
        """Preallocated NaN rows (``contact`` False, ``r`` zero), e.g. to build a record by hand."""
        layout = RecordLayout(signals, extra)
        rec = np.full((n, layout.width), np.nan)
        rec[:, layout.core["r"][0] : layout.core["r"][0] + 6] = 0.0
        return layout.trajectory(rec, np.zeros((n, 2), dtype=bool), n, Ts)
