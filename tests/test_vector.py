"""``gymnasium.make_vec`` gives the batched core, equivalent to gymnasium's own SyncVectorEnv."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import gh_harvest  # noqa: F401  (registers the environments)
from gh_harvest.vector import HarvestVectorEnv


def test_make_vec_uses_the_batched_core_by_default():
    env = gym.make_vec("GreenhouseHarvest-v0", num_envs=3)
    assert isinstance(env.unwrapped, HarvestVectorEnv)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, 3, 3, 3) and info["load"].tolist() == [0, 0, 0]


def test_make_vec_matches_sync_vector_env_with_same_step_autoreset():
    kwargs = {"max_steps": 12}
    batched = gym.make_vec("GreenhouseHarvest-v0", num_envs=4, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(
        "GreenhouseHarvest-v0",
        num_envs=4,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
        **kwargs,
    )
    a, _ = batched.reset(seed=5)
    b, _ = sync.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(0)
    finished = 0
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
    assert finished >= 4 * 8
