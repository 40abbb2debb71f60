"""The experiment model: recorded voltages replayed open loop through a plant.

A rollout builds the plant of a run (the analytic model or the MuJoCo rig, as the base
preset, with the candidate ``--set`` values; :func:`heli_mj.resolved.make_plant`,
the same constructor every run uses), starts it at rest at the first measured angles
(:func:`start_angles`: the experiment must start at rest, ``docs/identify.md``), and steps it one sample period at a time with the recorded
voltages held (zero-order hold: the plant's own period function, which saturates them as
the rig does). Sample ``k`` of the result is the plant's angles at ``t_k``, before the
voltages of sample ``k`` act. The paper's synthetic disturbance is off (a real rig has
none of it); sensor noise and quantisation belong to the data, not to the model.

A rollout whose plant diverges (MuJoCo warning, non-finite state) reads pi from there on,
and a candidate the plant refuses to be built with (a MuJoCo rig whose ``J_eps`` is below
what its helicopter and arm alone give, inside the box of a search) reads pi everywhere:
a large, finite residual that the fit moves away from.

The replay loop over the samples is compiled (:func:`replay_analytic`,
:func:`replay_mujoco`: the plants' own period functions called from numba, as the closed
loop calls them), 14 times faster than stepping the plant from Python on the analytic
model; the first use on a machine compiles it (about 10 s per plant, cached after).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from heli_mj.identify.data import ExperimentData
from heli_mj.plants.analytic import analytic_period
from heli_mj.plants.base import ANALYTIC_STEP_S, Plant, largest_step
from heli_mj.plants.mujoco_rig import mujoco_period
from heli_mj.plants.rig import mjcf_timestep
from heli_mj_controllers._jit import stage

#: The longest start of an experiment averaged for the initial angles, s.
START_WINDOW_S = 0.1
#: A change of either voltage larger than this ends the quiet start, V.
START_DV = 1e-3
#: A rate beyond this, rad/s, ends a replay as diverged.
RATE_LIMIT = 1e3
#: Plant steps: the analytic plant at most 1 ms, MuJoCo at most 0.5 ms (the run defaults,
#: from their one source each).
MAX_STEP = {"analytic": ANALYTIC_STEP_S, "mujoco": mjcf_timestep()}


@dataclass(frozen=True)
class ModelSpec:
    """Which plant the experiments are replayed through (picklable, for workers)."""

    plant: str
    """``analytic`` or ``mujoco``."""
    rig: str
    """The base preset (``paper``, ``quanser``, ...)."""


def plant_step(plant: str, dt: float) -> float:
    """The plant's step for a sample period ``dt``: a whole fraction of it."""
    return largest_step(dt, MAX_STEP[plant])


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
        {
            "plant": spec.plant,
            "rig": spec.rig,
            "dt_control": dt,
            "dt_plant": plant_step(spec.plant, dt),
            "disturbance_scale": 0.0,
            "plant_params": settings.get("plant_params", {}),
            "mismatch": settings.get("mismatch", {}) if spec.plant == "mujoco" else {},
        },
        "identify",
    )


def check_buildable(spec: ModelSpec, settings: dict[str, dict[str, float]], dt: float) -> None:
    """:class:`IdentifyError` (the plant's own line) if the start cannot be built."""
    from heli_mj.identify.errors import IdentifyError
    from heli_mj.resolved import make_plant
    from heli_mj.settings import ConfigError

    try:
        cfg = run_config(spec, settings, dt)
        make_plant(cfg, cfg.plant_heli_params())
    except (ConfigError, ValueError) as exc:
        raise IdentifyError(f"the start of the fit: {exc}") from None


