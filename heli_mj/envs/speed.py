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

Nothing here prints; :mod:`heli_mj.jobs.bench` turns the figures into rows.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

RL_OPTIONS = {"plant": "mujoco", "case": "case1", "action_space": "normalized",
              "observation": "flat", "info": "basic"}


def _best(fn: Callable[[], None], repeat: int, before: Callable[[], None] | None = None
          ) -> float:
    best = float("inf")
    for _ in range(repeat):
        if before is not None:
            before()
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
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
    ip = gymnasium.make("InvertedPendulum-v5").unwrapped
    ip.reset(seed=0)
    start = mujoco.MjData(ip.model)
    mujoco.mj_copyData(start, ip.model, ip.data)
    zero1 = np.zeros(1, dtype=np.float32)

    def ip_steps() -> None:
        for _ in range(steps):  # past termination too: the same physics as its bare run
            ip.step(zero1)

    def ip_restore() -> None:
        mujoco.mj_copyData(ip.data, ip.model, start)

    out["pendulum_step"] = _best(ip_steps, repeat, ip_restore) / steps
    out["pendulum_bare"] = _best(_bare(ip.model, start, steps, ip.frame_skip), repeat) / steps
    ip.close()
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
        out[f"{key}_step"] = _best(env_steps, repeat, env_reset) / steps
        env_reset()
        plant = env._plant
        out[f"{key}_bare"] = _best(_bare(plant.model, plant.data, steps,
                                         plant.substeps * env.periods), repeat) / steps
        out[f"{key}_physics_steps"] = float(plant.substeps * env.periods)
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

    out["rig"] = _best(rig_steps, repeat, rig.reset) / steps
    cart = suite.load("cartpole", "balance", task_kwargs={"random": 0})
    zero1 = np.zeros(1)
    limit = int(round(1000 * cart.control_timestep()))  # its 1000-step episodes

    def cart_steps() -> None:
        for _ in range(min(steps, limit - 1)):
            cart.step(zero1)

    out["cartpole"] = _best(cart_steps, repeat, cart.reset) / min(steps, limit - 1)
    return out


def vector_rates(n: int = 16, steps: int = 1000, repeat: int = 3) -> dict[str, float]:
    """Physics steps per second: ``vector`` (native, ``n`` rigs), ``sync``
    (``SyncVectorEnv`` of ``n``) and ``bare`` (one rig, ``mj_step`` alone), one core."""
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
    out = {"vector": physics / _best(vec_steps, repeat, vec_reset)}
    sync = gymnasium.vector.SyncVectorEnv(
        [lambda: Heli3DOFEnv(duration=duration, **RL_OPTIONS) for _ in range(n)])

    def sync_reset() -> None:
        sync.reset(seed=0)

    def sync_steps() -> None:
        for _ in range(steps):
            sync.step(zeros)

    sync_reset()
    sync.step(zeros)
    out["sync"] = physics / _best(sync_steps, repeat, sync_reset)
    sync.close()
    vec_reset()
    plant = vec.envs[0]._plant
    out["bare"] = steps * substeps / _best(_bare(plant.model, plant.data, steps * substeps, 1),
                                           repeat)
    vec.close()
    return out
