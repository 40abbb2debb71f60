"""The dm_control and Gymnasium environments: their APIs' own checks, and a step equals a
control period of heli-mj's own loop (same action, fault and noise: states to 1e-9)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import av  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

gymnasium = pytest.importorskip("gymnasium")
dm_env_test = pytest.importorskip("dm_env.test_utils")
from absl.testing import absltest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import heli_mj.envs  # noqa: E402,F401 - registers heli_mj/Heli3DOF-v0
from heli_mj.envs.dmc import make_environment  # noqa: E402
from heli_mj.envs.gym_env import Heli3DOFEnv  # noqa: E402
from heli_mj.jobs.experiment import make_plant, resolve_case  # noqa: E402
from heli_mj.loop.simulate import simulate  # noqa: E402
from heli_mj.settings import ConfigError  # noqa: E402
from heli_mj_controllers.designs import make_controller  # noqa: E402
from heli_mj_controllers.gains import corrected_gains  # noqa: E402


class DmControlEnvironmentTest(dm_env_test.EnvironmentTestMixin, absltest.TestCase):
    """dm_env's own contract (reset/step types, specs, FIRST after LAST)."""

    def make_object_under_test(self):
        return make_environment(seed=0, duration=0.05)

    def make_action_sequence(self):
        for _ in range(120):  # longer than an episode: LAST then FIRST again is checked
            yield np.array([3.0, 2.0])


def test_gymnasium_check_env_passes():
    """The default (raw volts) space passes; Gymnasium's one recommendation for an
    unnormalised Box is the only warning (the normalised option has none: test_envs_options)."""
    env = gymnasium.make("heli_mj/Heli3DOF-v0", duration=0.2, render_mode="rgb_array")
    with pytest.warns(UserWarning, match="symmetric and normalized") as caught:
        check_env(env.unwrapped, skip_render_check=False)
    assert len(caught) == 1, [str(w.message) for w in caught]


def test_make_by_module_and_id_and_bad_options_are_one_line():
    env = gymnasium.make("heli_mj.envs:heli_mj/Heli3DOF-v0", plant="analytic", duration=0.1)
    obs, info = env.reset(seed=3)
    assert obs["y"].shape == (6,) and info["noise_seed"] >= 0
    with pytest.raises(ConfigError, match="unknown colour"):
        Heli3DOFEnv(colour="red")
    with pytest.raises(
        ConfigError, match=r"environment options: plant_params: HeliParams.J_eps: must be > 0"
    ):
        Heli3DOFEnv(params={"J_eps": -1.0})


def _policy_run(env_step, reset, controller, n):
    """Drive an environment with ``controller`` for ``n`` steps; the states it went through."""
    obs = reset()
    controller.reset()
    xs = []
    for _ in range(n):
        u = controller.step(float(obs["t"][0]), obs["y"], obs["r"])
        obs, x = env_step(u)
        xs.append(x)
    return np.array(xs)


@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_a_gymnasium_step_is_a_period_of_heli_mj_s_loop(plant):
    env = Heli3DOFEnv(plant=plant, case="case3", duration=1.0)
    ctrl = make_controller("integrated", corrected_gains())
    obs0, info0 = env.reset(seed=11)

    def step(u):
        obs, _, term, trunc, info = env.step(u)
        assert not term
        return obs, info["x"]

    xs = _policy_run(step, lambda: obs0, ctrl, 1000)
    cfg = env.config
    ref = simulate(
        make_plant(cfg, cfg.plant_heli_params()),
        make_controller("integrated", corrected_gains()),
        resolve_case(cfg.case, cfg).faults,
        cfg.x0(),
        1.0,
        seed=info0["noise_seed"],
    )
    np.testing.assert_allclose(xs[:-1], ref.x[1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(xs[-1], ref.x_final, rtol=0, atol=1e-9)


def test_a_dm_control_step_is_a_period_of_heli_mj_s_loop():
    env = make_environment(seed=5, case="case3", duration=1.0)
    ctrl = make_controller("integrated", corrected_gains())
    first = env.reset()

    def step(u):
        ts = env.step(u)
        return ts.observation, env.task.x.copy()

    xs = _policy_run(step, lambda: first.observation, ctrl, 1000)
    cfg = env.task.cfg
    ref = simulate(
        make_plant(cfg, cfg.plant_heli_params()),
        make_controller("integrated", corrected_gains()),
        resolve_case(cfg.case, cfg).faults,
        cfg.x0(),
        1.0,
        seed=cfg.seed,
    )
    np.testing.assert_allclose(xs[:-1], ref.x[1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(xs[-1], ref.x_final, rtol=0, atol=1e-9)
    # named read-outs of the Physics are the same state
    np.testing.assert_array_equal(env.physics.state6(), env.task.x)


def test_a_divergence_ends_the_dm_episode_with_discount_zero():
    env = make_environment(seed=0, case="case1", duration=5.0, plant="mujoco")
    env.reset()
    ts = env.step(np.array([np.nan, 0.0]))
    assert ts.last() and ts.discount == 0.0
    assert env.task.diverged_reason() == "controller output is not finite"


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_a_vector_of_two_environments(mode):
    def make():
        # "module:id" imports the module that registers the id first: a spawned worker
        # has not imported heli_mj.envs
        return gymnasium.make("heli_mj.envs:heli_mj/Heli3DOF-v0", plant="analytic", duration=0.05)

    cls = gymnasium.vector.SyncVectorEnv if mode == "sync" else gymnasium.vector.AsyncVectorEnv
    kw = {} if mode == "sync" else {"context": "spawn"}
    vec = cls([make, make], **kw)
    try:
        obs, _ = vec.reset(seed=[1, 2])
        assert obs["y"].shape == (2, 6)
        assert not np.array_equal(obs["y"][0], obs["y"][1])  # two seeds, two noise streams
        for _ in range(10):
            obs, rew, term, trunc, _ = vec.step(np.zeros((2, 2)))
        assert rew.shape == (2,) and np.all(np.isfinite(rew))
    finally:
        vec.close()


def test_record_video_writes_a_non_blank_mp4(tmp_path: Path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make(
        "heli_mj/Heli3DOF-v0", duration=0.3, render_mode="rgb_array", width=320, height=240
    )
    env = RecordVideo(
        env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.array([4.0, 3.0]))
        done = term or trunc
    env.close()
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert videos
    with av.open(str(videos[0])) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(c.streams.video[0])]
    assert len(frames) >= 5 and frames[0].shape == (240, 320, 3)
    assert max(f.std() for f in frames) > 15.0  # not blank
