"""Scenario files: actuator faults, sensor faults and the reference, in one TOML file.

A scenario is what happens to the rig during a run, apart from the rig itself::

    name = "drift-and-encoder"
    description = "front drift from 2 s, elevation encoder stuck from 8 s, lab task"

    [[fault]]                 # actuator faults (heli_mj_controllers.faults): drift, oscillation,
    motor = "front"           # stuck, loe; on motor front or back
    kind = "drift"
    onset = 2.0
    coeffs = [0.0, 0.5]

    [[sensor_fault]]          # sensor faults (heli_mj.sensing.faults): bias, drift, scale,
    channel = "elevation"     # stuck, dropout, noise_burst; on any measured channel
    kind = "stuck"
    onset = 8.0

    [reference]               # the task: regulation to zero without this table
    profile = "lab"           # a built-in profile, or knots [t s, value deg] per axis:
    # elevation_deg = [[0, 0], [5, 0], [5, 10], [60, 10]]
    # travel_deg = [[0, 0], [20, 0], [30, 90]]

Sensor-fault parameters are in the channel's unit (rad for angles, rad/s for rates).
The built-in names ``case1``-``case3`` are the paper's fault cases (actuator faults
only). Every field is validated by the models below (:mod:`heli_mj_controllers.validation`),
errors are one line ``file: where: what``, and :meth:`RunScenario.to_toml` writes the
resolved scenario back with a TOML writer so that it reads back exactly.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tomli_w
from pydantic import AfterValidator, Field, ValidationError, ValidationInfo, field_validator

from heli_mj.sensing.chain import CHANNELS, ChannelName
from heli_mj.sensing.faults import KINDS as SENSOR_KINDS
from heli_mj.sensing.faults import TABLE_COLUMNS
from heli_mj.tasks.reference import AXES, Reference, builtin_profile, builtin_profiles
from heli_mj_controllers.faults import (
    BUILTIN,
    FaultEntry,
    Scenario,
    ScenarioError,
    builtin_scenario,
    component_from_entry,
)
from heli_mj_controllers.params import NOMINAL
from heli_mj_controllers.tomlfile import read_toml
from heli_mj_controllers.validation import FINITE, Finite, Model, Name, NonNegative, one_line

__all__ = ["RunScenario", "ScenarioError", "SensorFault", "load_scenario", "resolve_scenario"]

MAX_TIME_S = 3600.0  # no scenario event is later than an hour


def _onset(x: float) -> float:
    if not 0.0 <= x <= MAX_TIME_S:
        raise ValueError(f"must be in [0, {MAX_TIME_S:g}] s, got {x!r}")
    return x


def _end(x: float) -> float:
    if math.isnan(x) or x == -math.inf:
        raise ValueError(f"must be a number of seconds or inf, got {x!r}")
    return x


class _SensorEntry(Model):
    channel: ChannelName
    onset: Annotated[float, FINITE, AfterValidator(_onset)] = 0.0
    end: Annotated[float, Field(allow_inf_nan=True), AfterValidator(_end)] = math.inf

    @field_validator("end")
    @classmethod
    def _after(cls, end: float, info: ValidationInfo) -> float:
        onset = info.data.get("onset")
        if onset is not None and not end > onset:
            raise ValueError(f"must be > onset ({onset!r} s), got {end!r}")
        return end


class BiasEntry(_SensorEntry):
    kind: Literal["bias"]
    bias: Finite


class SensorDriftEntry(_SensorEntry):
    kind: Literal["drift"]
    coeffs: list[Finite]

    @field_validator("coeffs")
    @classmethod
    def _count(cls, coeffs: list[float]) -> list[float]:
        if not 1 <= len(coeffs) <= 4:
            raise ValueError(f"needs 1 to 4 coefficients, got {len(coeffs)}")
        return coeffs


class ScaleEntry(_SensorEntry):
    kind: Literal["scale"]
    factor: Finite


class SensorStuckEntry(_SensorEntry):
    kind: Literal["stuck"]
    value: Finite | None = None


class DropoutEntry(_SensorEntry):
    kind: Literal["dropout"]
    mode: Literal["hold", "zero"] = "hold"


class NoiseBurstEntry(_SensorEntry):
    kind: Literal["noise_burst"]
    std: NonNegative


SensorFaultEntry = Annotated[
    BiasEntry | SensorDriftEntry | ScaleEntry | SensorStuckEntry | DropoutEntry | NoiseBurstEntry,
    Field(discriminator="kind"),
]


@dataclass(frozen=True)
class SensorFault:
    """One sensor fault (:mod:`heli_mj.sensing.faults`); ``params`` as in the file."""

    channel: str
    kind: str
    onset: float = 0.0
    end: float = math.inf
    params: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def from_entry(cls, e: Any) -> SensorFault:
        keep = {
            k: v for k, v in e.model_dump().items() if k not in ("channel", "kind", "onset", "end")
        }
        params = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in keep.items())
        return cls(e.channel, e.kind, float(e.onset), float(e.end), params)

    def to_row(self) -> np.ndarray:
        row = np.zeros(TABLE_COLUMNS)
        p = dict(self.params)
        row[0], row[1], row[2], row[3] = (
            CHANNELS.index(self.channel),
            SENSOR_KINDS.index(self.kind),
            self.onset,
            self.end,
        )
        if self.kind == "bias":
            row[4] = p["bias"]
        elif self.kind == "drift":
            row[4 : 4 + len(p["coeffs"])] = p["coeffs"]
        elif self.kind == "scale":
            row[4] = p["factor"]
        elif self.kind == "stuck":
            if p.get("value") is not None:
                row[4], row[5] = 1.0, p["value"]
        elif self.kind == "dropout":
            row[4] = 1.0 if p.get("mode") == "zero" else 0.0
        else:
            row[4] = p["std"]
        return row

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"channel": self.channel, "kind": self.kind, "onset": self.onset}
        if math.isfinite(self.end):
            d["end"] = self.end
        for k, v in self.params:
            if v is not None:
                d[k] = list(v) if isinstance(v, tuple) else v
        return d


def _knots(knots: list[list[float]], info: ValidationInfo) -> list[list[float]]:
    assert info.field_name is not None  # a field validator always knows its field
    axis = info.field_name.removesuffix("_deg")
    limit = {
        "elevation": NOMINAL.elev_limit_deg,
        "pitch": NOMINAL.pitch_limit_deg,
        "travel": 36000.0,
    }[axis]
    last = -math.inf
    for i, knot in enumerate(knots, start=1):
        if len(knot) != 2:
            raise ValueError(f"knot {i}: expected [t s, value deg], got {len(knot)} numbers")
        t, value = knot
        if not 0.0 <= t <= MAX_TIME_S:
            raise ValueError(f"knot {i}: time must be in [0, {MAX_TIME_S:g}] s, got {t!r}")
        if t < last:
            raise ValueError(f"knot {i}: times must not decrease ({t!r} s after {last!r} s)")
        if abs(value) >= limit:
            raise ValueError(
                f"knot {i}: {axis} {value!r} deg is at or past the {limit:g} deg limit"
            )
        last = t
    for i in range(2, len(knots)):
        if knots[i][0] == knots[i - 1][0] == knots[i - 2][0]:
            raise ValueError(f"knots {i - 1}-{i + 1}: three at one time (a step takes two)")
    if not knots:
        raise ValueError("needs at least one knot [t s, value deg]")
    return knots


Knots = list[Annotated[list[Finite], Field(min_length=1)]]


class ReferenceEntry(Model):
    """The ``[reference]`` table: a built-in ``profile`` or knots per axis (deg)."""

    profile: str | None = None
    elevation_deg: Knots | None = None
    pitch_deg: Knots | None = None
    travel_deg: Knots | None = None

    @field_validator("elevation_deg", "pitch_deg", "travel_deg")
    @classmethod
    def _axis(
        cls, knots: list[list[float]] | None, info: ValidationInfo
    ) -> list[list[float]] | None:
        return None if knots is None else _knots(knots, info)

    @field_validator("profile")
    @classmethod
    def _known(cls, profile: str | None) -> str | None:
        if profile is not None and profile not in builtin_profiles():
            raise ValueError(
                f"unknown profile {profile!r}; built-in: {', '.join(builtin_profiles())}"
            )
        return profile

    def reference(self) -> Reference:
        if self.profile is not None:
            if any(getattr(self, f"{a}_deg") is not None for a in AXES):
                raise ScenarioError("reference: give a profile or knots, not both")
            return builtin_profile(self.profile)
        return Reference.from_degrees(
            {a: getattr(self, f"{a}_deg") for a in AXES if getattr(self, f"{a}_deg") is not None}
        )


class ScenarioFileModel(Model):
    """A whole scenario file (see the module docstring)."""

    name: Name
    description: str = ""
    fault: list[FaultEntry] = []
    sensor_fault: list[SensorFaultEntry] = []
    reference: ReferenceEntry | None = None


@dataclass(frozen=True)
class RunScenario:
    """Actuator faults, sensor faults and the reference of a run."""

    faults: Scenario
    sensor_faults: tuple[SensorFault, ...] = ()
    reference: Reference | None = None

    @property
    def name(self) -> str:
        return self.faults.name

    @property
    def description(self) -> str:
        return self.faults.description

    def sensor_table(self) -> np.ndarray:
        """The (K, 8) table of :mod:`heli_mj.sensing.faults`."""
        table = np.zeros((len(self.sensor_faults), TABLE_COLUMNS))
        for i, f in enumerate(self.sensor_faults):
            table[i] = f.to_row()
        return table

    def reference_table(self) -> np.ndarray | None:
        return None if self.reference is None else self.reference.table()

    def scaled(self, factor: float) -> RunScenario:
        """Actuator faults scaled (:meth:`heli_mj_controllers.faults.Scenario.scaled`)."""
        return dataclasses.replace(self, faults=self.faults.scaled(factor))

    def shifted(self, dt: float) -> RunScenario:
        """Actuator faults ``dt`` later (:meth:`heli_mj_controllers.faults.Scenario.shifted`)."""
        return dataclasses.replace(self, faults=self.faults.shifted(dt))

    def to_dict(self) -> dict[str, Any]:
        d = self.faults.to_dict()
        if self.sensor_faults:
            d["sensor_fault"] = [f.to_dict() for f in self.sensor_faults]
        if self.reference is not None:
            d["reference"] = self.reference.to_dict()
        return d

    def to_toml(self) -> str:
        """The resolved scenario as TOML that :func:`load_scenario` reads back exactly."""
        return tomli_w.dumps(_toml_ready(self.to_dict()))

    @classmethod
    def from_dict(cls, d: Any, source: str = "<dict>") -> RunScenario:
        try:
            f = ScenarioFileModel.model_validate(d)
        except ValidationError as exc:
            raise ScenarioError(one_line(exc, source, ScenarioFileModel)) from None
        faults = Scenario(
            name=f.name,
            description=f.description,
            components=tuple(component_from_entry(e) for e in f.fault),
        )
        try:
            reference = f.reference.reference() if f.reference is not None else None
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: {exc}") from None
        return cls(faults, tuple(SensorFault.from_entry(e) for e in f.sensor_fault), reference)


def _toml_ready(obj: Any) -> Any:
    """TOML has no ``inf`` key omission problem but tomli-w writes ``inf``; keep floats."""
    if isinstance(obj, dict):
        return {k: _toml_ready(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list | tuple):
        return [_toml_ready(v) for v in obj]
    return obj


def load_scenario(path: str | Path) -> RunScenario:
    """Read and validate a scenario file (one-line :class:`ScenarioError` otherwise)."""
    data, _ = read_toml(path, "scenario", ScenarioError)
    return RunScenario.from_dict(data, source=str(path))


def resolve_scenario(name_or_path: str) -> RunScenario:
    """A built-in case (``case1``-``case3``) or a scenario file."""
    if name_or_path in BUILTIN:
        return RunScenario(builtin_scenario(name_or_path))
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return load_scenario(path)
    raise ScenarioError(
        f"unknown scenario {name_or_path!r}: not a built-in "
        f"({', '.join(BUILTIN)}) and not a .toml file"
    )
