"""Composite actuator faults and saturation (Section 2, Remark 1, eq. (6) and Section 6).

The paper models each motor input as ``u_i = sat(u_0i + f_ai)`` (Section 2), with the
composite fault of eq. (2) ``f_0i = sat(u_0i + f_ai) - u_0i``, and, in Remark 1 / eqs.
(3)-(4), stuck and partial loss-of-effectiveness faults ``u_i = sat(theta_i u_0i + u_si)``.
This module implements one actuator model that contains both as special cases.  Per motor
``i`` the actuator input (before saturation) is::

    v_i = theta_i(t) * u_0i + a_i(t)

* ``theta_i`` is the product of the effectiveness factors (each in [0, 1]) of the active
  ``loe`` components, and 0 while any ``stuck`` component is active;
* ``a_i`` is the sum of the active additive components (``drift``, ``oscillation``) and of
  the values of the active ``stuck`` components.

The additive fault of Section 2 is ``f_ai = v_i - u_0i`` (:meth:`Scenario.fa`), the applied
input is ``sat(v_i)`` and the composite fault of eqs. (2)/(4) is ``sat(v_i) - u_0i``
(:meth:`Scenario.f0`).  A component is active for ``onset <= t < end`` and its local time
is ``tau = t - onset``:

=============  ===============================================  ================
kind           contribution                                     parameters
=============  ===============================================  ================
drift          ``c0 + c1 tau + c2 tau^2 + c3 tau^3`` (additive)  ``coeffs`` (1-4)
oscillation    ``A sin(omega tau + phase) + offset`` (additive)  amplitude, omega
                                                                 or freq_hz,
                                                                 phase, offset
stuck          ``value``, and ``theta_i = 0``                    value [V]
loe            multiplies ``theta_i`` by ``effectiveness``       effectiveness
=============  ===============================================  ================

The evaluation itself is :func:`apply_fault_table`, a pure function of a ``(K, 8)`` float
table (:meth:`Scenario.to_array`) written in the subset of Python that ``numba.njit``
compiles; :meth:`Scenario.apply` calls it, so both give the same numbers bit for bit.

Saturation: :func:`sat` is the exact saturation of Section 2 and :func:`satbar` the
differentiable approximation of eq. (6), in :mod:`heli_mj_controllers.saturation` and
re-exported here.

Why one module of about 650 lines: the kind codes, the compiled table evaluation, the
file schema of a ``[[fault]]`` table, :class:`FaultComponent` and :class:`Scenario` are
one concept, a fault scenario, and lean on each other both ways (a component validates
itself as the table entry it would be in a file, a scenario writes the table the
compiled loop evaluates); split, each part would import the others.

The built-in scenarios ``case1``-``case3`` are the three fault cases of Section 6; user
scenarios are TOML files (see ``examples/scenarios``) read by :func:`heli_mj.scenario.load_scenario`,
which validates their ``[[fault]]`` tables with :data:`FaultEntry`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    Field,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    field_validator,
)

from heli_mj_controllers._jit import jit
from heli_mj_controllers.saturation import (
    sat,
    sat_scalar,
    satbar,
    satbar_derivative,
    satbar_scalar,
)
from heli_mj_controllers.validation import FINITE, Finite, Model, Name, one_line

__all__ = [
    "BUILTIN",
    "DRIFT",
    "KINDS",
    "LOE",
    "MOTORS",
    "OSCILLATION",
    "STUCK",
    "FaultComponent",
    "Scenario",
    "ScenarioError",
    "apply_fault_table",
    "apply_fault_table_into",
    "builtin_scenario",
    "sat",
    "sat_scalar",
    "satbar",
    "satbar_derivative",
    "satbar_scalar",
]

DRIFT = 0
"""Kind code of a polynomial drift, column 1 of :meth:`Scenario.to_array`."""
OSCILLATION = 1
"""Kind code of a sinusoidal oscillation."""
STUCK = 2
"""Kind code of a stuck actuator."""
LOE = 3
"""Kind code of a partial loss of effectiveness."""

KINDS: tuple[str, ...] = ("drift", "oscillation", "stuck", "loe")
"""Kind names, indexed by kind code."""
MOTORS: tuple[str, ...] = ("front", "back")
"""Motor names, indexed by motor number (0 front ``F_f``, 1 back ``F_b``)."""
MAX_COEFFS = 4
"""Largest number of drift coefficients (``c0 .. c3``)."""
TABLE_COLUMNS = 8
"""Columns of a fault table: motor, kind code, onset, end, p0, p1, p2, p3."""

BUILTIN: tuple[str, ...] = ("case1", "case2", "case3")
"""Names of the built-in scenarios (the fault cases of Section 6)."""


class ScenarioError(ValueError):
    """An invalid fault scenario; the message is one line naming source, fault and field."""


# ---------------------------------------------------------------------------------------
# Pure evaluation of a fault table (numba-compatible subset)
# ---------------------------------------------------------------------------------------


def apply_fault_table_into(table: np.ndarray, t: float, u0: np.ndarray, v: np.ndarray) -> None:
    """Actuator inputs ``v = theta(t) u0 + a(t)`` of a fault table (before saturation).

    Written in a subset of Python that ``numba.njit`` compiles (plain loops, ``math``,
    ``np.empty``; no objects, no exceptions).  Rows with an unknown kind code or a motor
    other than 0/1 are ignored.

    Args:
        table: ``(K, 8)`` float64 rows ``[motor, kind, onset, end, p0, p1, p2, p3]`` as
            produced by :meth:`Scenario.to_array`.
        t: Time, s.
        u0: Designed control input ``[u_01, u_02]``, V.

        v: ``(2,)`` output, the actuator inputs (may not alias ``u0``).
    """
    eff0 = 1.0
    eff1 = 1.0
    add0 = 0.0
    add1 = 0.0
    stuck0 = False
    stuck1 = False
    for k in range(table.shape[0]):
        onset = table[k, 2]
        if not (onset <= t and t < table[k, 3]):
            continue
        motor = int(table[k, 0])
        if motor != 0 and motor != 1:
            continue
        kind = int(table[k, 1])
        tau = t - onset
        factor = 1.0
        extra = 0.0
        if kind == DRIFT:
            extra = ((table[k, 7] * tau + table[k, 6]) * tau + table[k, 5]) * tau + table[k, 4]
        elif kind == OSCILLATION:
            extra = table[k, 4] * math.sin(table[k, 5] * tau + table[k, 6]) + table[k, 7]
        elif kind == STUCK:
            extra = table[k, 4]
            if motor == 0:
                stuck0 = True
            else:
                stuck1 = True
        elif kind == LOE:
            factor = table[k, 4]
        else:
            continue
        if motor == 0:
            eff0 = eff0 * factor
            add0 = add0 + extra
        else:
            eff1 = eff1 * factor
            add1 = add1 + extra
    if stuck0:
        eff0 = 0.0
    if stuck1:
        eff1 = 0.0
    v[0] = eff0 * u0[0] + add0
    v[1] = eff1 * u0[1] + add1


apply_fault_table_into = jit(apply_fault_table_into)


def apply_fault_table(table: np.ndarray, t: float, u0: np.ndarray) -> np.ndarray:
    """:func:`apply_fault_table_into` returning a new ``(2,)`` array ``v``."""
    v = np.empty(2)
    apply_fault_table_into(table, t, u0, v)
    return v


apply_fault_table = jit(apply_fault_table)


# ---------------------------------------------------------------------------------------
# The file schema of one fault (pydantic, heli_mj_controllers.validation): one model per kind
# ---------------------------------------------------------------------------------------


def _onset(x: float) -> float:
    if x < 0.0:
        raise ValueError(f"must be >= 0 s, got {x!r}")
    return x


def _not_nan(x: float) -> float:
    if math.isnan(x) or x == -math.inf:
        raise ValueError(f"must be a number of seconds or inf, got {x!r}")
    return x


Onset = Annotated[float, FINITE, AfterValidator(_onset)]
End = Annotated[float, Field(allow_inf_nan=True), AfterValidator(_not_nan)]


class _Entry(Model):
    motor: Literal["front", "back"]
    onset: Onset = 0.0
    end: End = math.inf

    @field_validator("end")
    @classmethod
    def _end_after_onset(cls, end: float, info: ValidationInfo) -> float:
        onset = info.data.get("onset")
        if onset is not None and not end > onset:
            raise ValueError(f"must be > onset ({onset!r} s), got {end!r}")
        return end


class DriftEntry(_Entry):
    """``c0 + c1 tau + c2 tau^2 + c3 tau^3`` V, ``coeffs`` c0 .. c3 (1 to 4)."""

    kind: Literal["drift"]
    coeffs: list[Finite]

    @field_validator("coeffs")
    @classmethod
    def _count(cls, coeffs: list[float]) -> list[float]:
        if not 1 <= len(coeffs) <= MAX_COEFFS:
            raise ValueError(f"needs 1 to {MAX_COEFFS} coefficients, got {len(coeffs)}")
        return coeffs


class OscillationEntry(_Entry):
    """``amplitude sin(omega tau + phase) + offset``; give ``omega`` [rad/s] or ``freq_hz``."""

    kind: Literal["oscillation"]
    amplitude: Finite
    freq_hz: Finite | None = None
    omega: Finite | None = None
    phase: Finite = 0.0
    offset: Finite = 0.0

    @field_validator("omega")
    @classmethod
    def _one_rate(cls, omega: float | None, info: ValidationInfo) -> float | None:
        if (omega is None) == (info.data.get("freq_hz") is None):
            raise ValueError("give exactly one of 'omega' [rad/s] and 'freq_hz' [Hz]")
        return omega


class StuckEntry(_Entry):
    """Actuator stuck at ``value`` V."""

    kind: Literal["stuck"]
    value: Finite


def _unit_interval(x: float) -> float:
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"must be in [0, 1], got {x!r}")
    return x


class LoeEntry(_Entry):
    """Loss of effectiveness: the designed input times ``effectiveness`` in [0, 1]."""

    kind: Literal["loe"]
    effectiveness: Annotated[float, FINITE, AfterValidator(_unit_interval)]


FaultEntry = Annotated[
    DriftEntry | OscillationEntry | StuckEntry | LoeEntry, Field(discriminator="kind")
]
"""One ``[[fault]]`` table of a scenario file."""


class ScenarioFile(Model):
    """A scenario file's actuator part: ``name``, ``description`` and ``[[fault]]`` tables."""

    name: Name
    description: str = ""
    fault: list[FaultEntry] = []


