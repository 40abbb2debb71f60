"""A native vector environment: N rigs stepped in one compiled call.

``gymnasium.make_vec("heli_mj/Heli3DOF-v0", num_envs=16, vectorization_mode="vector_entry_point",
...)`` or :class:`Heli3DOFVectorEnv` directly. Each sub-environment is a
:class:`heli_mj.envs.gym_env.Heli3DOFEnv` with the same options (its reset, seeding,
options and spaces are that environment's); a step hands every rig's episode to
:func:`heli_mj.envs.stepping.held_steps`, which runs the loop's own periods of all N in
compiled code, so Python is entered once per vector step, not N times. Observations
are the flat float32 ``(N, 13)`` array (``observation="flat"``) or a dict of ``(N, 6)``,
``(N, 6)``, ``(N, 1)`` float64 arrays; an episode that ends is reset at the next step
(Gymnasium's ``NEXT_STEP`` autoreset: that step ignores its action, returns the first
observation and reward 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from heli_mj.envs import core
from heli_mj.envs.gym_env import Heli3DOFEnv
from heli_mj.envs.stepping import O_CODE, O_LEN, held_steps, typed_list


class Heli3DOFVectorEnv(VectorEnv):
    """``num_envs`` rigs with the same options (:mod:`heli_mj.envs.core`), one compiled step."""

    def __init__(self, num_envs: int = 16, reward: Any = None, **options: Any) -> None:
        from heli_mj.settings import ConfigError

        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(
                f"environment options: num_envs: expected an integer >= 1, got {num_envs!r}"
            )
        if "render_mode" in options:
            raise ConfigError(
                "environment options: render_mode: the vector environment does "
                "not render (render one Heli3DOFEnv instead)"
            )
        self.envs = [Heli3DOFEnv(reward=reward, **options) for _ in range(num_envs)]
        first = self.envs[0]
        self.num_envs = num_envs
        self.single_action_space = first.action_space
        self.single_observation_space = first.observation_space
        self.action_space = batch_space(first.action_space, num_envs)
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.metadata = {
            "autoreset_mode": AutoresetMode.NEXT_STEP,
            "render_fps": first.metadata["render_fps"],
        }
        self.render_mode = None
        self._flat = first.spec_options.observation == "flat"
        self._periods = first.periods
        self._list: Any = None
        self._scale = np.ones(num_envs)
        self._out = np.zeros((num_envs, O_LEN))
        self._ended = np.zeros(num_envs, dtype=np.bool_)
        self._any_ended = False

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed if isinstance(seed, int) else None)
        seeds = (
            list(seed)
            if isinstance(seed, list | tuple)
            else [None if seed is None else seed + i for i in range(self.num_envs)]
        )
        if len(seeds) != self.num_envs:
            from heli_mj.settings import ConfigError

            raise ConfigError(
                f"environment options: seed: {len(seeds)} seeds for {self.num_envs} environments"
            )
        for env, s in zip(self.envs, seeds, strict=True):
            env.reset(seed=s, options=options)
        self._list = typed_list([env._tuple for env in self.envs])
        self._scale[:] = [env._scale for env in self.envs]
        self._ended[:] = False
        self._any_ended = False
        return self._observations(self._flat_now()), {}

    def _flat_now(self) -> np.ndarray:
        n = self.num_envs
        flat = np.empty((n, core.FLAT_SIZE), dtype=np.float32)
        held_steps(
            self._list,
            np.zeros((n, 2)),
            self._scale,
            0,
            np.zeros(n, dtype=np.bool_),
            self._out,
            flat,
            np.empty(n),
            np.empty(n, dtype=np.bool_),
            np.empty(n, dtype=np.bool_),
        )
        return flat

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._list is None:
            raise RuntimeError("call reset() before step()")
        u = actions
        if type(u) is not np.ndarray or u.dtype.kind != "f" or u.shape != (self.num_envs, 2):
            u = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
        ended = self._ended
        if self._any_ended:  # NEXT_STEP autoreset: these start again and ignore their action
            for i in np.flatnonzero(ended):
                env = self.envs[i]
                env.reset()
                self._list[i] = env._tuple
                self._scale[i] = env._scale
        n = self.num_envs
        flat = np.empty((n, core.FLAT_SIZE), dtype=np.float32)
        rewards = np.empty(n)
        terminated = np.empty(n, dtype=np.bool_)
        truncated = np.empty(n, dtype=np.bool_)
        self._any_ended = held_steps(
            self._list,
            u,
            self._scale,
            self._periods,
            ended,
            self._out,
            flat,
            rewards,
            terminated,
            truncated,
        )
        info: dict[str, Any] = {}
        if self._any_ended and terminated.any():
            from heli_mj.plants.base import divergence_reason

            info["diverged_reason"] = np.array(
                [divergence_reason(int(c)) for c in self._out[:, O_CODE]], dtype=object
            )
            info["_diverged_reason"] = terminated
        return self._observations(flat), rewards, terminated, truncated, info

    def _observations(self, flat: np.ndarray) -> Any:
        if self._flat:
            return flat
        return {
            "y": np.array([e._episode.y for e in self.envs]),
            "r": np.array([e._episode.r for e in self.envs]),
            "t": np.array([[float(e._kk[0]) * e._episode.Ts] for e in self.envs]),
        }

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
