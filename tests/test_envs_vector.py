"""The native vector environment and the RL example (issue 19).

The vector test is plumbing (N rigs in one compiled call against N single environments
with the same seeds: the same code path per rig), plus Gymnasium's NEXT_STEP autoreset
contract; the physics of a step is checked in tests/test_envs.py against heli-mj's loop.
The RL test trains PPO for a few thousand steps when the ``rl`` extra is installed: a
smoke test that the example runs and writes its curve and metrics (a few thousand steps
show no learning worth asserting; docs/envs.md has the real run)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

gymnasium = pytest.importorskip("gymnasium")

import heli_mj.envs  # noqa: E402,F401
from heli_mj.envs.gym_env import Heli3DOFEnv  # noqa: E402
from heli_mj.envs.vector import Heli3DOFVectorEnv  # noqa: E402

OPTS = {
    "plant": "mujoco",
    "case": "case3",
    "action_space": "normalized",
    "observation": "flat",
    "info": "basic",
    "duration": 0.03,
    "action_period": 0.01,
}


def test_the_vector_env_steps_each_rig_as_its_single_env_and_autoresets_next_step():
    n = 3
    vec = gymnasium.make_vec(
        "heli_mj/Heli3DOF-v0", num_envs=n, vectorization_mode="vector_entry_point", **OPTS
    )
    assert isinstance(vec.unwrapped, Heli3DOFVectorEnv)
    singles = [Heli3DOFEnv(**OPTS) for _ in range(n)]
    obs, _ = vec.reset(seed=10)
    assert obs.shape == (n, 13) and obs.dtype == np.float32
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=10 + i)[0])
    rng = np.random.default_rng(0)
    for _ in range(3):
        a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        obs, rew, term, trunc, _ = vec.step(a)
        for i, env in enumerate(singles):
            o, r, te, tr, _ = env.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and term[i] == te and trunc[i] == tr
    assert trunc.all()  # 0.03 s = three 10 ms steps
    obs, rew, term, trunc, _ = vec.step(np.full((n, 2), np.nan, dtype=np.float32))
    assert not term.any() and not trunc.any() and np.all(rew == 0.0)  # the reset step
    assert np.all(obs[:, 12] == 0.0)
    obs, rew, term, _, info = vec.step(np.array([[np.nan, 0.0], [0, 0], [0, 0]], dtype=np.float32))
    assert term.tolist() == [True, False, False]
    assert info["diverged_reason"][0] == "controller output is not finite"
    assert np.all(np.isfinite(rew))
    vec.close()


def test_rl_example_trains_and_scores_an_episode(tmp_path: Path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("torch")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples" / "rl"))
    try:
        import train_ppo
    finally:
        sys.path.pop(0)
    model, curve = train_ppo.train(3000, tmp_path, n_envs=2, duration=1.0)
    assert (tmp_path / "learning_curve.csv").is_file() and curve
    metrics = train_ppo.evaluate(model, duration=1.0)
    assert np.isfinite(metrics["return"]) and not metrics["diverged"]
