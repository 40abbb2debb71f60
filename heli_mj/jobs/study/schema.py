"""The study file's schema: the TOML tables as pydantic models (``docs/studies.md``).

These models check the shape and the bounds of each key, one clear line per mistake
(:func:`heli_mj_controllers.validation.one_line`); what needs more than one key or
the rest of the project (gain files, scenarios, variable names and values) is checked
when the file is read into a study (:mod:`heli_mj.jobs.study.study`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeAlias

from pydantic import Field, field_validator, model_validator

from heli_mj.settings import (
    DurationS,
    FilterHz,
    NoiseRad,
    PlantName,
    Scale,
    ShiftS,
    StepS,
)
from heli_mj_controllers.designs import DesignName
from heli_mj_controllers.validation import Finite, Model, Name, bounded

MAX_GRID = 100_000  # points of one grid variable

if TYPE_CHECKING:  # mypy cannot evaluate bounded(...): it reads it as the float it checks
    SuccessDeg: TypeAlias = float
else:
    SuccessDeg = bounded(0.0, 90.0, lo_open=True, unit="deg")

Names = Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1)]


def _unique(items: list[str]) -> list[str]:
    if len(set(items)) != len(items):
        raise ValueError(f"duplicate entries in {items!r}")
    return items


class GridSpec(Model):
    """A grid: ``values = [...]`` or ``start``/``stop``/``num`` (``log`` spacing)."""

    values: Annotated[list[Finite], Field(min_length=1)] | None = None
    start: Finite | None = None
    stop: Finite | None = None
    num: Annotated[int, Field(ge=1, le=MAX_GRID)] | None = None
    log: bool = False
    relative: bool = False


class DistSpec(Model):
    """A random variable: ``dist`` with its two parameters and an optional ``seed``."""

    dist: Literal["uniform", "normal", "loguniform"]
    low: Finite | None = None
    high: Finite | None = None
    mean: Finite | None = None
    std: Finite | None = None
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] | None = None
    relative: bool = False


#: The keys that make a ``[vary]`` table a variable (not a table of variables).
SPEC_KEYS = frozenset(GridSpec.model_fields) | frozenset(DistSpec.model_fields)


class BaseSpec(Model):
    """The ``[base]`` table: settings every run shares (RunConfig fields)."""

    dt_control: StepS | None = None
    dt_plant: StepS | None = None
    noise_std: NoiseRad | None = None
    filter_hz: FilterHz | None = None
    disturbance_scale: Scale | None = None
    x0_deg: Annotated[list[Finite], Field(min_length=4, max_length=4)] | None = None
    params: dict[str, Finite] = {}
    mismatch: dict[str, Finite] = {}
    fault_scale: Scale | None = None
    fault_shift_s: ShiftS | None = None
    sensor: dict[str, Any] = {}
    command: dict[str, Any] = {}


Pair = Annotated[list[str], Field(min_length=2, max_length=2)]


class ReportSpec(Model):
    """The ``[report]`` table."""

    success_deg: SuccessDeg = 1.0
    map: Pair | None = None
    maps: list[Pair] = []
    metric: str = "success"
    worst: Annotated[int, Field(ge=0, le=1000)] = 10
    interval: Literal["wilson", "clopper-pearson"] = "wilson"


class RequirementsFile(Model):
    """The ``[requirements]`` table: name -> STL formula (``docs/falsify.md``); in the
    study file, or in a file it names (``requirements = "FILE.toml"``)."""

    requirements: dict[str, str]

    @field_validator("requirements")
    @classmethod
    def _formulas(cls, table: dict[str, str]) -> dict[str, str]:
        for name, text in table.items():
            if len(text) > 4000:
                raise ValueError(
                    f"{name}: a formula of {len(text)} characters is too long (limit 4000)"
                )
        return table


class StudyFile(Model):
    """A study file (``docs/studies.md``)."""

    name: Name = "study"
    description: str = ""
    plant: PlantName
    rig: Annotated[str, Field(min_length=1)] = "paper"
    """A preset name or a rig file (.toml, relative to the study file)."""
    designs: list[DesignName] = []
    controllers: list[Annotated[str, Field(min_length=1)]] = []
    gains: Names = ["corrected"]
    cases: Names
    duration: DurationS = 20.0
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    samples: Annotated[int, Field(ge=1)] | None = None
    base: BaseSpec = BaseSpec()
    vary: dict[str, Any] = {}
    requirements: Any = {}  # a table, or a file name (validated by RequirementsFile)
    report: ReportSpec = ReportSpec()

    @field_validator("name")
    @classmethod
    def _file_safe(cls, name: str) -> str:
        if any(c in name for c in "/\\\0") or name.strip() in ("", ".", ".."):
            raise ValueError(f"expected a file-name-safe string, got {name!r}")
        return name

    @field_validator("designs", "controllers", "gains", "cases")
    @classmethod
    def _no_duplicates(cls, items: list[str]) -> list[str]:
        return _unique(list(items))

    @model_validator(mode="after")
    def _something_to_run(self) -> StudyFile:
        if not self.designs and not self.controllers:
            raise ValueError(
                "designs: give at least one design (nominal, separated, "
                'integrated) or controllers = ["MODULE:FACTORY", ...]'
            )
        return self
