"""Speed of the environments against their peers' own, measured side by side (the bench).

Every figure is the best of ``repeat`` timed runs in this process, so the ratios the
bench reads compare measurements taken minutes apart on the same machine:

- :func:`gymnasium_overhead`: the cost of an environment step beyond its physics (its
  wall time minus that of bare ``mj_step`` calls advancing the same model from the same
  state by the same physics steps) of Gymnasium's own ``InvertedPendulum-v5`` and of
  this rig's environment, with the RL options (normalised actions, flat observation,
  basic info) at one control period, and the rig's share of bare at a 10 ms period;
- :func:`dm_control_steps`: a step of this rig's dm_control environment and of
  dm_control's own ``cartpole`` ``balance``;
- :func:`vector_rates`: physics steps per second of the native vector environment of
  ``n`` rigs, of ``SyncVectorEnv`` over ``n`` single ones, and of bare ``mj_step``.

Nothing here prints; :mod:`heli_mj.bench` turns the figures into rows.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

RL_OPTIONS: dict[str, Any] = {
    "plant": "mujoco",
    "case": "case1",
    "action_space": "normalized",
    "observation": "flat",
    "info": "basic",
}


def _best(
    runs: dict[str, tuple[Callable[[], None], Callable[[], None] | None]], repeat: int
) -> dict[str, float]:
    """Best wall seconds of each ``(run, before)`` of ``runs``, interleaved ``repeat`` times.

    Interleaving puts each run and its bare reference side by side in time, so a busy
    machine slows both alike instead of whichever ran during the busy minute.
    """
    best = dict.fromkeys(runs, float("inf"))
    for _ in range(repeat):
        for name, (fn, before) in runs.items():
            if before is not None:
                before()
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def _bare(model: Any, data: Any, calls: int, nstep: int) -> Callable[[], None]:
    """``calls`` Python calls of ``mj_step(model, copy of data, nstep)`` (from data's state)."""
    scratch = mujoco.MjData(model)

    def run() -> None:
        mujoco.mj_copyData(scratch, model, data)
        for _ in range(calls):
            mujoco.mj_step(model, scratch, nstep)

    return run


def _rig_env(steps: int, **options: Any) -> Any:
    from heli_mj.envs.gym_env import Heli3DOFEnv

    period = options.get("action_period") or 1e-3
    return Heli3DOFEnv(duration=(steps + 1) * period, **{**RL_OPTIONS, **options})


def gymnasium_overhead(steps: int = 4000, repeat: int = 3) -> dict[str, float]:
    """Seconds per step: ``*_step`` (the env), ``*_bare`` (its physics alone) for
    ``pendulum`` (InvertedPendulum-v5), ``rig`` (1 ms) and ``rig10`` (10 ms action period)."""
    import gymnasium

    out: dict[str, float] = {}
    from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

    ip = gymnasium.make("InvertedPendulum-v5").unwrapped
    if not isinstance(ip, MujocoEnv):  # gymnasium's own MuJoCo environment, always
        raise TypeError(f"InvertedPendulum-v5 is a {type(ip).__name__}, not a MujocoEnv")
    ip.reset(seed=0)
    start = mujoco.MjData(ip.model)
    mujoco.mj_copyData(start, ip.model, ip.data)
    zero1 = np.zeros(1, dtype=np.float32)

    def ip_steps() -> None:
        for _ in range(steps):  # past termination too: the same physics as its bare run
            ip.step(zero1)

    def ip_restore() -> None:
        mujoco.mj_copyData(ip.data, ip.model, start)

    runs: dict[str, Any] = {
        "pendulum_step": (ip_steps, ip_restore),
        "pendulum_bare": (_bare(ip.model, start, steps, ip.frame_skip), None),
    }
    for key, period in (("rig", None), ("rig10", 0.01)):
        env = _rig_env(steps, action_period=period)
        zero2 = np.zeros(2, dtype=np.float32)

        def env_steps(env: Any = env, zero2: np.ndarray = zero2) -> None:
            for _ in range(steps):
                env.step(zero2)

        def env_reset(env: Any = env) -> None:
            env.reset(seed=0)

        env_reset()
        env.step(zero2)  # compile or load the step
        env_reset()
        plant = env._plant
        start_rig = mujoco.MjData(plant.model)
        mujoco.mj_copyData(start_rig, plant.model, plant.data)
        runs[f"{key}_step"] = (env_steps, env_reset)
        runs[f"{key}_bare"] = (
            _bare(plant.model, start_rig, steps, plant.substeps * env.periods),
            None,
        )
        out[f"{key}_physics_steps"] = float(plant.substeps * env.periods)
    out.update({k: v / steps for k, v in _best(runs, repeat).items()})
    ip.close()
    return out


def dm_control_steps(steps: int = 2000, repeat: int = 3) -> dict[str, float]:
    """Seconds per step of this rig's dm_control environment and of dm_control's cartpole."""
    from dm_control import suite

    from heli_mj.envs.dmc import make_environment

    out: dict[str, float] = {}
    rig = make_environment(seed=0, case="case1", duration=(steps + 1) * 1e-3)
    zero2 = np.zeros(2)
    rig.reset()
    rig.step(zero2)

    def rig_steps() -> None:
        for _ in range(steps):
            rig.step(zero2)

    cart = suite.load("cartpole", "balance", task_kwargs={"random": 0})
    zero1 = np.zeros(1)
    limit = int(round(1000 * cart.control_timestep()))  # its 1000-step episodes

    def cart_steps() -> None:
        for _ in range(min(steps, limit - 1)):
            cart.step(zero1)

    best = _best({"rig": (rig_steps, rig.reset), "cartpole": (cart_steps, cart.reset)}, repeat)
    out["rig"] = best["rig"] / steps
    out["cartpole"] = best["cartpole"] / min(steps, limit - 1)
    return out


def vector_rates(n: int = 16, steps: int = 1000, repeat: int = 3) -> dict[str, float]:
    """Physics steps per second: ``vector`` (native, ``n`` rigs), ``sync``
    (``SyncVectorEnv`` of ``n``) and ``bare`` (``mj_step`` alone advancing each of the
    ``n`` rigs from its own start by the same physics steps, one rig after the other),
    one core."""
    import gymnasium

    from heli_mj.envs.gym_env import Heli3DOFEnv
    from heli_mj.envs.vector import Heli3DOFVectorEnv

    duration = (steps + 1) * 1e-3
    vec = Heli3DOFVectorEnv(n, duration=duration, **RL_OPTIONS)
    zeros = np.zeros((n, 2), dtype=np.float32)

    def vec_reset() -> None:
        vec.reset(seed=0)

    def vec_steps() -> None:
        for _ in range(steps):
            vec.step(zeros)

    vec_reset()
    vec.step(zeros)
    substeps = vec.envs[0]._plant.substeps
    physics = n * steps * substeps
    sync = gymnasium.vector.SyncVectorEnv(
        [lambda: Heli3DOFEnv(duration=duration, **RL_OPTIONS) for _ in range(n)]
    )

    def sync_reset() -> None:
        sync.reset(seed=0)

    def sync_steps() -> None:
        for _ in range(steps):
            sync.step(zeros)

    sync_reset()
    sync.step(zeros)
    vec_reset()
    bares = []  # each rig's own physics from its own start, one rig after the other
    for env in vec.envs:
        start = mujoco.MjData(env._plant.model)
        mujoco.mj_copyData(start, env._plant.model, env._plant.data)
        bares.append(_bare(env._plant.model, start, steps * substeps, 1))

    def bare_all() -> None:
        for run in bares:
            run()

    best = _best(
        {
            "vector": (vec_steps, vec_reset),
            "sync": (sync_steps, sync_reset),
            "bare": (bare_all, None),
        },
        repeat,
    )
    sync.close()
    vec.close()
    return {k: physics / v for k, v in best.items()}
