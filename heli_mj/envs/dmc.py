"""The rig as a dm_control environment: Physics, Task and ``control.Environment``.

- :class:`HeliPhysics` is a ``dm_control.mujoco.Physics`` over the rig's MJCF (the model
  heli-mj builds, with any mismatch option) with named read-outs: :meth:`elevation`,
  :meth:`pitch`, :meth:`travel`, their rates and :meth:`at_stop`.
- :class:`HeliTask` puts heli-mj between the agent and the actuators: in
  ``before_step`` the action (the controller's output, V) goes through the command path
  and the scenario's actuator faults into ``ctrl``, with the paper's disturbance torques;
  ``after_step`` reads the state, the stops and the divergence rules; the observation
  is the sensor chain's output (noise and sensor faults included) plus the reference
  and the time. The stage functions are heli-mj's own (:mod:`heli_mj.plants.mujoco_rig`,
  :mod:`heli_mj.sensing.chain`, ...), so a step here equals a step of heli-mj's loop.
- :func:`make_environment` returns a ``dm_control.rl.control.Environment`` whose control
  step is heli-mj's control period: a whole number of physics steps (dm_control raises
  ``ValueError`` otherwise), stepped with plain ``mj_step`` (``legacy_step=False``) so
  that sensors and state match heli-mj's plant exactly.

Reward, discount and options: :mod:`heli_mj.envs.core` (an episode that diverges ends
with discount 0; the time limit ends it with discount 1). The MuJoCo plant only.
"""

from __future__ import annotations

import collections
import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np
from dm_control import mujoco as dmj
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs
from heli_mj_controllers.faults import apply_fault_table_into

from heli_mj.actuation.command import command
from heli_mj.envs import core
from heli_mj.plants.base import divergence_code, divergence_reason
from heli_mj.plants.mujoco_rig import mujoco_after, mujoco_before
from heli_mj.sensing.chain import sense
from heli_mj.tasks.reference import reference_at


class HeliPhysics(dmj.Physics):
    """The rig with named read-outs (radians, rad/s).

    A MuJoCo warning does not raise here (dm_control's default): heli-mj's divergence
    rules see it after the step and end the episode with discount 0, as its loop ends
    the run as diverged.
    """

    @contextlib.contextmanager
    def check_invalid_state(self) -> Iterator[None]:
        yield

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
        return np.array([self.elevation(), self.pitch(), self.elevation_rate(),
                         self.pitch_rate(), self.travel(), self.travel_rate()])

    def at_stop(self) -> np.ndarray:
        """Bool (2,): the elevation / pitch hinge presses into its stop (jointlimitfrc)."""
        sd = self.named.data.sensordata
        return np.array([sd["elevation_limit_force"][0] != 0.0,
                         sd["pitch_limit_force"][0] != 0.0])


