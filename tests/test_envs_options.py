"""The Gymnasium environment's options as an RL user meets them (issue 19): every option
works or is refused with one line; the checkers of Gymnasium and stable-baselines3 pass
without a warning; a held action is the loop's periods with that action; a NaN action
ends the episode quietly with a finite reward; video plays at the simulated rate."""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

gymnasium = pytest.importorskip("gymnasium")

import heli_mj.envs  # noqa: E402,F401 - registers heli_mj/Heli3DOF-v0
from heli_mj.envs.core import Reward  # noqa: E402
from heli_mj.envs.gym_env import Heli3DOFEnv  # noqa: E402
from heli_mj.settings import ConfigError  # noqa: E402

RL = {"action_space": "normalized", "observation": "flat"}


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and text.startswith("environment options"), text
    return text


@pytest.mark.parametrize("obs", ["flat", "dict"])
def test_gymnasium_and_sb3_checkers_pass_without_a_warning(obs):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(
        "heli_mj/Heli3DOF-v0",
        duration=0.2,
        action_space="normalized",
        observation=obs,
        action_period=0.01,
    ).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(env, warn=True)
    assert env.action_space.dtype == np.float32
    if obs == "flat":
        assert env.observation_space.dtype == np.float32
        assert env.observation_space.shape == (13,)


def test_the_volts_space_is_the_rig_s_motor_limit_and_normalised_actions_scale_to_it():
    # the paper's Table 2 motors saturate at 12 V, the quanser preset's at 24 V
    for rig, u_max in (("paper", 12.0), ("quanser", 24.0)):
        volts = Heli3DOFEnv(plant="analytic", rig=rig, duration=0.1)
        assert volts.action_space.high.tolist() == [u_max, u_max]
        env = Heli3DOFEnv(plant="analytic", rig=rig, case="case1", duration=0.1, **RL)
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([0.5, -0.25], dtype=np.float32))
        np.testing.assert_allclose(info["command"], [0.5 * u_max, -0.25 * u_max], rtol=1e-7)
    # a reset that changes the motor limit under a volts space is refused, not mis-sized
    volts = Heli3DOFEnv(plant="analytic", rig="paper", duration=0.1)
    with pytest.raises(ConfigError) as exc:
        volts.reset(options={"rig": "quanser"})
    assert "motor limit" in _one_line(exc)
    normalized = Heli3DOFEnv(plant="analytic", rig="paper", duration=0.1, **RL)
    normalized.reset(options={"rig": "quanser"})
    assert normalized._scale == 24.0


def test_seed_in_the_constructor_seeds_the_first_reset_and_in_reset_options_is_refused():
    a = Heli3DOFEnv(plant="analytic", duration=0.1, seed=7)
    b = Heli3DOFEnv(plant="analytic", duration=0.1)
    oa, ia = a.reset()
    ob, ib = b.reset(seed=7)
    assert ia["noise_seed"] == ib["noise_seed"]
    np.testing.assert_array_equal(oa["y"], ob["y"])
    c = Heli3DOFEnv(plant="analytic", duration=0.1)
    assert (
        c.reset()[1]["noise_seed"] != ia["noise_seed"]
        or c.reset()[1]["noise_seed"] != ia["noise_seed"]
    )  # unseeded: fresh entropy
    with pytest.raises(ConfigError) as exc:
        b.reset(options={"seed": 3})
    assert "reset(seed=...)" in _one_line(exc)
    with pytest.raises(ConfigError) as exc:
        Heli3DOFEnv(seed=-1)
    _one_line(exc)


def _step_cost(info, obs, weights: Reward, Ts):
    """The step cost written out from its definition (docs/envs.md), in degrees and volts."""
    e = np.degrees(info["x"] - obs["r"])
    u = info["applied"]
    return -Ts * (
        e[0] ** 2
        + e[1] ** 2
        + weights.w_travel * e[4] ** 2
        + weights.w_effort * (u[0] ** 2 + u[1] ** 2)
    )


def test_reward_weights_work_in_the_constructor_and_in_reset_options():
    w = {"w_travel": 0.5, "w_effort": 0.2}
    env = Heli3DOFEnv(plant="analytic", case="case3", duration=0.1, reward=w)
    env.reset(seed=1)
    obs, rew, _, _, info = env.step(np.array([3.0, -2.0]))  # no TypeError at the first step
    assert rew == pytest.approx(_step_cost(info, obs, Reward(**w), 1e-3), rel=1e-12)
    w2 = {"w_travel": 0.0, "w_effort": 1.0}
    env.reset(seed=1, options={"reward": w2})
    obs, rew2, _, _, info = env.step(np.array([3.0, -2.0]))
    assert rew2 == pytest.approx(_step_cost(info, obs, Reward(**w2), 1e-3), rel=1e-12)
    assert rew2 != pytest.approx(rew)
    for bad in ("quadratic", {"w_trvel": 1.0}, {"w_effort": -1.0}):
        with pytest.raises(ConfigError) as exc:
            Heli3DOFEnv(reward=bad)
        _one_line(exc)
        with pytest.raises(ConfigError) as exc:
            env.reset(options={"reward": bad})
        _one_line(exc)