def component_from_entry(e: Any) -> FaultComponent:
    """The :class:`FaultComponent` of one validated ``[[fault]]`` entry."""
    return FaultComponent(**component_fields(e))


_ENTRY = TypeAdapter(FaultEntry)


# ---------------------------------------------------------------------------------------
# Fault components and scenarios
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FaultComponent:
    """One fault on one motor, active for ``onset <= t < end``.

    Only the parameters of its ``kind`` are used; the others keep their defaults.  Prefer
    the constructors :meth:`drift`, :meth:`oscillation`, :meth:`stuck` and :meth:`loe`.

    Attributes:
        motor: 0 front (``F_f``), 1 back (``F_b``).
        kind: ``"drift"``, ``"oscillation"``, ``"stuck"`` or ``"loe"``.
        onset: Start time, s (>= 0).
        end: End time, s (> onset; ``inf`` never ends).
        coeffs: Drift coefficients ``c0 .. c3`` of ``sum_j c_j tau^j``, V/s^j (1 to 4).
        amplitude: Oscillation amplitude, V.
        omega: Oscillation angular frequency, rad/s.
        phase: Oscillation phase, rad.
        offset: Oscillation offset, V.
        value: Stuck voltage, V.
        effectiveness: Loss-of-effectiveness factor theta in [0, 1] (1 healthy).
    """

    motor: int
    kind: str
    onset: float = 0.0
    end: float = math.inf
    coeffs: tuple[float, ...] = ()
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0
    offset: float = 0.0
    value: float = 0.0
    effectiveness: float = 1.0

    def __post_init__(self) -> None:
        # One set of rules: a component built in Python is checked as the [[fault]] table
        # it would be in a file (heli_mj_controllers.validation), and reports the field it breaks.
        if isinstance(self.motor, bool) or self.motor not in (0, 1):
            raise ScenarioError(
                f"FaultComponent.motor: must be 0 (front) or 1 (back), got {self.motor!r}"
            )
        try:
            entry = _ENTRY.validate_python(self.to_dict(keep_end=True))
        except ValidationError as exc:
            raise ScenarioError(f"FaultComponent.{one_line(exc, '', FaultEntry)}") from None
        checked = component_fields(entry)
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @classmethod
    def drift(
        cls, motor: int, coeffs: tuple[float, ...], onset: float = 0.0, end: float = math.inf
    ) -> FaultComponent:
        """Polynomial drift ``sum_j coeffs[j] tau^j``."""
        return cls(motor, "drift", onset, end, coeffs=tuple(coeffs))

    @classmethod
    def oscillation(
        cls,
        motor: int,
        amplitude: float,
        omega: float,
        phase: float = 0.0,
        offset: float = 0.0,
        onset: float = 0.0,
        end: float = math.inf,
    ) -> FaultComponent:
        """Oscillation ``amplitude sin(omega tau + phase) + offset``."""
        return cls(
            motor,
            "oscillation",
            onset,
            end,
            amplitude=amplitude,
            omega=omega,
            phase=phase,
            offset=offset,
        )

    @classmethod
    def stuck(
        cls, motor: int, value: float, onset: float = 0.0, end: float = math.inf
    ) -> FaultComponent:
        """Actuator stuck at ``value`` V (the designed input is ignored)."""
        return cls(motor, "stuck", onset, end, value=value)

    @classmethod
    def loe(
        cls, motor: int, effectiveness: float, onset: float = 0.0, end: float = math.inf
    ) -> FaultComponent:
        """Partial loss of effectiveness: the designed input is multiplied by theta."""
        return cls(motor, "loe", onset, end, effectiveness=effectiveness)

    def to_row(self) -> np.ndarray:
        """The component as one ``(8,)`` row of :meth:`Scenario.to_array`."""
        row = np.zeros(TABLE_COLUMNS)
        row[0] = self.motor
        row[1] = KINDS.index(self.kind)
        row[2] = self.onset
        row[3] = self.end
        if self.kind == "drift":
            row[4 : 4 + len(self.coeffs)] = self.coeffs
        elif self.kind == "oscillation":
            row[4:8] = (self.amplitude, self.omega, self.phase, self.offset)
        elif self.kind == "stuck":
            row[4] = self.value
        else:
            row[4] = self.effectiveness
        return row

    def to_dict(self, keep_end: bool = False) -> dict[str, Any]:
        """TOML-ready ``[[fault]]`` table (``end`` omitted when the fault never ends)."""
        d: dict[str, Any] = {
            "motor": MOTORS[self.motor],
            "kind": self.kind,
            "onset": _plain(self.onset),
        }
        if keep_end or math.isfinite(self.end):
            d["end"] = _plain(self.end)
        if self.kind == "drift":
            d["coeffs"] = [_plain(c) for c in self.coeffs]
        elif self.kind == "oscillation":
            d.update(
                amplitude=_plain(self.amplitude),
                omega=_plain(self.omega),
                phase=_plain(self.phase),
                offset=_plain(self.offset),
            )
        elif self.kind == "stuck":
            d["value"] = _plain(self.value)
        else:
            d["effectiveness"] = _plain(self.effectiveness)
        return d

    def scaled(self, factor: float) -> FaultComponent:
        """Additive magnitudes times ``factor``; LOE loss ``1 - theta`` times ``factor``."""
        if self.kind == "drift":
            return dataclasses.replace(self, coeffs=tuple(factor * c for c in self.coeffs))
        if self.kind == "oscillation":
            return dataclasses.replace(
                self, amplitude=factor * self.amplitude, offset=factor * self.offset
            )
        if self.kind == "stuck":
            return dataclasses.replace(self, value=factor * self.value)
        loss = min(max(factor * (1.0 - self.effectiveness), 0.0), 1.0)
        return dataclasses.replace(self, effectiveness=1.0 - loss)

    def shifted(self, dt: float) -> FaultComponent:
        """The same fault, ``dt`` seconds later (onset and end moved)."""
        return dataclasses.replace(self, onset=self.onset + dt, end=self.end + dt)


