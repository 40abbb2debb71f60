"""The rig as a Gymnasium environment: ``gymnasium.make("heli_mj/Heli3DOF-v0")``.

One step is ``action_period`` of heli-mj's own loop (one control period by default)
with the action held as the controller's output: the loop's own period functions,
compiled whole (:mod:`heli_mj.envs.stepping`). See :mod:`heli_mj.envs.core` and
``docs/envs.md`` for the spaces, the reward, the end of an episode and the options.
``reset(seed=..., options={...})`` can choose the case or a scenario file, the plant,
its parameters and the mismatch options, the sensor and command chains, the reference,
and draw them from study-file variable forms (domain randomisation). ``info`` carries
the true state, the actuator fault, the applied input, saturation and stop contact
(``info="full"``, the default) or only the time and the divergence reason (``"basic"``).
``render_mode="rgb_array"`` renders the rig headless (EGL); ``render_fps`` is one frame
per step at the simulated rate, so ``RecordVideo`` plays in real time.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from heli_mj.envs import core

if TYPE_CHECKING:
    from heli_mj.resolved import ResolvedRun
from heli_mj.envs.stepping import (
    O_CODE,
    O_LEN,
    O_REWARD,
    entry_point,
    episode_tuple,
    held_first,
    typed_list,
)

_PLANT_KEYS = (
    "plant",
    "rig",
    "plant_params",
    "mismatch",
    "dt_control",
    "dt_plant",
    "disturbance_scale",
)


class Heli3DOFEnv(gym.Env):
    """The 3-DOF helicopter rig with heli-mj's faults, sensor chain, saturation and stops."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1000}

    def __init__(
        self,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera: str = "track",
        reward: Any = None,
        **options: Any,
    ) -> None:
        from heli_mj.settings import ConfigError

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        if "reward" in options:  # only by a dict of options: the keyword takes it otherwise
            raise ConfigError("environment options: reward given twice")
        self.render_mode = render_mode
        self.spec_options = core.Spaces.of(options)
        self.defaults = {k: v for k, v in options.items() if k not in core.SPACE_OPTION_KEYS}
        self.reward_fn = core.Reward.of(reward)
        cfg = core.run_config(self.defaults)  # bad options fail here, not at the first reset
        core.reference_table(self.defaults.get("reference"), None)
        self.periods = self.spec_options.periods(cfg.dt_control)
        self.action_period = self.periods * cfg.dt_control
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.action_period}
        self.width, self.height, self.camera = width, height, camera
        self.u_max = cfg.plant_heli_params().u_max
        if self.spec_options.action_space == "normalized":
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self.action_space = spaces.Box(-self.u_max, self.u_max, shape=(2,), dtype=np.float64)
        if self.spec_options.observation == "flat":
            lo, hi = core.flat_bounds()
            self.observation_space = spaces.Box(lo, hi, dtype=np.float32)
        else:
            b = core.bounds()
            self.observation_space = spaces.Dict(
                {k: spaces.Box(b[k][0], b[k][1], dtype=np.float64) for k in ("y", "r", "t")}
            )
        self._episode: Any = None
        self._renderer: Any = None
        self._render_model: Any = None
        self._plant: Any = None
        self._plant_key: str | None = None
        self._seeded = False
        self._out = np.zeros(O_LEN)
        self.config: Any = None
        self.run: ResolvedRun | None = None
        """The episode's run, resolved once at reset."""

    # -- episode --------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        from heli_mj.resolved import resolve_run
        from heli_mj.settings import ConfigError

        options = dict(options or {})
        fixed = sorted(set(options) & set(core.SPACE_OPTION_KEYS))
        if fixed:
            hint = " (give reset(seed=...))" if "seed" in fixed else ""
            raise ConfigError(
                f"environment options: {', '.join(fixed)}: a constructor option, "
                f"fixed for the environment's life{hint}"
            )
        if seed is None and not self._seeded:
            seed = self.spec_options.seed
        super().reset(seed=seed)
        self._seeded = True
        merged = {**self.defaults, **options}
        reward = core.Reward.of(options["reward"]) if "reward" in options else self.reward_fn
        cfg = core.run_config(merged, self.np_random)
        if cfg.dt_control * self.periods != self.action_period:
            raise ConfigError("environment options: the control period cannot change at reset")
        u_max = cfg.plant_heli_params().u_max
        if self.spec_options.action_space == "volts" and u_max != self.u_max:
            raise ConfigError(
                f"environment options: the motor limit of this episode "
                f"({u_max:g} V) is not the action "
                f"space's ({self.u_max:g} V): give rig and params to the "
                "constructor, or use action_space='normalized'"
            )
        self.noise_seed = int(self.np_random.integers(2**31 - 1))
        cfg = cfg.replace(seed=self.noise_seed)
        self.config = cfg
        run = resolve_run(cfg, with_gains=False)  # the agent is the controller: no gains
        self.run = run
        self._u_max_run = run.params.u_max  # read by every step's info
        key = json.dumps({k: getattr(cfg, k) for k in _PLANT_KEYS}, sort_keys=True)
        if key != self._plant_key:  # a new rig only when its settings change
            self._plant, self._plant_key = run.make_plant(), key
        ep, n = core.episode(run, self._plant, merged.get("reference"))
        self._episode, self._n = ep, n  # n + 1 rows: the observation after the last period
        self.scenario = run.scenario
        self._tuple = episode_tuple(ep, n, reward.weights())
        self._list = typed_list([self._tuple])
        self._kk = self._tuple[0]
        self._scale = float(
            run.params.u_max if self.spec_options.action_space == "normalized" else 1.0
        )
        self._flat = self.spec_options.observation == "flat"
        self._full = self.spec_options.info == "full"
        self._entries: dict[Any, Any] = {}
        ep.observe(0)
        return self._obs(), self._info(0, None)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        kk = self._kk
        k = int(kk[0])
        if k >= self._n:
            raise RuntimeError("the episode is over: call reset()")
        u = action
        if type(u) is not np.ndarray or u.dtype.kind != "f" or u.shape != (2,):
            u = np.asarray(action, dtype=np.float64).reshape(2)
        out = self._out
        flat = np.empty(core.FLAT_SIZE, dtype=np.float32)
        step = self._entries.get(u.dtype)
        if step is None:  # the compiled step for this action dtype, without the dispatcher
            step = self._entries[u.dtype] = entry_point(
                held_first, self._list, u, self._scale, self.periods, out, flat
            )
        step(self._list, u, self._scale, self.periods, out, flat)
        code = int(out[O_CODE])
        terminated = code != 0
        truncated = (not terminated) and bool(kk[0] >= self._n)
        obs = flat if self._flat else self._obs()
        if self._full:
            info = self._info(code, k)
        elif terminated:
            from heli_mj.plants.base import divergence_reason

            info = {
                "t": float(kk[0] * self._episode.Ts),
                "diverged_reason": divergence_reason(code),
            }
        else:
            info = {}
        return obs, float(out[O_REWARD]), terminated, truncated, info

    def _obs(self) -> Any:
        ep = self._episode
        t = float(self._kk[0]) * ep.Ts
        if self._flat:
            return np.concatenate([ep.y, ep.r, [t]]).astype(np.float32)
        return core.observation(ep.y, ep.r, t)

    def _info(self, code: int, k: int | None) -> dict[str, Any]:
        from heli_mj.plants.base import divergence_reason

        ep = self._episode
        info: dict[str, Any] = {
            "t": float(self._kk[0]) * ep.Ts,
            "diverged_reason": divergence_reason(code),
        }
        if not self._full:
            return info
        info.update(x=ep.pk.x.copy(), noise_seed=self.noise_seed)
        last = int(self._kk[0]) - 1
        if k is not None and last >= k:  # the last period of this step
            row = ep.rec[last]
            u0, v, u = row[20:22], row[22:24], row[24:26]
            info.update(
                fault=(v - u0).copy(),
                command=u0.copy(),
                applied=u.copy(),
                saturated=np.abs(u) >= self._u_max_run - 1e-9,
                at_stop=ep.contact[last].copy(),
            )
        return info

    def trajectory(self) -> Any:
        """The episode so far as a heli-mj :class:`~heli_mj.records.trajectory.Trajectory`."""
        return self._episode.trajectory(int(self._kk[0]))

    # -- render ---------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        import mujoco

        if self._renderer is None:
            from heli_mj.plants.presets import get_preset
            from heli_mj.plants.rig import build_model

            # the rig of the first rendered episode (its geometry; the pose comes from x)
            preset = (
                self.run.preset
                if self.run is not None
                else get_preset(self.defaults.get("rig", "paper"))
            )
            self._render_model = build_model(preset.params, scene=True, preset=preset)
            self._render_model.vis.global_.offwidth = max(self.width, 640)
            self._render_model.vis.global_.offheight = max(self.height, 480)
            self._render_data = mujoco.MjData(self._render_model)
            self._renderer = mujoco.Renderer(self._render_model, self.height, self.width)
        m, d = self._render_model, self._render_data
        x = self._episode.pk.x if self._episode is not None else np.zeros(6)
        for name, value in (("travel", x[4]), ("elevation", x[0]), ("pitch", x[1])):
            d.qpos[m.joint(name).qposadr[0]] = value
        mujoco.mj_forward(m, d)
        self._renderer.update_scene(d, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