def test_an_action_period_holds_the_action_over_that_many_loop_periods():
    u = np.array([4.0, 2.5])
    fine = Heli3DOFEnv(plant="mujoco", case="case3", duration=0.05)
    coarse = Heli3DOFEnv(plant="mujoco", case="case3", duration=0.05, action_period=0.01)
    assert coarse.metadata["render_fps"] == pytest.approx(100.0)
    assert fine.metadata["render_fps"] == pytest.approx(1000.0)
    fine.reset(seed=4)
    coarse.reset(seed=4)
    rewards = []
    for _ in range(10):
        obs_f, r, _, _, info_f = fine.step(u)
        rewards.append(r)
    obs_c, rc, _, trunc, info_c = coarse.step(u)
    np.testing.assert_array_equal(info_c["x"], info_f["x"])
    np.testing.assert_array_equal(obs_c["y"], obs_f["y"])
    assert obs_c["t"][0] == pytest.approx(0.01)
    assert rc == pytest.approx(sum(rewards), rel=1e-12)
    for _ in range(4):
        *_, trunc, _ = coarse.step(u)
    assert trunc  # 0.05 s = five steps of 10 ms
    with pytest.raises(ConfigError) as exc:
        Heli3DOFEnv(action_period=0.0015)
    assert "whole number of control periods" in _one_line(exc)
    with pytest.raises(ConfigError) as exc:
        coarse.reset(options={"action_period": 0.02})
    _one_line(exc)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_action_terminates_with_a_finite_penalty_and_prints_nothing(bad, capfd):
    env = Heli3DOFEnv(plant="mujoco", case="case1", duration=0.1, **RL)
    env.reset(seed=0)
    capfd.readouterr()
    obs, rew, term, trunc, info = env.step(np.array([bad, 0.0], dtype=np.float32))
    assert term and not trunc
    assert rew == -Reward().divergence_penalty
    assert info["diverged_reason"] == "controller output is not finite"
    assert np.all(np.isfinite(obs))
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_sensor_command_and_reference_options_reach_the_loop():
    env = Heli3DOFEnv(
        plant="analytic",
        case="case1",
        duration=0.1,
        noise_std=0.0,
        command={"limit_V": 2.0},
        sensor={"encoder_counts": [64, 64, 64]},
        reference={"elevation_deg": [[0.0, 5.0]]},
    )
    obs, _ = env.reset(seed=0)
    step = 2 * np.pi / 64
    np.testing.assert_allclose(
        obs["y"][[0, 1, 4]] / step, np.round(obs["y"][[0, 1, 4]] / step), atol=1e-9
    )
    assert obs["r"][0] == pytest.approx(np.radians(5.0))
    _, _, _, _, info = env.step(np.array([9.0, -9.0]))
    np.testing.assert_allclose(info["command"], [2.0, -2.0])
    for bad in (
        {"command": {"limit": 2.0}},
        {"reference": "no-such-profile"},
        {"sensor": {"encoder_counts": [1]}},
    ):
        with pytest.raises(ConfigError) as exc:
            Heli3DOFEnv(**bad)
        _one_line(exc)


def test_record_video_plays_at_the_simulated_rate(tmp_path):
    pytest.importorskip("moviepy")
    av = pytest.importorskip("av")
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make(
        "heli_mj/Heli3DOF-v0",
        duration=0.5,
        render_mode="rgb_array",
        width=160,
        height=120,
        action_period=0.02,
    )
    env = RecordVideo(
        env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True
    )
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(np.array([4.0, 3.0]))
        done = term or trunc
    env.close()
    (video,) = sorted((tmp_path / "videos").glob("*.mp4"))
    with av.open(str(video)) as c:
        s = c.streams.video[0]
        frames = sum(1 for _ in c.decode(s))
        rate = float(s.average_rate)
    assert rate == pytest.approx(50.0)  # one frame per 20 ms step
    assert frames / rate == pytest.approx(0.5 + 0.02, abs=0.021)  # the reset frame too


def test_dm_control_draws_fresh_noise_and_fresh_randomisation_at_every_reset():
    pytest.importorskip("dm_control")
    from heli_mj.envs.dmc import make_environment

    vary = {"params": {"K_f": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}}}
    for seed in (None, 3):
        env = make_environment(seed=seed, case="case1", duration=0.02, randomize=vary)
        seeds, k_f, y = [], [], []
        for _ in range(3):
            ts = env.reset()
            seeds.append(env.task.cfg.seed)
            k_f.append(env.task.cfg.plant_params["K_f"])
            y.append(ts.observation["y"].copy())
        assert len(set(seeds)) == 3, seeds  # fresh noise stream per episode
        assert len(set(k_f)) == 3, k_f  # fresh draw per episode (was: once per environment)
        assert not np.array_equal(y[0], y[1])
        # the rig of an episode is the drawn one: the thrust gain scales with K_f
        assert env.task.plant.params.K_f == pytest.approx(k_f[-1])
    a = make_environment(seed=3, case="case1", duration=0.02, randomize=vary)
    b = make_environment(seed=3, case="case1", duration=0.02, randomize=vary)
    for _ in range(2):  # a seed gives the same sequence of episodes
        np.testing.assert_array_equal(a.reset().observation["y"], b.reset().observation["y"])