@dataclass(frozen=True)
class Scenario:
    """A set of fault components on the two motors.

    Attributes:
        name: Non-empty scenario name.
        components: The fault components, evaluated in order.
        description: Free text.
    """

    name: str
    components: tuple[FaultComponent, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ScenarioError(f"Scenario.name: must be a non-empty string, got {self.name!r}")
        if not isinstance(self.description, str):
            raise ScenarioError(f"Scenario.description: must be a string, got {self.description!r}")
        comps = tuple(self.components)
        for j, c in enumerate(comps):
            if not isinstance(c, FaultComponent):
                raise ScenarioError(f"Scenario.components[{j}]: must be a FaultComponent")
        object.__setattr__(self, "components", comps)

    @cached_property
    def _table(self) -> np.ndarray:
        table = np.zeros((len(self.components), TABLE_COLUMNS))
        for k, c in enumerate(self.components):
            table[k] = c.to_row()
        table.setflags(write=False)
        return table

    def to_array(self) -> np.ndarray:
        """Fault table, ``(K, 8)`` float64 ``[motor, kind, onset, end, p0, p1, p2, p3]``.

        Drift rows hold ``c0 .. c3`` (missing ones 0), oscillation rows ``amplitude,
        omega, phase, offset``, stuck rows ``value`` and LOE rows ``effectiveness``.
        """
        return self._table.copy()

    def apply(self, t: float, u0: np.ndarray) -> np.ndarray:
        """Actuator input ``v = theta(t) u0 + a(t)`` before saturation, ``(2,)`` V."""
        return apply_fault_table(self._table, float(t), np.asarray(u0, dtype=np.float64))

    def fa(self, t: float, u0: np.ndarray) -> np.ndarray:
        """Additive actuator fault ``f_a = v - u0`` of Section 2, ``(2,)`` V."""
        u0 = np.asarray(u0, dtype=np.float64)
        return self.apply(t, u0) - u0

    def applied(self, t: float, u0: np.ndarray, u_max: float) -> np.ndarray:
        """Input reaching the motors, ``sat(v)`` (eqs. (2)-(4)), ``(2,)`` V."""
        return sat(self.apply(t, u0), u_max)

    def f0(self, t: float, u0: np.ndarray, u_max: float) -> np.ndarray:
        """Composite fault ``f_0 = sat(v) - u0`` of eqs. (2)/(4), ``(2,)`` V."""
        u0 = np.asarray(u0, dtype=np.float64)
        return self.applied(t, u0, u_max) - u0

    def scaled(self, factor: float) -> Scenario:
        """Every additive magnitude times ``factor`` (drift coeffs, oscillation amplitude
        and offset, stuck value); every LOE loss ``1 - theta`` times ``factor``, clipped to
        [0, 1].  A stuck component stays stuck (at ``factor * value``).

        Args:
            factor: Finite, non-negative severity factor.

        Raises:
            ValueError: If ``factor`` is negative or not finite.
        """
        if isinstance(factor, bool) or not math.isfinite(factor) or factor < 0.0:
            raise ValueError(f"scale factor must be a finite number >= 0, got {factor!r}")
        return dataclasses.replace(
            self, components=tuple(c.scaled(float(factor)) for c in self.components)
        )

    def shifted(self, dt: float) -> Scenario:
        """The scenario ``dt`` seconds later: ``shifted(dt).apply(t) == apply(t - dt)``.

        Raises:
            ValueError: If ``dt`` is not finite or moves an onset below 0.
        """
        if isinstance(dt, bool) or not math.isfinite(dt):
            raise ValueError(f"time shift must be a finite number, got {dt!r}")
        for c in self.components:
            if c.onset + dt < 0.0:
                raise ValueError(f"shift by {dt!r} s moves onset {c.onset!r} s below 0")
        return dataclasses.replace(
            self, components=tuple(c.shifted(float(dt)) for c in self.components)
        )

    def to_dict(self) -> dict[str, Any]:
        """Resolved scenario as plain data (the ``[[fault]]`` schema of :class:`ScenarioFile`)."""
        return {
            "name": self.name,
            "description": self.description,
            "fault": [c.to_dict() for c in self.components],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> Scenario:
        """Validate plain data (the TOML schema, :class:`ScenarioFile`) into a scenario.

        Raises:
            ScenarioError: One line ``source: where: what``.
        """
        try:
            f = ScenarioFile.model_validate(d)
        except ValidationError as exc:
            raise ScenarioError(one_line(exc, source, ScenarioFile)) from None
        return cls(
            name=f.name,
            components=tuple(component_from_entry(e) for e in f.fault),
            description=f.description,
        )


def _plain(x: Any) -> Any:
    """Numbers as Python floats (ints and numpy scalars included), others unchanged."""
    if isinstance(x, bool) or not isinstance(x, int | float | np.floating | np.integer):
        return x
    return float(x)


def component_fields(e: Any) -> dict[str, Any]:
    """The FaultComponent field values of a validated entry (motor as its index)."""
    out: dict[str, Any] = {
        "motor": MOTORS.index(e.motor),
        "kind": e.kind,
        "onset": float(e.onset),
        "end": float(e.end),
    }
    if e.kind == "drift":
        out["coeffs"] = tuple(float(x) for x in e.coeffs)
    elif e.kind == "oscillation":
        out.update(
            amplitude=float(e.amplitude),
            omega=float(e.omega if e.omega is not None else 2.0 * math.pi * e.freq_hz),
            phase=float(e.phase),
            offset=float(e.offset),
        )
    elif e.kind == "stuck":
        out["value"] = float(e.value)
    else:
        out["effectiveness"] = float(e.effectiveness)
    return out


# ---------------------------------------------------------------------------------------
# Loading, built-ins, resolution
# ---------------------------------------------------------------------------------------


def builtin_scenario(name: str) -> Scenario:
    """One of the fault cases of Section 6.

    * ``case1``: fault-free.
    * ``case2``: front ``0.1 t + 0.08 t^2`` for ``0 <= t < 10`` s, then
      ``2 cos(0.5 pi (t - 10)) + 7 = 2 sin(0.5 pi tau + pi/2) + 7`` for ``10 <= t < 20``
      s (both pieces give 9 V at ``t = 10``); back healthy.
    * ``case3``: front as ``case2``; back ``sin(0.5 t) + 0.5 sin(t)`` for ``0 <= t < 20``
      s.

    The paper's intervals are closed at 20 s; here every fault ends at ``t = 20`` (so the
    value at exactly ``t = 20`` s is 0, not the paper's 5 V for the front motor).

    Raises:
        ScenarioError: If ``name`` is not in :data:`BUILTIN`.
    """
    if name not in BUILTIN:
        raise ScenarioError(f"unknown built-in scenario {name!r} (known: {', '.join(BUILTIN)})")
    front = (
        FaultComponent.drift(0, (0.0, 0.1, 0.08), onset=0.0, end=10.0),
        FaultComponent.oscillation(
            0,
            amplitude=2.0,
            omega=0.5 * math.pi,
            phase=0.5 * math.pi,
            offset=7.0,
            onset=10.0,
            end=20.0,
        ),
    )
    back = (
        FaultComponent.oscillation(1, amplitude=1.0, omega=0.5, onset=0.0, end=20.0),
        FaultComponent.oscillation(1, amplitude=0.5, omega=1.0, onset=0.0, end=20.0),
    )
    if name == "case1":
        return Scenario("case1", (), "Section 6.1: fault-free")
    if name == "case2":
        return Scenario(
            "case2", front, "Section 6.2: single actuator fault (front drift, then oscillation)"
        )
    return Scenario("case3", front + back, "Section 6.3: multiple actuator faults (front and back)")
