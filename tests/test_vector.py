"""``gymnasium.make_vec`` gives the batched core, equivalent to gymnasium's own SyncVectorEnv."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode

import gh_harvest  # noqa: F401  (registers the environments)
from gh_harvest import ConfigError
from gh_harvest.layout import NAMED_LAYOUTS
from gh_harvest.vector import HarvestVectorEnv


def test_make_vec_uses_the_batched_core_by_default():
    env = gym.make_vec("GreenhouseHarvest-v0", num_envs=3)
    assert isinstance(env.unwrapped, HarvestVectorEnv)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, 3, 3, 3) and info["load"].tolist() == [0, 0, 0]


# A tiny crowded field: random actions finish harvests, so successful episodes are compared too.
TINY = {"height": 3, "width": 3, "min_fruits": 3, "max_fruits": 5, "min_obstacles": 0, "max_obstacles": 1}
# A 10x10 map for reset options (a batch plays greenhouses of its configured shape).
MAP = "\n".join(["B.F#......", ".F........", *["." * 10] * 7, "........F."])


def sync_vector_env(num_envs: int, **kwargs):
    return gym.make_vec(
        "GreenhouseHarvest-v0",
        num_envs=num_envs,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
        **kwargs,
    )


@pytest.mark.parametrize("kwargs", [{"max_steps": 12}, TINY], ids=["truncations", "successes"])
def test_make_vec_matches_sync_vector_env_with_same_step_autoreset(kwargs):
    batched = gym.make_vec("GreenhouseHarvest-v0", num_envs=4, vectorization_mode="vector_entry_point", **kwargs)
    sync = sync_vector_env(4, **kwargs)
    a, _ = batched.reset(seed=5)
    b, _ = sync.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(0)
    finished = successes = 0
    for _ in range(100):
        actions = rng.integers(0, 4, 4)
        a_obs, a_rew, a_term, a_trunc, a_info = batched.step(actions)
        b_obs, b_rew, b_term, b_trunc, b_info = sync.step(actions)
        np.testing.assert_array_equal(a_obs, b_obs)
        np.testing.assert_array_equal(a_rew, b_rew)
        np.testing.assert_array_equal(a_term, b_term)
        np.testing.assert_array_equal(a_trunc, b_trunc)
        for key in ("load", "collisions", "fruits_collected", "is_success"):
            np.testing.assert_array_equal(a_info[key], b_info[key])
        for i in np.flatnonzero(a_term | a_trunc):
            finished += 1
            np.testing.assert_array_equal(a_info["final_obs"][i], b_info["final_obs"][i])
            for key in ("collisions", "fruits_collected", "is_success"):
                assert a_info["final_info"][key][i] == b_info["final_info"][key][i]
            successes += b_info["final_info"]["is_success"][i]
    if kwargs is TINY:
        assert successes >= 8  # so that is_success is compared where it matters
    else:
        assert finished >= 4 * 8


def test_reset_options_apply_to_that_reset_only_as_in_sync_vector_env():
    batched = gym.make_vec("GreenhouseHarvest-v0", num_envs=2, vectorization_mode="vector_entry_point")
    sync = sync_vector_env(2)
    a, _ = batched.reset(seed=3, options={"layout": MAP})
    b, _ = sync.reset(seed=3, options={"layout": MAP})
    np.testing.assert_array_equal(a, b)
    assert batched.unwrapped.batch.world.layout(0).to_string() == MAP
    # A reset without options draws the configured random greenhouses again.
    a, _ = batched.reset()
    b, _ = sync.reset()
    np.testing.assert_array_equal(a, b)
    assert batched.unwrapped.batch.world.layout(0).to_string() != MAP


def test_a_reset_option_keeps_a_static_greenhouse_persistent():
    batched = gym.make_vec("GreenhouseHarvest-Static-v0", num_envs=2, vectorization_mode="vector_entry_point")
    world = batched.unwrapped.batch.world
    batched.reset(seed=0, options={"layout": NAMED_LAYOUTS["greenhouse-10x10"]})
    for _ in range(30):
        batched.step(np.array([1, 3]))
    fields = [world.layout(i) for i in range(2)]
    batched.reset()  # no seed, no option: the greenhouses go on as they are
    assert [world.layout(i) for i in range(2)] == fields


def test_an_action_outside_the_action_space_is_a_clear_error():
    batched = gym.make_vec("GreenhouseHarvest-v0", num_envs=2, vectorization_mode="vector_entry_point")
    batched.reset(seed=0)
    with pytest.raises(ValueError, match=r"action -1 \(env 1\) is out of range: the actions are 0 to 3"):
        batched.step(np.array([0, -1]))


def test_the_wrong_number_of_actions_is_a_clear_error():
    batched = gym.make_vec("GreenhouseHarvest-v0", num_envs=2, vectorization_mode="vector_entry_point")
    batched.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected 2 action\(s\), one per env \(shape \(2,\)\), got .* \(1,\)"):
        batched.step(np.array([1]))
    with pytest.raises(ValueError, match=r"action 0.7 \(env 0\) is not an integer"):
        batched.step(np.array([0.7, 1.2]))
    with pytest.raises(ValueError, match=r"action 1.5 \(env 1\) is not an integer"):  # not env 0's 0.0
        batched.step(np.array([0.0, 1.5]))


def test_step_before_reset_and_unknown_reset_options_are_clear_errors():
    batched = gym.make_vec("GreenhouseHarvest-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
        batched.step(np.array([0, 1]))
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) bogus"):
        batched.reset(seed=0, options={"bogus": 1})
    batched.reset(seed=0)
    assert batched.step(np.array([0, 1]))[1].shape == (2,)


def test_one_seed_per_env_and_np_random_seed_as_in_sync_vector_env():
    batched = gym.make_vec("GreenhouseHarvest-v0", num_envs=2, vectorization_mode="vector_entry_point")
    sync = sync_vector_env(2)
    for seed in ([1, 2], 3, [7, None], None):
        a, _ = batched.reset(seed=seed)
        b, _ = sync.reset(seed=seed)
        np.testing.assert_array_equal(a, b)
        assert batched.np_random_seed == sync.np_random_seed
        for x, y in zip(batched.np_random, sync.np_random, strict=True):
            assert x.bit_generator.state == y.bit_generator.state
        actions = np.array([1, 3])
        np.testing.assert_array_equal(batched.step(actions)[0], sync.step(actions)[0])
    assert batched.np_random_seed == (7, 4)
    with pytest.raises(ValueError, match="expected one seed per env, 2, got 1"):
        batched.reset(seed=[1])


def test_max_episode_steps_points_to_max_steps():
    with pytest.raises(ConfigError, match="unknown setting.*max_episode_steps.*use max_steps"):
        gym.make_vec("GreenhouseHarvest-v0", num_envs=2, max_episode_steps=5)


def test_ansi_renders_each_env_as_the_single_env_does():
    batched = gym.make_vec("GreenhouseHarvest-v0", num_envs=2, render_mode="ansi")
    sync = sync_vector_env(2, render_mode="ansi")
    batched.reset(seed=4)
    sync.reset(seed=4)
    batched.step(np.array([1, 3]))
    sync.step(np.array([1, 3]))
    texts = batched.render()
    assert isinstance(texts, tuple) and all(isinstance(text, str) for text in texts)
    assert texts == sync.render()
    with pytest.raises(ValueError, match=r"render_mode must be one of \['rgb_array', 'ansi'\] or None, got 'human'"):
        gym.make_vec("GreenhouseHarvest-v0", num_envs=2, render_mode="human")
