"""One experiment: a validated :class:`~heli_mj.settings.RunConfig` in, a trajectory and
its metrics out.

``run_experiment`` builds the plant, the controller (a built-in design with its gains,
or a user controller), the scenario (actuator faults, sensor faults, reference), the
sensor chain and the command path from the configuration and calls
:func:`heli_mj.loop.simulate.simulate`; ``write_outputs`` puts ``metrics.json``,
``gains.json``, ``scenario.toml`` and ``config.json`` in a run folder, each written
completely or not at all.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from heli_mj.loop.controller import controller_name
from heli_mj.loop.simulate import simulate
from heli_mj.records.files import atomic_write
from heli_mj.records.metrics import compute_metrics
from heli_mj.records.trajectory import Trajectory
from heli_mj.scenario import RunScenario, resolve_scenario
from heli_mj.settings import (
    GAIN_SOURCES,
    PLANTS,
    ConfigError,
    RunConfig,
    analytic_step,
    label,
)
from heli_mj_controllers.designs import TravelLoop, make_controller
from heli_mj_controllers.faults import ScenarioError
from heli_mj_controllers.gains import Gains, GainsError, paper_gains
from heli_mj_controllers.params import HeliParams

__all__ = [
    "ConfigError",
    "Experiment",
    "GAIN_SOURCES",
    "PLANTS",
    "RunConfig",
    "analytic_step",
    "make_plant",
    "resolve_case",
    "resolve_gains",
    "run_experiment",
    "write_outputs",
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
    for name, op in (("fault_scale", "scaled"), ("fault_shift_s", "shifted")):
        value = getattr(cfg, name, None)
        if value is None or value == (1.0 if name == "fault_scale" else 0.0):
            continue
        try:
            scenario = getattr(scenario, op)(value)
        except (ScenarioError, ValueError) as exc:
            raise ConfigError(f"{name}: {exc} (of {case})") from None
    return scenario


def make_plant(cfg: RunConfig, params: HeliParams, model: Any = None):
    """The plant of ``cfg`` with ``params``, built as ``cfg.rig``."""
    from heli_mj.plants.presets import get_preset

    preset = get_preset(cfg.rig)
    if cfg.plant == "analytic":
        from heli_mj.plants.analytic import NOMINAL_TRAVEL, AnalyticPlant, ControlModel, TravelModel

        terms = preset.control_model_terms()
        coefficients = preset.travel_inertia(params)
        travel = NOMINAL_TRAVEL if coefficients is None else TravelModel(*coefficients)
        try:
            return AnalyticPlant(
                params,
                dt_control=cfg.dt_control,
                dt=cfg.dt_plant or 1e-3,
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


def rig_info(cfg: RunConfig) -> Any:
    """The rig of ``cfg`` as a user controller's factory sees it
    (:class:`heli_mj.loop.rig_info.RigInfo`): the preset's nominal rig with the parameters a
    user controller is given, the control period, the encoders and the command limit the
    run applies. Nothing of the run's mismatch or faults."""
    from heli_mj.loop.rig_info import describe_rig
    from heli_mj.plants.presets import get_preset

    preset = get_preset(cfg.rig)
    return describe_rig(
        preset,
        preset.params,
        cfg.dt_control,
        plant=cfg.plant,
        encoder_counts=tuple(cfg.sensor.encoder_counts),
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
        from heli_mj.plants.presets import get_preset

        return load_controller(
            cfg.controller,
            get_preset(cfg.rig).params,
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


@dataclass
class Experiment:
    config: RunConfig
    gains: Gains | None
    scenario: RunScenario
    trajectory: Trajectory
    metrics: dict[str, Any]
    plant: Any = None
    controller: Any = None


def design_label(cfg: RunConfig, controller: Any = None) -> str:
    """How a run names its controller: the design, or the user controller's spec."""
    return cfg.design if cfg.controller is None else cfg.controller


def run_experiment(
    cfg: RunConfig,
    *,
    gains: Gains | None = None,
    model: Any = None,
    controller: Any = None,
    **simulate_kw: Any,
) -> Experiment:
    """Build everything ``cfg`` names and run it (see the module docstring).

    ``model`` is a prebuilt MuJoCo model for the MuJoCo plant (default: built from
    ``cfg``); ``controller`` replaces the one ``cfg`` names; ``simulate_kw`` go to
    :func:`heli_mj.loop.simulate.simulate` (streaming, stop).
    """
    params = cfg.plant_heli_params()
    scenario = resolve_case(cfg.case, cfg)
    if controller is None:
        controller, gains = make_run_controller(cfg, gains, scenario=scenario)
    plant = make_plant(cfg, params, model)
    simulate_kw.setdefault("loop", cfg.loop)
    try:
        traj = simulate(
            plant,
            controller,
            scenario.faults,
            cfg.x0(),
            cfg.duration,
            sensor=cfg.sensor_chain(),
            seed=cfg.seed,
            command_path=cfg.command_path(),
            sensor_fault_table=scenario.sensor_table(),
            reference_table=scenario.reference_table(),
            **simulate_kw,
        )
    finally:
        close = getattr(controller, "close", None)
        if callable(close):  # optional: a controller that holds an FMU, a socket
            close()
    metrics = compute_metrics(
        traj,
        u_max=params.u_max,
        plant=cfg.plant,
        case=scenario.name,
        design=design_label(cfg, controller),
        gains=label(cfg.gains) if cfg.controller is None else controller_name(controller),
        duration=cfg.duration,
        command_limit=cfg.command.limit_V,
    )
    if "realtime" in traj.meta:
        metrics.update(traj.meta["realtime"])
    if scenario.reference is not None:
        from heli_mj.records.tracking import tracking_metrics

        metrics["tracking"] = tracking_metrics(traj, scenario.reference, cfg.duration)
    if cfg.rig != "paper":
        metrics.update(trim_metrics(cfg, params, traj))
    return Experiment(cfg, gains, scenario, traj, metrics, plant, controller)


def trim_metrics(cfg: RunConfig, params: HeliParams, traj: Trajectory) -> dict[str, Any]:
    """What a rig that needs trim reports beside the metrics (the paper rig reports none,
    so its metrics stay as they were): the closed-form trim voltage per motor at
    elevation = pitch = 0 and the mean applied input over the last 5 s."""
    from heli_mj.plants.presets import get_preset

    tail = traj.u[traj.t >= traj.t[-1] - 5.0] if traj.n else traj.u
    mean = [float(v) for v in tail.mean(axis=0)] if len(tail) else None
    return {
        "rig": cfg.rig,
        "trim_V": get_preset(cfg.rig).trim_voltage(0.0, params),
        "mean_input_last5_V": mean,
    }


def replay_config(exp: Experiment) -> dict[str, Any]:
    """The configuration that replays ``exp`` from the files :func:`write_outputs` writes."""
    replay = exp.config.to_dict()
    replay.update(case="scenario.toml", fault_scale=1.0, fault_shift_s=0.0)
    if exp.gains is not None:
        replay["gains"] = "gains.json"
    if exp.config.rig.endswith(".toml"):  # a rig file: replayed from its flattened copy
        replay["rig"] = "rig.toml"
    return replay


def write_outputs(
    exp: Experiment,
    out: Path,
    extra: dict[str, Any] | None = None,
    replay: dict[str, Any] | None = None,
) -> dict[str, Path]:
    """metrics.json, gains.json (built-in designs), scenario.toml and config.json in ``out``.

    ``config.json`` holds two blocks: ``config``, the run as it was asked for (the case
    and gains as named on the command line or in a study), and ``replay``, the same run
    pointing at the files written beside it (the scenario already scaled and shifted,
    the gains that ran), which ``heli-mj run --config`` reads; ``replay`` changes that
    block (a user controller's file copied beside it).
    """
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "metrics": out / "metrics.json",
        "scenario": out / "scenario.toml",
        "config": out / "config.json",
    }
    atomic_write(paths["metrics"], json.dumps(exp.metrics, indent=2) + "\n")
    if exp.gains is not None:
        paths["gains"] = out / "gains.json"
        atomic_write(paths["gains"], json.dumps(exp.gains.to_dict(), indent=2) + "\n")
    atomic_write(paths["scenario"], exp.scenario.to_toml())
    rig_file = None
    if exp.config.rig.endswith(".toml"):
        from heli_mj.plants.rigfile import rig_record

        rig_file = rig_record(exp.config.rig)
        paths["rig"] = out / "rig.toml"
        atomic_write(paths["rig"], rig_file["flattened"])
    doc = {
        "config": exp.config.to_dict(),
        "replay": {**replay_config(exp), **(replay or {})},
        "about": "config: the run as asked for; replay: the same run from the files "
        "beside this one (heli-mj run --config config.json). x0_deg is "
        "[elevation, pitch, elevation rate, pitch rate] in deg and deg/s.",
    }
    if rig_file is not None:
        doc["rig_file"] = rig_file
    doc.update(extra or {})
    atomic_write(paths["config"], json.dumps(doc, indent=2) + "\n")
    return paths