def test_dm_control_options_and_a_quiet_nan(capfd):
    pytest.importorskip("dm_control")
    from heli_mj.envs.dmc import make_environment

    env = make_environment(
        seed=0,
        case="case1",
        duration=0.05,
        action_period=0.01,
        action_space="normalized",
        reward={"w_effort": 0.0},
    )
    spec = env.action_spec()
    assert spec.dtype == np.float32 and float(spec.maximum) == 1.0
    env.reset()
    ts = env.step(np.array([0.5, 0.5], dtype=np.float32))
    assert env.task.episode.rec[9, 20:22].tolist() == [6.0, 6.0]  # 0.5 of 12 V, 10 periods
    assert ts.observation["t"][0] == pytest.approx(0.01)
    capfd.readouterr()
    ts = env.step(np.array([np.nan, 0.0]))
    assert ts.last() and ts.discount == 0.0 and ts.reward == -Reward().divergence_penalty
    assert capfd.readouterr() == ("", "")
    for bad in (
        {"observation": "flat"},
        {"plant": "analytic"},
        {"reward": "x"},
        {"action_period": 0.0003},
    ):
        with pytest.raises(ConfigError) as exc:
            make_environment(**bad)
        _one_line(exc)


def _chirp(t):
    """A reference as a user writes one: elevation 5 sin(2 t) deg, travel 20 t deg, with
    their exact rates."""
    a, w = np.radians(5.0), 2.0
    return np.array(
        [a * np.sin(w * t), 0.0, a * w * np.cos(w * t), 0.0, np.radians(20) * t, np.radians(20)]
    )


def test_a_callable_reference_is_observed_each_period_and_changes_per_episode():
    """The callable is sampled at the episode's periods: every observation's ``r`` is
    ``f(t)`` at the observation's time (the formula above), in the compiled step; a reset
    with another callable (or none) gives that episode's reference."""
    env = Heli3DOFEnv(plant="analytic", case="case1", duration=0.5, action_period=0.01)
    obs, _ = env.reset(seed=0, options={"reference": _chirp})
    np.testing.assert_allclose(obs["r"], _chirp(0.0), atol=1e-15)
    for _ in range(20):
        obs, *_ = env.step(np.array([1.0, 1.0]))
        np.testing.assert_allclose(obs["r"], _chirp(float(obs["t"][0])), rtol=1e-12, atol=1e-15)
    assert float(obs["t"][0]) == pytest.approx(0.2)

    def level(t):
        return np.zeros(15)  # 15 values (derivatives to the 4th) are taken too

    obs, _ = env.reset(seed=1, options={"reference": level})
    obs, *_ = env.step(np.array([1.0, 1.0]))
    np.testing.assert_array_equal(obs["r"], np.zeros(6))


def test_a_callable_reference_equals_the_same_profile_given_as_a_table():
    """Plumbing: a constant 5 deg elevation as a callable and as a scenario table give the
    same observations and rewards (the two reference paths of the compiled observe)."""
    got = []
    for ref in (
        {"elevation_deg": [[0.0, 5.0]]},
        lambda t: np.array([np.radians(5.0), 0, 0, 0, 0, 0]),
    ):
        env = Heli3DOFEnv(plant="analytic", case="case1", duration=0.3, **RL)
        obs, _ = env.reset(seed=3, options={"reference": ref})
        rows = [obs]
        for _ in range(30):
            obs, rew, *_ = env.step(np.array([0.3, 0.2], dtype=np.float32))
            rows.append(np.append(obs, rew))
        got.append(np.concatenate(rows))
    np.testing.assert_array_equal(got[0], got[1])


def test_a_bad_callable_reference_is_one_line():
    for bad in (lambda t: [0.0, 1.0], lambda t: np.full(6, np.nan)):
        with pytest.raises(ConfigError) as exc:
            env = Heli3DOFEnv(plant="analytic", duration=0.1)
            env.reset(seed=0, options={"reference": bad})
        assert "reference" in _one_line(exc)


def test_the_dm_control_env_takes_a_callable_reference():
    pytest.importorskip("dm_control")
    from heli_mj.envs.dmc import make_environment

    env = make_environment(duration=0.2, reference=_chirp)
    ts = env.reset()
    for _ in range(5):
        ts = env.step(np.array([1.0, 1.0]))
    t = float(ts.observation["t"][0])
    np.testing.assert_allclose(ts.observation["r"], _chirp(t), rtol=1e-12, atol=1e-15)
