"""Run settings: everything needed to replay one run, validated once on construction.

:class:`RunConfig` names the plant, the rig it is built as (``rig``, a preset of
:mod:`heli_mj.plants.presets`), the fault scenario, the controller (a built-in
design with its gain source, or a user controller), the timing, the sensor chain,
the command path, the noise seed, the initial pose and the plant's own parameters
(which may differ from the controller's design parameters: that is what a
model-mismatch study varies). It is a strict pydantic model
(:mod:`heli_mj_controllers.validation`): unknown keys, booleans or strings where numbers
belong, non-finite numbers, out-of-range values and inconsistent combinations are
refused with one line ``where: what``; a constructed ``RunConfig`` always runs.

Units: seconds, volts, degrees for the initial pose ``x0_deg = [elevation, pitch,
elevation rate, pitch rate]`` (deg, deg/s; travel starts at 0 at rest), radians for
noise on angles (rad/s on rates).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeAlias, get_args

from pydantic import (
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from heli_mj.actuation.command import CommandPath
from heli_mj.errors import InputError
from heli_mj.loop.modes import LOOPS, LoopMode
from heli_mj.plants.base import ANALYTIC_STEP_S, largest_step, steps_per_period
from heli_mj.plants.presets import RIGS, RigPreset, get_preset
from heli_mj.sensing.chain import RateSource, SensorChain
from heli_mj_controllers.designs import DesignName
from heli_mj_controllers.params import INITIAL_STATE_DEG, HeliParams
from heli_mj_controllers.validation import Model, NonNegative, bounded, one_line

PlantName = Literal["analytic", "mujoco"]
"""The two plants: eq. (1) with travel, or the MuJoCo rig."""
PLANTS: tuple[PlantName, ...] = get_args(PlantName)
GAIN_SOURCES = ("paper", "corrected", "corrected-quanser", "corrected-trento")
MAX_DURATION_S = 86_400.0  # a day of simulated time: far beyond any study, far below overflow
MAX_RATE_DEG_S = 5000.0  # initial rates; the runaway limit is 100 rad/s = 5730 deg/s
MAX_DELAY_PERIODS = 1000


# The bounded numbers of the settings. To a type checker each is a float; pydantic reads
# the bounds (and the refusal of non-finite numbers) from the annotated type at run time.
if TYPE_CHECKING:
    RateFilterHz: TypeAlias = float
    LimitV: TypeAlias = float
    SlewVPerS: TypeAlias = float
    DurationS: TypeAlias = float
    StepS: TypeAlias = float
    NoiseRad: TypeAlias = float
    FilterHz: TypeAlias = float
    Scale: TypeAlias = float
    ShiftS: TypeAlias = float
else:
    RateFilterHz = bounded(0.0, 1e4, lo_open=True, unit="Hz")
    LimitV = bounded(0.0, 1e4, lo_open=True, unit="V")
    SlewVPerS = bounded(0.0, 1e9, lo_open=True, unit="V/s")
    DurationS = bounded(0.0, MAX_DURATION_S, lo_open=True, unit="s")
    StepS = bounded(0.0, 1.0, lo_open=True, unit="s")
    NoiseRad = bounded(0.0, 10.0, unit="rad")
    FilterHz = bounded(0.0, 1e5, unit="Hz")
    Scale = bounded(0.0, 1e3)
    ShiftS = bounded(-3600.0, 3600.0, unit="s")


class ConfigError(ValueError, InputError):
    """A run configuration that cannot run (one-line message)."""


def takes_mismatch(plant: str) -> bool:
    """Whether ``plant`` takes MuJoCo mismatch options (the analytic model has none): the
    one rule, which :class:`RunConfig` applies and the CLI's ``--set`` words its own way."""
    return plant == "mujoco"


def analytic_step(dt_control: float, nominal: float = ANALYTIC_STEP_S) -> float:
    """The largest RK4 step <= ``nominal`` that divides the control period."""
    return largest_step(dt_control, nominal)


def _counts(value: int) -> int:
    if value != 0 and not 16 <= value <= 2**24:
        raise ValueError(f"counts per revolution must be 0 (exact) or in [16, 2^24], got {value}")
    return value


class SensorSettings(Model):
    """The measurement chain beyond noise and filter (:mod:`heli_mj.sensing.chain`)."""

    encoder_counts: Annotated[list[int], Field(min_length=3, max_length=3)] = [0, 0, 0]
    """Counts per revolution of the elevation, pitch and travel encoders (0: exact)."""
    rate_source: RateSource = "true"
    rate_filter_hz: RateFilterHz = 20.0
    delay_periods: Annotated[int, Field(ge=0, le=MAX_DELAY_PERIODS)] = 0

    @field_validator("encoder_counts")
    @classmethod
    def _each(cls, counts: list[int]) -> list[int]:
        for c in counts:
            _counts(c)
        return counts


