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
from heli_mj.resolved import (
    ResolvedRun,
    make_plant,
    make_run_controller,
    resolve_case,
    resolve_gains,
    resolve_run,
    rig_info,
)
from heli_mj.scenario import RunScenario
from heli_mj.settings import (
    GAIN_SOURCES,
    PLANTS,
    ConfigError,
    RunConfig,
    analytic_step,
    label,
)
from heli_mj_controllers.gains import Gains

__all__ = [
    "ConfigError",
    "Experiment",
    "GAIN_SOURCES",
    "PLANTS",
    "RunConfig",
    "analytic_step",
    "ResolvedRun",
    "make_plant",
    "make_run_controller",
    "resolve_case",
    "resolve_gains",
    "resolve_run",
    "rig_info",
    "run_experiment",
    "write_outputs",
]
# make_plant, make_run_controller, resolve_case, resolve_gains and rig_info live in
# heli_mj.resolved (below the jobs, for the environments too); they are named here as
# well, where docs/controllers.md and the examples have always found them.


@dataclass
class Experiment:
    config: RunConfig
    gains: Gains | None
    scenario: RunScenario
    trajectory: Trajectory
    metrics: dict[str, Any]
    run: ResolvedRun
    """The run as resolved once (its rig, parameters, model)."""
    plant: Any = None
    controller: Any = None


def design_label(cfg: RunConfig, controller: Any = None) -> str:
    """How a run names its controller: the design, or the user controller's spec."""
    return cfg.design if cfg.controller is None else cfg.controller


def run_experiment(
    cfg: RunConfig | ResolvedRun,
    *,
    gains: Gains | None = None,
    model: Any = None,
    controller: Any = None,
    **simulate_kw: Any,
) -> Experiment:
    """Build everything ``cfg`` names and run it (see the module docstring).

    ``cfg`` is a run's settings or the run already resolved
    (:func:`heli_mj.resolved.resolve_run`, which then is not repeated); ``gains`` are its
    gains already resolved; ``model`` is a prebuilt MuJoCo model for the MuJoCo plant
    (default: the resolved run's, else built from ``cfg``); ``controller`` replaces the
    one ``cfg`` names; ``simulate_kw`` go to :func:`heli_mj.loop.simulate.simulate`
    (streaming, stop).
    """
    run = resolve_run(cfg, gains=gains, with_gains=controller is None)
    cfg, params, scenario = run.config, run.params, run.scenario
    gains = run.gains
    if controller is None:
        controller = run.make_controller()
    plant = make_plant(cfg, params, model if model is not None else run.model)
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
        metrics.update(trim_metrics(run, traj))
    return Experiment(cfg, gains, scenario, traj, metrics, run, plant, controller)


def trim_metrics(run: ResolvedRun, traj: Trajectory) -> dict[str, Any]:
    """What a rig that needs trim reports beside the metrics (the paper rig reports none,
    so its metrics stay as they were): the closed-form trim voltage per motor at
    elevation = pitch = 0 and the mean applied input over the last 5 s."""
    tail = traj.u[traj.t >= traj.t[-1] - 5.0] if traj.n else traj.u
    mean = [float(v) for v in tail.mean(axis=0)] if len(tail) else None
    return {
        "rig": run.config.rig,
        "trim_V": run.preset.trim_voltage(0.0, run.params),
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
