"""The batched env: bit-identical to single envs in lockstep, and a well-behaved SB3 VecEnv."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import gh_harvest
from gh_harvest import ConfigError, HarvestConfig
from gh_harvest.layout import NAMED_LAYOUTS, Layout
from gh_harvest.vec_env import HarvestVecEnv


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


# A 10x10 map for reset options (the batch plays greenhouses of its configured shape).
MAP = "\n".join(["B.F#......", ".F........", *["." * 10] * 7, "........F."])


def assert_lockstep_step(vec, dummy, actions):
    vec_obs, vec_rewards, vec_dones, vec_infos = vec.step(actions)
    obs, rewards, dones, infos = dummy.step(actions)
    np.testing.assert_array_equal(vec_obs, obs)
    np.testing.assert_array_equal(vec_rewards, rewards)
    np.testing.assert_array_equal(vec_dones, dones)
    for i in np.flatnonzero(dones):
        np.testing.assert_array_equal(vec_infos[i].pop("terminal_observation"), infos[i].pop("terminal_observation"))
        assert vec_infos[i] == infos[i]
    assert vec.reset_infos == dummy.reset_infos
    return int(dones.sum())


def test_set_options_apply_to_the_next_reset_only_as_in_dummy_vec_env():
    kwargs = {"max_steps": 20}
    vec = HarvestVecEnv(3, seed=4, **kwargs)
    dummy = DummyVecEnv([lambda: gh_harvest.HarvestEnv(**kwargs) for _ in range(3)])
    dummy.seed(4)
    rng = np.random.default_rng(0)
    for options in ({"layout": MAP}, None):  # a reset with the option, then one without
        vec.set_options(options)
        dummy.set_options(options)
        np.testing.assert_array_equal(vec.reset(), dummy.reset())
        assert vec.reset_infos == dummy.reset_infos
        assert (vec.world.layout(0).to_string() == MAP) == (options is not None)
        # The autoresets after it draw random greenhouses again.
        episodes = sum(assert_lockstep_step(vec, dummy, rng.integers(0, 4, 3)) for _ in range(100))
        assert episodes >= 3 * 4


def test_reset_infos_are_the_new_episodes_after_an_autoreset():
    vec = HarvestVecEnv(2, seed=0, max_steps=3)
    vec.reset()
    first = [dict(info) for info in vec.reset_infos]
    for _ in range(3):
        vec.step(np.array([0, 1]))
    assert vec.reset_infos == [vec.world.info(i, success=False) for i in range(2)]
    assert [info["steps"] for info in vec.reset_infos] == [0, 0]
    # New layouts: the first episodes' infos would not do (each env's fruit count differs between them).
    assert all(new["fruits_total"] != old["fruits_total"] for new, old in zip(vec.reset_infos, first, strict=True))


def test_a_layout_option_keeps_a_static_greenhouse_persistent():
    # The option starts the greenhouse afresh once; its autoresets then carry the field over.
    kwargs = {**gym.spec("GreenhouseHarvest-Static-v0").kwargs, "max_steps": 30}
    vec = HarvestVecEnv(2, seed=0, **kwargs)
    singles = [gh_harvest.HarvestEnv(**kwargs) for _ in range(2)]
    vec.set_options({"layout": NAMED_LAYOUTS["greenhouse-10x10"]})
    vec.reset()
    for i, env in enumerate(singles):
        env.reset(seed=i, options={"layout": NAMED_LAYOUTS["greenhouse-10x10"]})
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(150):
        actions = rng.integers(0, 4, 2)
        _, _, dones, infos = vec.step(actions)
        for i, env in enumerate(singles):
            *_, terminated, truncated, _ = env.step(int(actions[i]))
            if terminated or truncated:
                env.reset()
                episodes += 1
                left = infos[i]["fruits_total"] - infos[i]["fruits_collected"]
                assert vec.world.fruit_grid(i).sum() == left  # the field as the episode left it
            assert vec.world.layout(i) == env.layout
    assert episodes >= 8


def test_an_action_outside_the_action_space_is_a_clear_error():
    vec = HarvestVecEnv(3, seed=0)
    vec.reset()
    positions = vec.world.position.copy()
    for bad in (-1, 4):
        with pytest.raises(ValueError, match=rf"action {bad} \(env 2\) is out of range: the actions are 0 to 3"):
            vec.step(np.array([0, 1, bad]))
    np.testing.assert_array_equal(vec.world.position, positions)
    picking = HarvestVecEnv(2, seed=0, pick_action=True)
    picking.reset()
    picking.step(np.array([4, 4]))
    with pytest.raises(ValueError, match=r"the actions are 0 to 4 \(0 up, 1 down, 2 left, 3 right, 4 pick\)"):
        picking.step(np.array([5, 0]))


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (np.array([0.7, 1.9, 2.2]), r"action 0.7 \(env 0\) is not an integer \(a float64 array\)"),
        # The action that is no whole number is named, not env 0's 0.0 (issue 26).
        (np.array([0.0, 1.0, 1.5]), r"action 1.5 \(env 2\) is not an integer \(a float64 array\)"),
        (np.array([0.0, np.nan, 1.0]), r"action nan \(env 1\) is not an integer \(a float64 array\)"),
        (np.array([0.0, 1.0, 2.0]), r"action 0.0 \(env 0\) is not an integer \(a float64 array\)"),
        (np.array([True, False, True]), r"action True \(env 0\) is not an integer \(a bool array\)"),
        (["0", "1", "2"], r"action '0' \(env 0\) is not an integer \(a str32 array\)"),
    ],
)
def test_non_integer_actions_are_refused_not_truncated(actions, message):
    vec = HarvestVecEnv(3, seed=0)
    vec.reset()
    positions = vec.world.position.copy()
    with pytest.raises(ValueError, match=rf"{message}: the actions are 0 to 3 \(0 up, .* 3 right\)"):
        vec.step(actions)
    np.testing.assert_array_equal(vec.world.position, positions)


def test_the_wrong_number_of_actions_is_refused_naming_the_shape():
    vec = HarvestVecEnv(3, seed=0)
    vec.reset()
    for actions in (np.array([0, 1]), np.array(0), np.zeros((2, 3), dtype=np.int64)):
        with pytest.raises(ValueError, match=r"expected 3 action\(s\), one per env \(shape \(3,\)\), got an array"):
            vec.step(actions)
    # Any integer dtype and any shape holding one action per env play as the int64 row they hold.
    twin = HarvestVecEnv(3, seed=0)
    twin.reset()
    for actions in ([1, 2, 3], np.array([[3], [0], [1]], dtype=np.uint8)):
        expected = twin.step(np.asarray(actions, dtype=np.int64).ravel())
        for got, want in zip(vec.step(actions)[:3], expected[:3], strict=True):
            np.testing.assert_array_equal(got, want)


def test_a_numpy_integer_number_of_envs_is_a_plain_int():
    vec = HarvestVecEnv(np.int64(2), seed=0)
    assert vec.num_envs == 2 and type(vec.num_envs) is int
    assert vec.reset().shape == (2, 3, 3, 3)


def test_one_seed_per_env_seeds_each_env_and_none_keeps_its_generator():
    vec = HarvestVecEnv(2)
    singles = [gh_harvest.HarvestEnv() for _ in range(2)]
    assert vec.seed([11, 4]) == [11, 4]
    obs = vec.reset()
    for i, (env, seed) in enumerate(zip(singles, (11, 4), strict=True)):
        np.testing.assert_array_equal(obs[i], env.reset(seed=seed)[0])
    assert vec.rng_seeds == [11, 4]
    vec.seed([None, 8])  # env 0 goes on with its generator, as SyncVectorEnv's reset(seed=None)
    obs = vec.reset()
    np.testing.assert_array_equal(obs[0], singles[0].reset()[0])
    np.testing.assert_array_equal(obs[1], singles[1].reset(seed=8)[0])
    assert vec.rng_seeds == [11, 8]
    with pytest.raises(ValueError, match=r"expected one seed per env, 2, got 3"):
        vec.seed([1, 2, 3])


def test_layout_options_are_checked_before_any_env_resets():
    vec = HarvestVecEnv(2, seed=0)
    vec.reset()
    before = vec.world.layout(0)
    unsolvable = MAP.replace("F", ".", 2)  # one fruit left, capacity 2
    vec.set_options([{"layout": MAP}, {"layout": unsolvable}])
    with pytest.raises(ConfigError) as option_error:
        vec.reset()
    with pytest.raises(ConfigError) as config_error:
        HarvestConfig(layout=unsolvable)
    assert str(option_error.value) == str(config_error.value)
    assert vec.world.layout(0) == before
    vec.set_options({"layout": "BF\nF."})
    with pytest.raises(
        ValueError, match="the layout option of env 0 is 2x2, but HarvestVecEnv plays greenhouses of one shape, 10x10"
    ):
        vec.reset()


def test_what_a_batched_env_cannot_do_is_a_clear_error():
    with pytest.raises(ValueError, match="rgb_array"):
        HarvestVecEnv(2, render_mode="human")
    vec = HarvestVecEnv(3, seed=0)
    vec.set_attr("label", "all")  # one world for all envs: every env gets it
    assert vec.get_attr("label") == ["all"] * 3
    with pytest.raises(ValueError, match="indices=None"):
        vec.set_attr("label", "one", indices=[0])
    assert vec.get_attr("label", indices=[1]) == ["all"]


def test_numpy_integer_seeds_seed_as_python_ones():
    expected = HarvestVecEnv(2, seed=3).reset()
    assert np.array_equal(HarvestVecEnv(np.int64(2), seed=np.int64(3)).reset(), expected)
    venv = HarvestVecEnv(2)
    venv.seed(np.int64(3))
    assert np.array_equal(venv.reset(), expected)


def test_step_or_render_before_reset_is_a_clear_error():
    # The world of a batch never reset holds no episode: its robots stood walled in by red cells (-310 a step).
    vec = HarvestVecEnv(2, seed=0, render_mode="rgb_array")
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
        vec.step(np.array([0, 1]))
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before render\(\)"):
        vec.get_images()
    vec.reset()
    assert vec.step(np.array([0, 1]))[1].shape == (2,)
    assert len(vec.get_images()) == 2


def test_reset_options_are_a_dict_of_known_options_per_env():
    vec = HarvestVecEnv(2, seed=0)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) bogus; the options are: layout"):
        vec.set_options({"bogus": 1})  # a typo of layout: it played a random greenhouse
    with pytest.raises(TypeError, match=r"options must be a dict .* got str"):
        vec.set_options(["layout", {}])
    with pytest.raises(ValueError, match=r"expected one options dict per env, 2, got 1"):
        vec.set_options([{"layout": NAMED_LAYOUTS["greenhouse-10x10"]}])
    vec.set_options([None, {"layout": NAMED_LAYOUTS["greenhouse-10x10"]}])  # None: that env's default
    vec.reset()
    assert vec.world.layout(1) == Layout.from_string(NAMED_LAYOUTS["greenhouse-10x10"])