class CommandSettings(Model):
    """The command path (:mod:`heli_mj.actuation.command`); ``None``: no limit."""

    limit_V: LimitV | None = None
    slew_V_per_s: SlewVPerS | None = None
    delay_periods: Annotated[int, Field(ge=0, le=MAX_DELAY_PERIODS)] = 0

    def command_path(self) -> CommandPath:
        return CommandPath(
            math.inf if self.limit_V is None else self.limit_V,
            math.inf if self.slew_V_per_s is None else self.slew_V_per_s,
            self.delay_periods,
        )


class RunConfig(Model):
    """A fully resolved run (see the module docstring); JSON round-trips."""

    plant: PlantName = "analytic"
    rig: Annotated[str, Field(min_length=1)] = "paper"
    """The rig both plants are built as: a preset (``paper``: Table 2, ``quanser``: its
    published figures, ``trento``: the identified benchmark rig) or a rig file (.toml,
    docs/rigs.md); ``plant_params`` override the rig's nominal parameters."""
    case: Annotated[str, Field(min_length=1)] = "case3"
    """A built-in case (case1-case3) or a scenario .toml file."""
    design: DesignName = "integrated"
    gains: Annotated[str, Field(min_length=1)] = "corrected"
    """paper, corrected, corrected-quanser (the corrected design on the quanser preset's
    nominal model) or a gains .json file (built-in designs)."""
    controller: str | None = None
    """A user controller (replaces design): ``MODULE:FACTORY``, ``path/file.py:FACTORY``,
    an FMU ``path/controller.fmu`` or a controller in another process ``tcp://HOST:PORT``."""
    controller_params: dict[str, float] = {}
    """Parameters of an FMU controller for this run (FMU parameter name -> value)."""
    duration: DurationS = 20.0
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    dt_control: StepS = 1e-3
    dt_plant: StepS | None = None
    """Plant step; None: analytic 1e-3 (``ANALYTIC_STEP_S``), MuJoCo the MJCF's own
    (``heli_mj.plants.rig.mjcf_timestep``, 5e-4)."""
    noise_std: NoiseRad = 0.001
    filter_hz: FilterHz = 7.0
    """Measurement low-pass corner; 0: no filter."""
    disturbance_scale: Scale = 1.0
    x0_deg: Annotated[list[float], Field(min_length=4, max_length=4)] = list(INITIAL_STATE_DEG)
    plant_params: dict[str, float] = {}
    """HeliParams overrides of the rig's nominal parameters for the plant (the controller
    keeps its design)."""
    mismatch: dict[str, float] = {}
    """MuJoCo rig options (heli_mj.plants.rig.Mismatch)."""
    fault_scale: Scale = 1.0
    fault_shift_s: ShiftS = 0.0
    sensor: SensorSettings = SensorSettings()
    command: CommandSettings = CommandSettings()
    loop: LoopMode = "auto"
    """How the loop runs: auto (compiled when the controller has a kernel), compiled, plain."""
    _preset: RigPreset | None = PrivateAttr(default=None)
    """The rig, looked up once on validation (and handed on by :meth:`replace`)."""

    @field_validator("x0_deg", mode="before")
    @classmethod
    def _pose(cls, x0: Any) -> list[float]:
        if not isinstance(x0, list | tuple) or len(x0) != 4:
            raise ValueError(
                "expected 4 numbers [elevation, pitch, elevation rate, pitch rate] "
                f"(deg, deg/s), got {x0!r}"
            )
        for i, v in enumerate(x0):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"entry {i + 1}: must be a finite number, got {v!r}")
        for i in (2, 3):
            if abs(x0[i]) > MAX_RATE_DEG_S:
                raise ValueError(
                    f"entry {i + 1}: a rate beyond {MAX_RATE_DEG_S:g} deg/s, got {x0[i]!r}"
                )
        return [float(v) for v in x0]

    @field_validator("plant_params", "mismatch", "controller_params")
    @classmethod
    def _numbers(cls, table: dict[str, float]) -> dict[str, float]:
        return {k: float(v) for k, v in table.items()}

    @field_validator("rig")
    @classmethod
    def _rig(cls, rig: str, info: ValidationInfo) -> str:
        known = info.context.get("preset") if isinstance(info.context, dict) else None
        if known is not None and known[0] == rig:
            return rig  # :meth:`replace` of the same rig: already looked up
        if rig not in RIGS:
            preset = get_preset(rig)  # a rig file that reads, else one line naming it
            if isinstance(info.context, dict):
                info.context["preset"] = (rig, preset)
        return rig

    @field_validator("controller")
    @classmethod
    def _spec(cls, spec: str | None) -> str | None:
        if spec is None or spec.startswith("tcp://") or spec.lower().endswith(".fmu"):
            if spec is not None:
                from heli_mj.loop.controller import ControllerError
                from heli_mj.loop.factory import check_spec

                try:
                    check_spec(spec)
                except ControllerError as exc:
                    raise ValueError(str(exc)) from None
            return spec
        module, sep, factory = spec.rpartition(":")
        if not sep or not module or not factory.isidentifier():
            raise ValueError(
                "expected MODULE:FACTORY, path/to/file.py:FACTORY, "
                f"path/to/controller.fmu or tcp://HOST:PORT, got {spec!r}"
            )
        return spec

    @model_validator(mode="after")
    def _consistent(self, info: ValidationInfo) -> RunConfig:
        if self.controller_params and not (self.controller or "").lower().endswith(".fmu"):
            raise ValueError(
                "controller_params: parameters are for an FMU controller "
                "(controller = path/to/controller.fmu)"
            )
        if self.mismatch and not takes_mismatch(self.plant):
            raise ValueError("mismatch: options need plant = mujoco (the analytic model has none)")
        known = info.context.get("preset") if isinstance(info.context, dict) else None
        self._preset = known[1] if known is not None and known[0] == self.rig else None
        params = self.plant_heli_params()  # looks the rig up, unless already looked up
        if self.plant == "mujoco":
            from heli_mj.plants.rig import Mismatch

            try:
                Mismatch.from_dict(self.mismatch)
            except ValueError as exc:
                raise ValueError(f"mismatch: {exc}") from None
        if (
            abs(self.x0_deg[0]) > params.elev_limit_deg
            or abs(self.x0_deg[1]) > params.pitch_limit_deg
        ):
            raise ValueError(
                f"x0_deg: the pose ({self.x0_deg[0]:g}, {self.x0_deg[1]:g}) deg is past the "
                f"stops (+-{params.elev_limit_deg:g}, +-{params.pitch_limit_deg:g}) deg"
            )
        if self.duration < self.dt_control:
            raise ValueError(
                f"duration: {self.duration} s is shorter than one control period "
                f"({self.dt_control} s)"
            )
        try:
            steps_per_period(self.dt_control, self.plant_step())
        except ValueError as exc:
            raise ValueError(f"dt_control: {exc}") from None
        return self

    # -- derived ---------------------------------------------------------------

    def rig_preset(self) -> RigPreset:
        """The rig (a preset or a rig file's), looked up once: on validation."""
        if self._preset is None:
            self._preset = get_preset(self.rig)
        return self._preset

    def plant_heli_params(self) -> HeliParams:
        """The plant's parameters: the rig's nominal ones with ``plant_params``."""
        try:
            return self.rig_preset().plant_params(self.plant_params)
        except ValueError as exc:
            raise ValueError(f"plant_params: {exc}") from None

    def plant_step(self) -> float:
        """The plant's step (s): ``dt_plant``, else the plant's own default (the analytic
        plant's ``ANALYTIC_STEP_S``, the MJCF's timestep)."""
        if self.dt_plant is not None:
            return self.dt_plant
        if self.plant == "analytic":
            return ANALYTIC_STEP_S
        from heli_mj.plants.rig import mjcf_timestep

        return mjcf_timestep()

    def x0(self) -> Any:
        import numpy as np

        return np.radians(np.asarray(self.x0_deg, dtype=np.float64))

    def sensor_chain(self) -> SensorChain:
        s = self.sensor
        counts = s.encoder_counts  # three, validated
        return SensorChain(
            noise_std=self.noise_std,
            filter_hz=self.filter_hz,
            encoder_counts=(counts[0], counts[1], counts[2]),
            rate_source=s.rate_source,
            rate_filter_hz=s.rate_filter_hz,
            delay_periods=s.delay_periods,
        )

    def command_path(self) -> CommandPath:
        return self.command.command_path()

    def replace(self, **changes: Any) -> RunConfig:
        """A validated copy with some settings changed (the same rig is not looked up again)."""
        context = {"preset": (self.rig, self._preset)} if self._preset is not None else None
        return RunConfig.from_dict({**self.to_dict(), **changes}, context=context)

    def reference(self) -> RunConfig:
        """The same run on the analytic model (for overlays and ``heli-mj compare``)."""
        return self.replace(plant="analytic", mismatch={}, dt_plant=analytic_step(self.dt_control))

    # -- files -------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    @classmethod
    def from_dict(
        cls, d: Any, source: str = "config", context: dict[str, Any] | None = None
    ) -> RunConfig:
        """Validate plain data; :class:`ConfigError` (one line naming ``source``) if bad.
        ``context`` (:meth:`replace`): ``{"preset": (rig, preset)}``, a rig already looked up."""
        if not isinstance(d, dict):
            raise ConfigError(f"{source}: expected a table of settings")
        try:
            return cls.model_validate(d, context=dict(context or {}))
        except ValidationError as exc:
            raise ConfigError(one_line(exc, source, cls)) from None

    @classmethod
    def make(cls, source: str = "settings", **settings: Any) -> RunConfig:
        """``RunConfig(**settings)`` with :class:`ConfigError` instead of a ValidationError."""
        return cls.from_dict(settings, source)


def label(source: str) -> str:
    """How reports name a case or gains source: the file's stem/name, else the name."""
    p = Path(source)
    if source.endswith(".toml"):
        return p.stem
    if source.endswith(".json"):
        return p.name
    return source


__all__ = [
    "CommandSettings",
    "ConfigError",
    "GAIN_SOURCES",
    "LOOPS",
    "NonNegative",
    "PLANTS",
    "RunConfig",
    "SensorSettings",
    "analytic_step",
    "label",
    "takes_mismatch",
]
