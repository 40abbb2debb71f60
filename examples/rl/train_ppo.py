"""PPO (stable-baselines3) learns to regulate the rig: case 1, MuJoCo, 10 ms action period.

The environment is used as it is, with ``gymnasium.make`` and no wrapper of our own:
the normalised float32 action space ([-1, 1] -> +-12 V on the paper's rig), the flat
float32 observation ``[y (6), r (6), t]`` and a 10 ms action period (ten control
periods of the 1 kHz loop with the action held). Training writes, under ``--out``:

- ``learning_curve.csv`` and ``learning_curve.png``: mean return of the last episodes
  against environment steps;
- ``ppo_case1.zip``: the policy;
- ``metrics.json``: the final deterministic 20 s episode scored by heli-mj's own
  metrics (``heli_mj.records.metrics``), comparable with ``heli-mj run --case case1
  --controller examples/controllers/pid.py:make --no-video``.

Run: ``python examples/rl/train_ppo.py --steps 200000 --out runs/rl`` (the ``rl``
extra: stable-baselines3 and torch). Results are in ``docs/envs.md``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

import heli_mj.envs  # noqa: F401 - registers heli_mj/Heli3DOF-v0

ENV_KW = {
    "plant": "mujoco",
    "case": "case1",
    "action_period": 0.01,
    "action_space": "normalized",
    "observation": "flat",
    "info": "basic",
}


def make_env(duration: float = 20.0, **extra: Any) -> gymnasium.Env:
    return gymnasium.make("heli_mj/Heli3DOF-v0", duration=duration, **ENV_KW, **extra)


def train(
    steps: int,
    out: Path,
    *,
    seed: int = 0,
    n_envs: int = 4,
    duration: float = 20.0,
    normalize: bool = False,
    progress: bool = False,
) -> tuple[Any, list[tuple[int, float]]]:
    """Train PPO for ``steps`` environment steps; returns the model and its learning curve.

    ``normalize``: stable-baselines3's ``VecNormalize`` (running mean and variance of the
    observation and of the return); the model then carries it as ``model.vec_normalize``.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    vec = make_vec_env(lambda: make_env(duration), n_envs=n_envs, seed=seed)
    if normalize:
        from stable_baselines3.common.vec_env import VecNormalize

        vec = VecNormalize(vec, norm_obs=True, norm_reward=True, gamma=0.99)
    curve: list[tuple[int, float]] = []

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.returns: list[float] = []

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.returns.append(float(info["episode"]["r"]))
                    curve.append((self.num_timesteps, float(np.mean(self.returns[-8:]))))
            return True

    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=500,
        batch_size=250,
        n_epochs=10,
        gamma=0.99,
        gae_lambda=0.95,
        learning_rate=3e-4,
        ent_coef=0.0,
        clip_range=0.2,
        policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=steps, callback=Curve(), progress_bar=progress)
    model.vec_normalize = vec if normalize else None
    vec.close()
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "learning_curve.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env_steps", "mean_return_last8"])
        w.writerows(curve)
    return model, curve


def evaluate(model: Any, duration: float = 20.0) -> dict[str, Any]:
    """One deterministic episode of ``duration`` s, scored by heli-mj's own metrics."""
    from heli_mj.records.metrics import compute_metrics

    env = make_env(duration)
    obs, _ = env.reset(seed=123)
    total, done = 0.0, False
    norm = getattr(model, "vec_normalize", None)
    while not done:
        seen = norm.normalize_obs(obs) if norm is not None else obs
        action, _ = model.predict(seen, deterministic=True)
        obs, reward, term, trunc, _ = env.step(action)
        total += reward
        done = term or trunc
    base = env.unwrapped
    traj = base.trajectory()
    traj.meta.update(duration_requested=duration, dt_control=base.config.dt_control)
    metrics = compute_metrics(
        traj,
        u_max=base.u_max,
        plant="mujoco",
        case="case1",
        design="ppo",
        gains="examples/rl",
        duration=duration,
    )
    metrics["return"] = total
    env.close()
    return metrics


def plot(curve: list[tuple[int, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    if curve:
        s, r = zip(*curve, strict=True)
        ax.plot(s, r)
    ax.set_xlabel("environment steps (10 ms each)")
    ax.set_ylabel("mean episode return (last 8)")
    ax.set_title("PPO on case 1 (MuJoCo rig, normalised actions)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("runs/rl"))
    ap.add_argument(
        "--normalize", action="store_true", help="VecNormalize the observation and the return"
    )
    args = ap.parse_args()
    t0 = time.perf_counter()
    model, curve = train(
        args.steps, args.out, seed=args.seed, n_envs=args.envs, normalize=args.normalize
    )
    wall = time.perf_counter() - t0
    model.save(args.out / "ppo_case1.zip")
    plot(curve, args.out / "learning_curve.png")
    metrics = evaluate(model)
    metrics["train_wall_s"] = wall
    metrics["train_steps"] = args.steps
    metrics["normalize"] = args.normalize
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str))
    print(
        json.dumps(
            {
                k: metrics[k]
                for k in (
                    "rms_elev_last10_deg",
                    "rms_pitch_last10_deg",
                    "max_abs_elev_after5_deg",
                    "return",
                    "train_wall_s",
                )
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
