"""The rig as reinforcement-learning and control environments (the ``envs`` extra).

- Gymnasium: ``import heli_mj.envs`` registers ``heli_mj/Heli3DOF-v0``, then
  ``gymnasium.make("heli_mj/Heli3DOF-v0", render_mode="rgb_array", case="case3")``;
  ``gymnasium.make("heli_mj.envs:heli_mj/Heli3DOF-v0")`` imports and registers in one go
  (Gymnasium 1.x no longer loads entry points by itself).
- dm_control: ``heli_mj.envs.dmc.make_environment(case="case3")``.
- a native vector environment of N rigs stepped in one compiled call:
  ``gymnasium.make_vec(ENV_ID, num_envs=16, vectorization_mode="vector_entry_point")``
  (:mod:`heli_mj.envs.vector`).

Both step heli-mj's own stages: a step equals a control period of ``heli-mj run``
(``tests/test_envs.py``). Observation, reward and options: :mod:`heli_mj.envs.core` and ``docs/envs.md``.
"""

from __future__ import annotations

ENV_ID = "heli_mj/Heli3DOF-v0"


def register() -> None:
    """Register the Gymnasium environment (once; does nothing without Gymnasium)."""
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - the envs extra is not installed
        return
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="heli_mj.envs.gym_env:Heli3DOFEnv",
            vector_entry_point="heli_mj.envs.vector:Heli3DOFVectorEnv",
        )


register()
