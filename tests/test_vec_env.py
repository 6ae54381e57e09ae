"""The batched env: bit-identical to single envs in lockstep, and a well-behaved SB3 VecEnv."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecMonitor

import gh_harvest
from gh_harvest import HarvestVecEnv


@pytest.mark.parametrize(
    ("n_envs", "seed", "kwargs"), [(8, 0, {}), (5, 123, {"max_steps": 15}), (3, 7, {"view_radius": 2})]
)
def test_batched_envs_match_single_envs_in_lockstep(n_envs, seed, kwargs):
    vec = HarvestVecEnv(n_envs, seed=seed, **kwargs)
    singles = [gh_harvest.HarvestEnv(**kwargs) for _ in range(n_envs)]
    vec_obs = vec.reset()
    for i, env in enumerate(singles):
        obs, info = env.reset(seed=seed + i)
        np.testing.assert_array_equal(vec_obs[i], obs)
        assert vec.reset_infos[i] == info
    rng = np.random.default_rng(seed)
    episodes = 0
    for _ in range(1500):
        actions = rng.integers(0, 4, n_envs)
        vec_obs, vec_rewards, vec_dones, vec_infos = vec.step(actions)
        for i, env in enumerate(singles):
            obs, reward, terminated, truncated, info = env.step(int(actions[i]))
            assert vec_rewards[i] == reward
            assert vec_dones[i] == (terminated or truncated)
            if terminated or truncated:
                episodes += 1
                np.testing.assert_array_equal(vec_infos[i]["terminal_observation"], obs)
                assert vec_infos[i]["TimeLimit.truncated"] == (truncated and not terminated)
                assert {k: vec_infos[i][k] for k in info} == info
                obs, _ = env.reset()
            else:
                assert vec_infos[i] == {}
            np.testing.assert_array_equal(vec_obs[i], obs)
    assert episodes >= 3 * n_envs


def test_lockstep_holds_through_successful_episodes():
    # Tiny fields with many fruits: random actions finish harvests, so termination is covered too.
    kwargs = {"height": 3, "width": 3, "min_fruits": 3, "max_fruits": 5, "min_obstacles": 0, "max_obstacles": 1}
    vec = HarvestVecEnv(4, seed=11, **kwargs)
    singles = [gh_harvest.HarvestEnv(**kwargs) for _ in range(4)]
    vec.reset()
    for i, env in enumerate(singles):
        env.reset(seed=11 + i)
    rng = np.random.default_rng(0)
    successes = 0
    for _ in range(400):
        actions = rng.integers(0, 4, 4)
        vec_obs, vec_rewards, _, vec_infos = vec.step(actions)
        for i, env in enumerate(singles):
            obs, reward, terminated, truncated, info = env.step(int(actions[i]))
            assert vec_rewards[i] == reward
            if terminated or truncated:
                assert vec_infos[i]["is_success"] == info["is_success"]
                successes += info["is_success"]
                obs, _ = env.reset()
            np.testing.assert_array_equal(vec_obs[i], obs)
    assert successes >= 10


def test_seeding_through_the_sb3_api_reseeds_the_next_reset():
    vec = HarvestVecEnv(2, seed=0)
    first = vec.reset()
    vec.seed(0)
    np.testing.assert_array_equal(vec.reset(), first)


def test_per_env_layouts_through_set_options():
    vec = HarvestVecEnv(2, seed=0, height=2, width=3, max_fruits=3, min_obstacles=0, max_obstacles=0)
    vec.set_options([{"layout": "BF.\nF.."}, {"layout": "..B\n.FF"}])
    vec.reset()
    assert vec.world.layout(0).to_string() == "BF.\nF.."
    assert vec.world.layout(1).to_string() == "..B\n.FF"


def test_vec_monitor_reports_episodes_and_success():
    vec = VecMonitor(HarvestVecEnv(4, seed=0, max_steps=10))
    vec.reset()
    infos_at_done = []
    for _ in range(10):
        _, _, dones, infos = vec.step(np.zeros(4, dtype=np.int64))
        infos_at_done += [info for info, done in zip(infos, dones, strict=True) if done]
    assert len(infos_at_done) == 4
    assert all(
        "episode" in info and info["episode"]["l"] == 10 and info["is_success"] is False for info in infos_at_done
    )


def test_get_attr_and_render():
    vec = HarvestVecEnv(3, seed=0, render_mode="rgb_array")
    vec.reset()
    assert vec.get_attr("render_mode") == ["rgb_array"] * 3
    images = vec.get_images()
    assert len(images) == 3 and images[0].shape == (240, 240, 3)


def test_bad_n_envs_is_a_clear_error():
    with pytest.raises(ValueError, match="n_envs must be a positive integer"):
        HarvestVecEnv(0)
