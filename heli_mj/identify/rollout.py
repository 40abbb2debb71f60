"""The experiment model: recorded voltages replayed open loop through a plant.

A rollout builds the plant of a run (the analytic model or the MuJoCo rig, as the base
preset, with the candidate ``--set`` values; :func:`heli_mj.jobs.experiment.make_plant`,
the same constructor every run uses), starts it at rest at the first measured angles
(:func:`start_angles`: the experiment must start at rest, ``docs/identify.md``), and steps it one sample period at a time with the recorded
voltages held (zero-order hold: the plant's own period function, which saturates them as
the rig does). Sample ``k`` of the result is the plant's angles at ``t_k``, before the
voltages of sample ``k`` act. The paper's synthetic disturbance is off (a real rig has
none of it); sensor noise and quantisation belong to the data, not to the model.

A rollout whose plant diverges (MuJoCo warning, non-finite state) reads pi from there on:
a large, finite residual that the fit moves away from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_mj.identify.data import ExperimentData

#: The longest start of an experiment averaged for the initial angles, s.
START_WINDOW_S = 0.1
#: A change of either voltage larger than this ends the quiet start, V.
START_DV = 1e-3
#: Plant steps: the analytic plant at most 1 ms, MuJoCo at most 0.5 ms (the run defaults).
MAX_STEP = {"analytic": 1e-3, "mujoco": 5e-4}


@dataclass(frozen=True)
class ModelSpec:
    """Which plant the experiments are replayed through (picklable, for workers)."""

    plant: str
    """``analytic`` or ``mujoco``."""
    rig: str
    """The base preset (``paper``, ``quanser``, ...)."""


def plant_step(plant: str, dt: float) -> float:
    """The plant's step for a sample period ``dt``: a whole fraction of it."""
    return dt / math.ceil(dt / MAX_STEP[plant] - 1e-9)


def start_angles(exp: ExperimentData) -> np.ndarray:
    """The initial [elevation, pitch, travel] of an experiment that starts at rest.

    Least squares of ``a + c t^2`` (at rest: no linear term) over the samples before the
    voltages first change, at most :data:`START_WINDOW_S` and at least 3 samples: the value
    ``a`` at ``t = 0``, less noisy than the first sample, and exact for a response that
    starts from rest under constant voltages (a free response, released at ``t = 0``).
    """
    changed = np.abs(exp.v - exp.v[0]).max(axis=1) > START_DV
    first = int(np.argmax(changed)) if changed.any() else exp.n
    k = max(3, min(first, int(START_WINDOW_S / exp.dt) + 1))
    t = exp.t[:k] - exp.t[0]
    A = np.column_stack([np.ones(k), t * t])
    out = np.full(3, np.nan)
    for i in range(3):
        y = exp.angles[:k, i]
        if np.isfinite(y).all():
            out[i] = np.linalg.lstsq(A, y, rcond=None)[0][0]
    return out


def run_config(spec: ModelSpec, settings: dict[str, dict[str, float]], dt: float) -> Any:
    from heli_mj.settings import RunConfig

    return RunConfig.from_dict(
        {"plant": spec.plant, "rig": spec.rig, "dt_control": dt,
         "dt_plant": plant_step(spec.plant, dt), "disturbance_scale": 0.0,
         "plant_params": settings.get("plant_params", {}),
         "mismatch": settings.get("mismatch", {}) if spec.plant == "mujoco" else {}},
        "identify")


def simulate(spec: ModelSpec, settings: dict[str, dict[str, float]],
             exp: ExperimentData) -> np.ndarray:
    """The plant's [elevation, pitch, travel] at each sample of ``exp``, rad, (n, 3)."""
    from heli_mj.jobs.experiment import make_plant

    cfg = run_config(spec, settings, exp.dt)
    plant = make_plant(cfg, cfg.plant_heli_params())
    start = start_angles(exp)
    lim = cfg.plant_heli_params()
    x0 = np.array([min(max(start[0], -lim.elev_limit), lim.elev_limit),
                   min(max(start[1], -lim.pitch_limit), lim.pitch_limit), 0.0, 0.0,
                   0.0 if not np.isfinite(start[2]) else start[2], 0.0])
    plant.reset(x0)
    n = exp.n
    out = np.full((n, 3), math.pi)
    v = np.ascontiguousarray(exp.v)
    t = exp.t
    step = plant.step
    for k in range(n):
        x = plant.x
        if not (math.isfinite(x[0]) and math.isfinite(x[1]) and abs(x[2]) < 1e3
                and abs(x[3]) < 1e3):
            break
        out[k, 0], out[k, 1], out[k, 2] = x[0], x[1], x[4]
        if k + 1 < n:
            step(float(t[k]), v[k])
            if getattr(plant, "_code", 0):  # a MuJoCo warning: the run is over
                out[k + 1:] = math.pi
                break
    return out


def rollout_batch(task: dict[str, Any]) -> list[list[np.ndarray]]:
    """Worker entry point: every candidate of ``task["candidates"]`` (settings tables) on
    every experiment of ``task["experiments"]``: ``[[angles per experiment] per candidate]``."""
    spec = task["spec"]
    return [[simulate(spec, settings, exp) for exp in task["experiments"]]
            for settings in task["candidates"]]