class HeliTask(base.Task):
    """heli-mj's scenario, command path and sensor chain around the agent (module docstring)."""

    def __init__(self, cfg: Any, plant: Any, random: Any = None,
                 reward: core.Reward | None = None) -> None:
        super().__init__(random=random)
        from heli_mj.jobs.experiment import resolve_case
        from heli_mj.loop.simulate import control_periods

        self.cfg = cfg
        self.plant = plant  # heli-mj's MujocoPlant on the same model: indices and parameters
        self.scenario = resolve_case(cfg.case, cfg)
        self.reward_fn = reward or core.Reward()
        self.Ts = cfg.dt_control
        self.n = control_periods(cfg.dt_control, plant.dt_control, cfg.duration)
        self.sensor = cfg.sensor_chain()
        self.command_path = cfg.command_path()
        self.table = np.ascontiguousarray(self.scenario.faults.to_array())
        self.sft = np.ascontiguousarray(self.scenario.sensor_table())
        ref = self.scenario.reference_table()
        self.ref = np.zeros((0, 5)) if ref is None else np.ascontiguousarray(ref)
        self.code = 0

    # -- episode ------------------------------------------------------------------

    def initialize_episode(self, physics: HeliPhysics) -> None:
        from heli_mj.plants.base import full_state

        x0 = full_state(self.cfg.x0())
        names = ("elevation", "pitch", "elevation", "pitch", "travel", "travel")
        for i, name in enumerate(names):
            (physics.named.data.qpos if i in (0, 1, 4) else physics.named.data.qvel)[name] = x0[i]
        n = self.n + 1
        self.noise = self.sensor.noise(n, self.cfg.seed)
        self.burst = (np.random.default_rng([int(self.cfg.seed), 0x62757273]).standard_normal(
            (n, 6)) if np.any(self.sft[:, 1] == 5) else np.zeros((0, 6)))
        self.sc = self.sensor.constants(self.Ts)
        self.ss = np.zeros(self.sensor.state_size(self.sft.shape[0]))
        self.mc = self.command_path.constants(self.Ts)
        self.ms = np.zeros(self.command_path.state_size())
        self.k = 0
        self.x = x0.copy()
        self.y = np.zeros(6)
        self.r = np.zeros(6)
        self.u0 = np.zeros(2)
        self.v = np.zeros(2)
        self.u = np.zeros(2)
        self.contact = np.zeros(2, dtype=np.bool_)
        self.extra = np.zeros(4)
        self.code = 0
        self.uc = np.zeros(2)

    def before_step(self, action: np.ndarray, physics: HeliPhysics) -> None:
        uc = np.asarray(action, dtype=np.float64).reshape(2)
        self.uc = uc
        t = self.k * self.Ts
        command(self.k, uc, self.mc, self.ms, self.u0)
        apply_fault_table_into(self.table, t, self.u0, self.v)
        d = physics.data.ptr
        mujoco_before(t, self.v, d.ctrl, d.qfrc_applied, self.plant.ix, self.plant.pf, self.u)

    def after_step(self, physics: HeliPhysics) -> None:
        d = physics.data.ptr
        code = mujoco_after(d.qpos, d.qvel, d.sensordata, d.actuator_force, d.warning.number,
                            self.plant.ix, self.plant.pf, self.x, self.contact, self.extra)
        self.code = divergence_code(self.x, self.uc[0], self.uc[1], True) or code
        self.k += 1

    # -- specs, observation, reward, end ---------------------------------------------

    def action_spec(self, physics: HeliPhysics) -> specs.BoundedArray:
        lim = core.ACTION_LIMIT_V
        return specs.BoundedArray((2,), np.float64, -lim, lim, name="u_ctrl")

    def observation_spec(self, physics: HeliPhysics) -> collections.OrderedDict:
        return collections.OrderedDict(
            y=specs.Array((6,), np.float64, name="y"), r=specs.Array((6,), np.float64, name="r"),
            t=specs.Array((1,), np.float64, name="t"))

    def get_observation(self, physics: HeliPhysics) -> collections.OrderedDict:
        t = self.k * self.Ts
        if self.k < self.noise.shape[0]:
            sense(self.k, t, self.x, self.sc, self.ss, self.noise, self.sft, self.burst, self.y)
            reference_at(t, self.ref, self.r)
        obs = core.observation(self.y, self.r, t)
        return collections.OrderedDict(y=obs["y"], r=obs["r"], t=obs["t"])

    def get_reward(self, physics: HeliPhysics) -> float:
        return self.reward_fn(self.x, self.r, self.u, self.Ts)

    def get_termination(self, physics: HeliPhysics) -> float | None:
        return 0.0 if self.code != 0 else None

    def diverged_reason(self) -> str | None:
        return divergence_reason(self.code)


def make_environment(seed: int | None = None, reward: core.Reward | None = None,
                     **options: Any) -> control.Environment:
    """A dm_control environment of the rig (options: :mod:`heli_mj.envs.core`)."""
    from heli_mj.jobs.experiment import make_plant
    from heli_mj.plants.rig import Mismatch, build_model

    options.setdefault("plant", "mujoco")
    if options["plant"] != "mujoco":
        raise ValueError("the dm_control environment is the MuJoCo rig (plant = 'mujoco')")
    rng = np.random.default_rng(seed)
    cfg = core.run_config(options, rng)
    cfg = cfg.replace(seed=int(rng.integers(2**31 - 1)) if seed is not None else cfg.seed)
    raw = build_model(cfg.plant_heli_params(), Mismatch.from_dict(cfg.mismatch),
                      timestep=cfg.dt_plant, preset=cfg.rig)
    plant = make_plant(cfg, cfg.plant_heli_params(), model=raw)
    physics = HeliPhysics.from_model(wrapper.MjModel(raw))
    task = HeliTask(cfg, plant, random=np.random.RandomState(seed), reward=reward)
    return control.Environment(physics, task, time_limit=cfg.duration,
                               control_timestep=cfg.dt_control, legacy_step=False)
