"""A run resolved once: a :class:`~heli_mj.settings.RunConfig`'s names turned into the
things they name, one time, for every consumer of the run.

A ``RunConfig`` holds strings (``case``, ``gains``, ``controller``, ``rig``) and is
validated once on construction, looking its rig up then (a preset, or a rig file read;
:meth:`~heli_mj.settings.RunConfig.rig_preset`). :func:`resolve_run` turns it into a
frozen :class:`ResolvedRun`: the scenario parsed, scaled and shifted (once), the rig and
the plant's parameters, the gains of a built-in design, and on request the MuJoCo model
built once (:meth:`ResolvedRun.with_model`, whose MJCF text the MCAP attaches and the
video renders). The run job (its overlay, MCAP, plots and video), ``run_experiment``,
studies and their searches, and both environments take a ``ResolvedRun``, so nothing
of a run is parsed or looked up twice.

It sits one floor below :mod:`heli_mj.jobs` (it imports plants, the loop's controller
loading and the controllers package, never a job) and is what the environments build
their episodes from.

Errors are :class:`~heli_mj.settings.ConfigError` (one line), raised before anything
runs: an unknown case or a scenario file that does not read, gains that do not fit the
design, parameters the rig cannot realise.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from heli_mj.scenario import RunScenario, resolve_scenario
from heli_mj.settings import ConfigError, RunConfig
from heli_mj_controllers.designs import TravelLoop, make_controller
from heli_mj_controllers.faults import ScenarioError
from heli_mj_controllers.gains import Gains, GainsError, paper_gains
from heli_mj_controllers.params import HeliParams

if TYPE_CHECKING:
    import mujoco

    from heli_mj.loop.rig_info import RigInfo
    from heli_mj.plants.analytic import AnalyticPlant
    from heli_mj.plants.mujoco_rig import MujocoPlant
    from heli_mj.plants.presets import RigPreset

__all__ = [
    "ResolvedRun",
    "make_plant",
    "make_run_controller",
    "resolve_case",
    "resolve_gains",
    "resolve_run",
    "rig_info",
]


def resolve_gains(source: str, design: str) -> Gains:
    """Gains for ``design`` from ``source``: ``paper``, ``corrected`` (designed on Table 2),
    ``corrected-quanser`` (the same design on the quanser preset's model) or a JSON file."""
    if source == "paper":
        if design == "separated":
            raise ConfigError(
                "the paper prints no gains for the separated design (Theorems 2-3); "
                "use --gains corrected or --gains FILE.json"
            )
        return paper_gains()
    if source in ("corrected", "corrected-quanser", "corrected-trento"):
        from heli_mj_controllers.gains import corrected_gains

        return corrected_gains(
            design, source.removeprefix("corrected-") if source != "corrected" else "paper"
        )
    path = Path(source)
    if path.suffix != ".json":
        raise ConfigError(
            f"--gains: expected paper, corrected, corrected-quanser, "
            f"corrected-trento or a .json "
            f"file, got {source!r}"
        )
    try:
        return Gains.load(path)
    except GainsError as exc:
        raise ConfigError(str(exc)) from None


def resolve_case(case: str, cfg: RunConfig | None = None) -> RunScenario:
    """The scenario of ``case`` (a built-in or a file), scaled and shifted as ``cfg`` says."""
    try:
        scenario = resolve_scenario(case)
    except (ScenarioError, ValueError) as exc:
        raise ConfigError(str(exc)) from None
    if cfg is None:
        return scenario
    if cfg.fault_scale != 1.0:
        try:
            scenario = scenario.scaled(cfg.fault_scale)
        except (ScenarioError, ValueError) as exc:
            raise ConfigError(f"fault_scale: {exc} (of {case})") from None
    if cfg.fault_shift_s != 0.0:
        try:
            scenario = scenario.shifted(cfg.fault_shift_s)
        except (ScenarioError, ValueError) as exc:
            raise ConfigError(f"fault_shift_s: {exc} (of {case})") from None
    return scenario


def make_plant(
    cfg: RunConfig, params: HeliParams, model: mujoco.MjModel | None = None
) -> AnalyticPlant | MujocoPlant:
    """The plant of ``cfg`` with ``params``, built as ``cfg.rig``."""
    preset = cfg.rig_preset()
    if cfg.plant == "analytic":
        from heli_mj.plants.analytic import NOMINAL_TRAVEL, AnalyticPlant, ControlModel, TravelModel

        terms = preset.control_model_terms()
        coefficients = preset.travel_inertia(params)
        travel = NOMINAL_TRAVEL if coefficients is None else TravelModel(*coefficients)
        try:
            return AnalyticPlant(
                params,
                dt_control=cfg.dt_control,
                dt=cfg.plant_step(),
                disturbance_scale=cfg.disturbance_scale,
                travel=travel,
                arm_moment=preset.arm_moment,
                control_model=None if terms is None else ControlModel(**terms),
            )
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    from heli_mj.plants.mujoco_rig import MujocoPlant

    try:
        return MujocoPlant(
            params,
            mismatch=cfg.mismatch,
            dt_control=cfg.dt_control,
            timestep=cfg.dt_plant,
            disturbance_scale=cfg.disturbance_scale,
            model=model,
            preset=preset,
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def rig_info(cfg: RunConfig) -> RigInfo:
    """The rig of ``cfg`` as a user controller's factory sees it
    (:class:`heli_mj.loop.rig_info.RigInfo`): the preset's nominal rig with the parameters a
    user controller is given, the control period, the encoders and the command limit the
    run applies. Nothing of the run's mismatch or faults."""
    from heli_mj.loop.rig_info import describe_rig

    preset = cfg.rig_preset()
    counts = cfg.sensor.encoder_counts
    return describe_rig(
        preset,
        preset.params,
        cfg.dt_control,
        plant=cfg.plant,
        encoder_counts=(counts[0], counts[1], counts[2]),
        command_limit_V=cfg.command.limit_V,
    )


def make_run_controller(
    cfg: RunConfig,
    gains: Gains | None = None,
    base: Path | None = None,
    scenario: RunScenario | None = None,
) -> tuple[Any, Gains | None]:
    """The controller of ``cfg``: its user controller, else its design with its gains.

    A built-in design runs on the model its gains were designed on
    (:meth:`~heli_mj_controllers.gains.Gains.design_params`: Table 2 unless the gains say
    otherwise); a user controller is given the nominal parameters of the rig. A built-in
    design steers travel through its pitch reference (its travel loop) when the
    scenario's reference has a travel profile, and leaves travel free otherwise (the
    paper's task).
    """
    if cfg.controller is not None:
        from heli_mj.loop.factory import load_controller

        return load_controller(
            cfg.controller,
            cfg.rig_preset().params,
            cfg.dt_control,
            base,
            rig=rig_info(cfg),
            controller_params=cfg.controller_params,
        ), None
    gains = gains if gains is not None else resolve_gains(cfg.gains, cfg.design)
    scenario = scenario if scenario is not None else resolve_case(cfg.case, cfg)
    travel = scenario.reference is not None and scenario.reference.has_axis("travel")
    return make_controller(
        cfg.design, gains, gains.design_params(), cfg.dt_control, TravelLoop() if travel else None
    ), gains


def _mujoco_model(cfg: RunConfig, params: HeliParams) -> tuple[mujoco.MjModel, str]:
    """The MuJoCo model of ``cfg`` and its MJCF text, or one line of why MuJoCo cannot
    build it."""
    from heli_mj.plants.rig import build_spec, effective_mismatch

    preset = cfg.rig_preset()
    try:
        spec = build_spec(
            params,
            effective_mismatch(preset, cfg.mismatch),
            timestep=cfg.dt_plant,
            preset=preset,
        )
        return spec.compile(), spec.to_xml()
    except ValueError as exc:  # MuJoCo's compiler: "Error: ... Element name 'x', id 6, line 84"
        what = " ".join(str(exc).split()).removeprefix("Error: ")
        if "inertia must satisfy" in what:
            what = (
                "the inertias J_eps, J_p, J_lambda do not make a rigid body: each principal "
                "moment of a body must be at most the sum of the other two"
            )
        raise ConfigError(
            f"plant_params/mismatch: MuJoCo cannot build the rig with these values ({what})"
        ) from None


@dataclass(frozen=True)
class ResolvedRun:
    """A :class:`~heli_mj.settings.RunConfig` with everything it names resolved (module
    docstring). Made by :func:`resolve_run`; never changed (a variant is a new one)."""

    config: RunConfig
    scenario: RunScenario
    """The case, parsed once, with the run's ``fault_scale`` and ``fault_shift_s``."""
    preset: RigPreset
    """The rig (a preset or a rig file's), looked up once."""
    params: HeliParams
    """The plant's parameters: the rig's nominal ones with ``plant_params``."""
    gains: Gains | None
    """A built-in design's gains; None for a user controller."""
    model: mujoco.MjModel | None = None
    """The MuJoCo model, once built (:meth:`with_model`); None: the plant builds its own."""
    xml: str | None = None
    """The MJCF text of ``model`` (the MCAP's attachment, the video's scene)."""

    def with_model(self) -> ResolvedRun:
        """The same run with its MuJoCo model built (a no-op for the analytic plant)."""
        if self.config.plant != "mujoco" or self.model is not None:
            return self
        model, xml = _mujoco_model(self.config, self.params)
        return dataclasses.replace(self, model=model, xml=xml)

    def with_gains(self, gains: Gains | None = None) -> ResolvedRun:
        """The same run with a built-in design's gains: ``gains``, else those it holds, else
        resolved now (a no-op for a user controller)."""
        if self.config.controller is not None or (gains is None and self.gains is not None):
            return self
        if gains is None:
            gains = resolve_gains(self.config.gains, self.config.design)
        return dataclasses.replace(self, gains=gains)

    def make_plant(self) -> AnalyticPlant | MujocoPlant:
        """A fresh plant of this run (on :attr:`model` when it is built)."""
        return make_plant(self.config, self.params, self.model)

    def make_controller(self, base: Path | None = None) -> Any:
        """A fresh controller of this run: its user controller (loaded now), else its
        design with :attr:`gains`."""
        controller, _ = make_run_controller(self.config, self.gains, base, self.scenario)
        return controller

    def reference(self) -> ResolvedRun:
        """The same run on the analytic model (the overlay, ``heli-mj compare``): the same
        scenario, rig, parameters and gains, nothing resolved again."""
        return dataclasses.replace(self, config=self.config.reference(), model=None, xml=None)


def resolve_run(
    cfg: RunConfig | ResolvedRun,
    *,
    gains: Gains | None = None,
    scenario: RunScenario | None = None,
    with_gains: bool = True,
) -> ResolvedRun:
    """``cfg`` resolved (module docstring); a :class:`ResolvedRun` is returned as it is,
    with ``gains`` (or its design's, resolved now if it holds none) unless ``with_gains``
    is false.

    ``gains``: already resolved gains of ``cfg`` (a study ships them to its workers);
    ``scenario``: its already resolved scenario; ``with_gains=False`` leaves a built-in
    design's gains unresolved (None: a caller that brings its own controller). Raises
    :class:`ConfigError` (one line).
    """
    if isinstance(cfg, ResolvedRun):
        return cfg.with_gains(gains) if with_gains else cfg
    scenario = scenario if scenario is not None else resolve_case(cfg.case, cfg)
    if cfg.controller is not None:
        gains = None
    elif gains is None and with_gains:
        gains = resolve_gains(cfg.gains, cfg.design)
    try:
        params = cfg.plant_heli_params()
    except ValueError as exc:  # validated already: only a rig file edited since
        raise ConfigError(str(exc)) from None
    return ResolvedRun(cfg, scenario, cfg.rig_preset(), params, gains)
