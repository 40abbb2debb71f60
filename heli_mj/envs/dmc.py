"""The rig as a dm_control environment: Physics, Task and ``control.Environment``.

- :class:`HeliPhysics` is a ``dm_control.mujoco.Physics`` over the rig's MJCF (the model
  heli-mj builds, with any mismatch option) with named read-outs: :meth:`elevation`,
  :meth:`pitch`, :meth:`travel`, their rates and :meth:`at_stop`.
- :class:`HeliTask` puts heli-mj's loop between the agent and the actuators: in
  ``before_step`` the action (the controller's output, V, or [-1, 1] of the motor limit
  with ``action_space="normalized"``) runs the loop's own control periods
  (:func:`heli_mj.envs.stepping.held_step`: command path, actuator faults, the plant's
  period on this Physics' ``MjData``, divergence rules, sensor chain and reference, the
  very functions of ``heli-mj run``), so a step here equals a step of heli-mj's loop
  and there is one definition of a period. dm_control then calls ``physics.step``,
  which finds that period done and adds nothing.
- :func:`make_environment` returns a ``dm_control.rl.control.Environment`` whose control
  step is the action period (one control period by default).

Each episode draws a fresh noise seed, and fresh ``randomize`` values, from the task's
random state (``seed=None``: fresh entropy; an integer: the same sequence of episodes
in every process). Reward, discount and options: :mod:`heli_mj.envs.core` (an episode
that diverges ends with discount 0; the time limit ends it with discount 1). The MuJoCo
plant only.
"""

from __future__ import annotations

import collections
import contextlib
import json
from collections.abc import Iterator
from typing import Any

import numpy as np
from dm_control import mujoco as dmj
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from heli_mj.envs import core
from heli_mj.envs.stepping import O_CODE, O_LEN, O_REWARD, episode_tuple, held_first, typed_list
from heli_mj.plants.base import divergence_reason

_PLANT_KEYS = ("rig", "plant_params", "mismatch", "dt_control", "dt_plant", "disturbance_scale")


class HeliPhysics(dmj.Physics):
    """The rig with named read-outs (radians, rad/s).

    A MuJoCo warning does not raise here (dm_control's default): heli-mj's divergence
    rules see it after the step and end the episode with discount 0, as its loop ends
    the run as diverged.
    """

    _period_done = False  # set by HeliTask.before_step: the loop ran this step's physics

    @contextlib.contextmanager
    def check_invalid_state(self) -> Iterator[None]:
        yield

    def step(self, nstep: int = 1) -> None:
        """After :class:`HeliTask`'s period nothing is left to do; otherwise plain ``mj_step``."""
        if self._period_done:
            self._period_done = False
            return
        super().step(nstep)

    def _q(self, joint: str) -> float:
        return float(self.named.data.qpos[joint][0])

    def _v(self, joint: str) -> float:
        return float(self.named.data.qvel[joint][0])

    def elevation(self) -> float:
        return self._q("elevation")

    def pitch(self) -> float:
        return self._q("pitch")

    def travel(self) -> float:
        return self._q("travel")

    def elevation_rate(self) -> float:
        return self._v("elevation")

    def pitch_rate(self) -> float:
        return self._v("pitch")

    def travel_rate(self) -> float:
        return self._v("travel")

    def state6(self) -> np.ndarray:
        """``[eps, p, eps', p', lambda, lambda']``, heli-mj's state order."""
        return np.array(
            [
                self.elevation(),
                self.pitch(),
                self.elevation_rate(),
                self.pitch_rate(),
                self.travel(),
                self.travel_rate(),
            ]
        )

    def at_stop(self) -> np.ndarray:
        """Bool (2,): the elevation / pitch hinge presses into its stop (jointlimitfrc)."""
        sd = self.named.data.sensordata
        return np.array([sd["elevation_limit_force"][0] != 0.0, sd["pitch_limit_force"][0] != 0.0])


def _model(cfg: Any) -> Any:
    from heli_mj.plants.rig import build_model, effective_mismatch

    # the rig's own effects (the trento preset's friction, drag, thrust map) under the run's
    preset = cfg.rig_preset()
    return build_model(
        cfg.plant_heli_params(),
        effective_mismatch(preset, cfg.mismatch),
        timestep=cfg.dt_plant,
        preset=preset,
    )


def _plant_key(cfg: Any) -> str:
    return json.dumps({k: getattr(cfg, k) for k in _PLANT_KEYS}, sort_keys=True)