def simulate(
    spec: ModelSpec, settings: dict[str, dict[str, float]], exp: ExperimentData
) -> np.ndarray:
    """The plant's [elevation, pitch, travel] at each sample of ``exp``, rad, (n, 3)."""
    from heli_mj.resolved import make_plant
    from heli_mj.settings import ConfigError

    try:
        cfg = run_config(spec, settings, exp.dt)
        plant: Plant = make_plant(cfg, cfg.plant_heli_params())
    except (ConfigError, ValueError):
        return np.full((exp.n, 3), math.pi)
    start = start_angles(exp)
    lim = cfg.plant_heli_params()
    x0 = np.array(
        [
            min(max(start[0], -lim.elev_limit), lim.elev_limit),
            min(max(start[1], -lim.pitch_limit), lim.pitch_limit),
            0.0,
            0.0,
            0.0 if not np.isfinite(start[2]) else start[2],
            0.0,
        ]
    )
    plant.reset(x0)
    out = np.full((exp.n, 3), math.pi)
    v = np.ascontiguousarray(exp.v, dtype=np.float64)
    t = np.ascontiguousarray(exp.t, dtype=np.float64)
    kern = plant.kernel()
    x = np.array(kern.x, dtype=np.float64)
    if kern.is_mujoco:
        arrays, warn, ix = kern.mj
        qpos, qvel, ctrl, qfrc, sdata, actf = arrays
        done = replay_mujoco(
            t, v, x, *kern.addresses, qpos, qvel, ctrl, qfrc, sdata, actf, warn, ix, kern.pf, out
        )
    else:
        done = replay_analytic(t, v, x, kern.pf, kern.stops, out)
    out[done:] = math.pi
    return out


def _sane(x: np.ndarray) -> bool:
    return (
        math.isfinite(x[0])
        and math.isfinite(x[1])
        and math.isfinite(x[4])
        and abs(x[2]) < RATE_LIMIT
        and abs(x[3]) < RATE_LIMIT
    )


_sane = stage(_sane)


def replay_analytic(
    t: np.ndarray, v: np.ndarray, x: np.ndarray, pf: np.ndarray, stops: bool, out: np.ndarray
) -> int:
    """Angles of the analytic plant from ``x`` with ``v[k]`` held over ``[t_k, t_k+1)`` into
    ``out`` (n, 3); returns the samples written (fewer: the plant diverged there)."""
    x_next = np.empty(6)
    u = np.empty(2)
    contact = np.zeros(2, dtype=np.bool_)
    n = t.shape[0]
    for k in range(n):
        if not _sane(x):
            return k
        out[k, 0] = x[0]
        out[k, 1] = x[1]
        out[k, 2] = x[4]
        if k + 1 < n:
            analytic_period(t[k], v[k], x, pf, stops, x_next, u, contact)
            for i in range(6):
                x[i] = x_next[i]
    return n


replay_analytic = stage(replay_analytic)


def replay_mujoco(
    t: np.ndarray,
    v: np.ndarray,
    x: np.ndarray,
    step: int,
    m_addr: int,
    d_addr: int,
    qpos: np.ndarray,
    qvel: np.ndarray,
    ctrl: np.ndarray,
    qfrc: np.ndarray,
    sdata: np.ndarray,
    actf: np.ndarray,
    warn: np.ndarray,
    ix: np.ndarray,
    pf: np.ndarray,
    out: np.ndarray,
) -> int:
    """:func:`replay_analytic` on the MuJoCo rig (its MjData already reset to ``x``); a
    MuJoCo warning ends it like a divergence."""
    x_next = np.empty(6)
    u = np.empty(2)
    contact = np.zeros(2, dtype=np.bool_)
    extra = np.zeros(4)
    n = t.shape[0]
    for k in range(n):
        if not _sane(x):
            return k
        out[k, 0] = x[0]
        out[k, 1] = x[1]
        out[k, 2] = x[4]
        if k + 1 < n:
            code = mujoco_period(
                t[k],
                v[k],
                step,
                m_addr,
                d_addr,
                qpos,
                qvel,
                ctrl,
                qfrc,
                sdata,
                actf,
                warn,
                ix,
                pf,
                x_next,
                u,
                contact,
                extra,
            )
            for i in range(6):
                x[i] = x_next[i]
            if code != 0:
                return k + 1
    return n


replay_mujoco = stage(replay_mujoco)


def rollout_batch(task: dict[str, Any]) -> list[list[np.ndarray]]:
    """Worker entry point: every candidate of ``task["candidates"]`` (settings tables) on
    every experiment of ``task["experiments"]``: ``[[angles per experiment] per candidate]``."""
    spec = task["spec"]
    return [
        [simulate(spec, settings, exp) for exp in task["experiments"]]
        for settings in task["candidates"]
    ]