class HeliTask(base.Task):
    """heli-mj's scenario, command path and sensor chain around the agent (module docstring)."""

    def __init__(
        self,
        options: dict[str, Any],
        cfg: Any,
        random: Any = None,
        reward: core.Reward | None = None,
        spaces: core.Spaces | None = None,
    ) -> None:
        super().__init__(random=random)
        self.options = options
        self.cfg = cfg
        self.reward_fn = reward or core.Reward()
        self.spaces = spaces or core.Spaces.of({})
        self.Ts = cfg.dt_control
        self.periods = self.spaces.periods(cfg.dt_control)
        self.u_max = cfg.plant_heli_params().u_max
        self.key = _plant_key(cfg)
        self.plant: Any = None
        self.code = 0
        self._out = np.zeros(O_LEN)
        self._flat = np.zeros(core.FLAT_SIZE, dtype=np.float32)

    # -- episode ------------------------------------------------------------------

    def initialize_episode(self, physics: HeliPhysics) -> None:
        from heli_mj.resolved import make_plant, resolve_run

        rng = np.random.default_rng(self.random.randint(2**31 - 1))
        cfg = core.run_config(self.options, rng) if self.options.get("randomize") else self.cfg
        cfg = cfg.replace(seed=int(rng.integers(2**31 - 1)))  # fresh noise every episode
        if _plant_key(cfg) != self.key:  # randomised rig: a new model in the same Physics
            physics._reload_from_model(wrapper.MjModel(_model(cfg)))
            self.key, self.plant = _plant_key(cfg), None
        run = resolve_run(cfg, with_gains=False)  # the agent is the controller: no gains
        if self.plant is None or self.plant.data is not physics.data.ptr:
            self.plant = make_plant(cfg, run.params, model=physics.model.ptr)
            self.plant.data = physics.data.ptr  # the loop steps this Physics' own MjData
        self.cfg = cfg
        ep, n = core.episode(run, self.plant, self.options.get("reference"))
        self.episode, self.n = ep, n
        self._tuple = episode_tuple(ep, n, self.reward_fn.weights())
        self._list = typed_list([self._tuple])
        self._scale = run.params.u_max if self.spaces.action_space == "normalized" else 1.0
        self._out[:] = 0.0
        self.code = 0
        ep.observe(0)

    def before_step(self, action: np.ndarray, physics: HeliPhysics) -> None:
        u = np.asarray(action, dtype=np.float64).reshape(2)
        held_first(self._list, u, self._scale, self.periods, self._out, self._flat)
        self.code = int(self._out[O_CODE])
        physics._period_done = True

    @property
    def x(self) -> np.ndarray:
        """The true state ``[eps, p, eps', p', lambda, lambda']`` (rad, rad/s)."""
        return self.episode.pk.x

    # -- specs, observation, reward, end ---------------------------------------------

    def action_spec(self, physics: HeliPhysics) -> specs.BoundedArray:
        if self.spaces.action_space == "normalized":
            return specs.BoundedArray((2,), np.float32, -1.0, 1.0, name="u_ctrl_normalized")
        return specs.BoundedArray((2,), np.float64, -self.u_max, self.u_max, name="u_ctrl")

    def observation_spec(self, physics: HeliPhysics) -> collections.OrderedDict:
        return collections.OrderedDict(
            y=specs.Array((6,), np.float64, name="y"),
            r=specs.Array((6,), np.float64, name="r"),
            t=specs.Array((1,), np.float64, name="t"),
        )

    def get_observation(self, physics: HeliPhysics) -> collections.OrderedDict:
        ep = self.episode
        return collections.OrderedDict(
            y=ep.y.copy(), r=ep.r.copy(), t=np.array([self._tuple[0][0] * self.Ts])
        )

    def get_reward(self, physics: HeliPhysics) -> float:
        return float(self._out[O_REWARD])

    def get_termination(self, physics: HeliPhysics) -> float | None:
        return 0.0 if self.code != 0 else None

    def diverged_reason(self) -> str | None:
        return divergence_reason(self.code)


def make_environment(
    seed: int | None = None, reward: Any = None, **options: Any
) -> control.Environment:
    """A dm_control environment of the rig (options: :mod:`heli_mj.envs.core`)."""
    from heli_mj.settings import ConfigError

    options.setdefault("plant", "mujoco")
    if options["plant"] != "mujoco":
        raise ConfigError(
            "environment options: plant: the dm_control environment is the "
            "MuJoCo rig (plant = 'mujoco')"
        )
    for key in ("observation", "info", "seed"):
        if key in options:
            raise ConfigError(
                f"environment options: {key}: a Gymnasium option; the dm_control "
                "environment takes seed= and observes a dict"
            )
    spaces = core.Spaces.of(options)
    run = {k: v for k, v in options.items() if k not in core.SPACE_OPTION_KEYS}
    reward_fn = core.Reward.of(run.pop("reward", reward))
    core.reference_table(run.get("reference"), None)  # a bad reference fails here
    random = np.random.RandomState(seed)
    cfg = core.run_config(run, np.random.default_rng(random.randint(2**31 - 1)))
    physics = HeliPhysics.from_model(wrapper.MjModel(_model(cfg)))
    task = HeliTask(run, cfg, random=random, reward=reward_fn, spaces=spaces)
    period = task.periods * cfg.dt_control
    return control.Environment(
        physics, task, time_limit=cfg.duration, control_timestep=period, legacy_step=False
    )
