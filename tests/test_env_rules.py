"""Scripted episodes on text maps that pin every rule of the paper's greenhouse (Section III-B, Table I)."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from conftest import DOWN, LEFT, RIGHT, UP, robot_cell
from gymnasium.error import ResetNeeded

import gh_harvest

# No obstacles near the base; two fruits (a map needs capacity's worth) out of the way of the moves below.
OPEN = """
...F
.B..
...F
"""


def test_each_move_costs_r_m(play):
    env, results = play(OPEN, [RIGHT, DOWN, LEFT, UP])
    assert [r[1] for r in results] == [-10.0] * 4
    assert robot_cell(env) == (1, 1)
    assert not any(r[2] or r[3] for r in results)


@pytest.mark.parametrize(("action", "expected_cell"), [(UP, (0, 1)), (DOWN, (2, 1)), (LEFT, (1, 0)), (RIGHT, (1, 2))])
def test_action_directions(play, action, expected_cell):
    env, _ = play(OPEN, [action])
    assert robot_cell(env) == expected_cell


@pytest.mark.parametrize("action", [UP, LEFT])
def test_moving_off_the_field_is_a_collision_and_the_robot_stays(play, action):
    env, results = play("BF\nF.", [action])
    obs, reward, terminated, truncated, info = results[0]
    assert reward == -10.0 - 300.0
    assert robot_cell(env) == (0, 0)
    assert info["collisions"] == 1
    assert not terminated and not truncated


def test_moving_into_an_obstacle_is_a_collision_and_the_episode_goes_on(play):
    env, results = play(".B#F\n...F", [RIGHT, RIGHT, DOWN])
    assert [r[1] for r in results] == [-310.0, -310.0, -10.0]
    assert robot_cell(env) == (1, 1)
    assert results[-1][4]["collisions"] == 2
    assert not any(r[2] for r in results)


def test_entering_a_fruit_plant_collects_it_and_the_cell_becomes_a_plant(play):
    env, results = play("BF.\n..F", [RIGHT])
    obs, reward, terminated, truncated, info = results[0]
    assert reward == -10.0 + 250.0
    assert info["load"] == 1 and info["fruits_collected"] == 1 and info["fruits_total"] == 2
    assert env.unwrapped.layout.to_string() == "B..\n..F"
    # Leaving and coming back collects nothing more.
    _, back = env.step(LEFT)[:2]
    _, again = env.step(RIGHT)[:2]
    assert back == again == -10.0


def test_capacity_limits_the_load_and_a_fruit_entered_at_full_load_stays(play):
    env, results = play("BFFF", [RIGHT, RIGHT, RIGHT])
    assert [r[1] for r in results] == [240.0, 240.0, -10.0]
    assert results[-1][4]["load"] == 2
    assert env.unwrapped.layout.to_string() == "B..F"


def test_reaching_the_base_with_a_full_load_terminates_with_r_g(play):
    env, results = play("BFF", [RIGHT, RIGHT, LEFT, LEFT])
    rewards = [r[1] for r in results]
    assert rewards == [240.0, 240.0, -10.0, 990.0]
    obs, reward, terminated, truncated, info = results[-1]
    assert terminated and not truncated
    assert info["is_success"] is True
    assert not any(r[4]["is_success"] for r in results[:-1])


def test_the_base_below_capacity_gives_nothing_and_does_not_terminate(play):
    env, results = play("BF.F", [RIGHT, LEFT])
    assert results[-1][1] == -10.0
    assert not results[-1][2]


def test_capacity_is_a_parameter(play):
    _, results = play("BFFF", [RIGHT, RIGHT, RIGHT, LEFT, LEFT, LEFT], capacity=3, min_fruits=3)
    assert results[-1][1] == 990.0 and results[-1][2]


def test_truncation_after_max_steps(play):
    env, results = play(OPEN, [RIGHT, LEFT, RIGHT, LEFT, RIGHT], max_steps=5)
    assert [r[3] for r in results[:5]] == [False] * 4 + [True]
    assert not any(r[2] for r in results[:5])
    assert results[4][4]["is_success"] is False


def test_truncation_defaults_to_200_steps_without_a_time_limit_wrapper():
    env = gh_harvest.HarvestEnv()
    env.reset(seed=0, options={"layout": OPEN})
    truncated = [env.step([RIGHT, LEFT][t % 2])[3] for t in range(200)]
    assert truncated == [False] * 199 + [True]


def test_the_rewards_are_parameters(play):
    _, results = play(
        "BF#",
        [UP, RIGHT, LEFT],
        reward_move=-1,
        reward_collision=-5,
        reward_fruit=7,
        reward_goal=100,
        capacity=1,
        min_fruits=1,
    )
    assert [r[1] for r in results] == [-6.0, 6.0, 99.0]


def test_info_counts_the_episode():
    env = gh_harvest.HarvestEnv()
    _, info = env.reset(seed=0, options={"layout": "BF\nF#"})
    assert info == {
        "fruits_collected": 0,
        "fruits_total": 2,
        "load": 0,
        "collisions": 0,
        "steps": 0,
        "is_success": False,
    }
    env.step(RIGHT)
    env.step(RIGHT)
    *_, info = env.step(DOWN)
    assert info == {
        "fruits_collected": 1,
        "fruits_total": 2,
        "load": 1,
        "collisions": 2,
        "steps": 3,
        "is_success": False,
    }


def test_a_map_of_any_size_plays():
    env = gh_harvest.HarvestEnv()
    obs, _ = env.reset(seed=0, options={"layout": "B" + "." * 27 + "FF"})
    assert obs.shape == (3, 3, 3)
    assert env.unwrapped.layout.shape == (1, 30)
    env.step(RIGHT)
    assert robot_cell(env) == (0, 1)
    # The next unforced reset returns to the configured 10x10 random greenhouses.
    env.reset()
    assert env.unwrapped.layout.shape == (10, 10)


def test_a_fixed_layout_can_be_configured():
    env = gh_harvest.HarvestEnv(layout="BF\nF.", min_fruits=2)
    for seed in range(3):
        env.reset(seed=seed)
        assert env.unwrapped.layout.to_string() == "BF\nF."


def test_an_unknown_reset_layout_type_is_a_clear_error():
    env = gh_harvest.HarvestEnv()
    with pytest.raises(TypeError, match="map text or a Layout"):
        env.reset(options={"layout": 42})


def test_the_robot_starts_on_the_base_of_a_random_layout():
    env = gh_harvest.HarvestEnv()
    for seed in range(20):
        env.reset(seed=seed)
        assert robot_cell(env) == env.unwrapped.layout.base
        assert np.array_equal(env.world.grid(0)[env.unwrapped.layout.base], 2)


@pytest.mark.parametrize("action", [-1, 4, np.int64(7)])
def test_an_action_outside_the_action_space_is_a_clear_error(action):
    env = gh_harvest.HarvestEnv()
    env.reset(seed=0, options={"layout": OPEN})
    with pytest.raises(
        ValueError, match=rf"action {action} is out of range: the actions are 0 to 3 \(0 up, .* 3 right\)"
    ):
        env.step(action)
    assert robot_cell(env) == (1, 1)
    assert env.step(np.int64(RIGHT))[4]["steps"] == 1


def test_the_pick_action_is_in_range_only_with_pick_action():
    env = gh_harvest.HarvestEnv(pick_action=True)
    env.reset(seed=0, options={"layout": OPEN})
    env.step(4)
    with pytest.raises(ValueError, match=r"action 5 is out of range: the actions are 0 to 4"):
        env.step(5)


@pytest.mark.parametrize(
    ("action", "what"),
    [
        (2.5, "a float"),
        ("1", "a str"),
        (True, "a bool"),
        (np.bool_(True), "a bool"),
        (np.float64(1.0), "a float64"),
        (np.array([2.0]), r"not an integer \(a float64 array\)"),
        ([1], "a list"),
    ],
)
def test_a_non_integer_action_is_refused_not_converted(action, what):
    env = gh_harvest.HarvestEnv()
    env.reset(seed=0, options={"layout": OPEN})
    with pytest.raises(ValueError, match=rf"action .* is {what}.*: the actions are 0 to 3 \(0 up, .* 3 right\)"):
        env.step(action)
    assert robot_cell(env) == (1, 1) and env.world.steps[0] == 0


@pytest.mark.parametrize("action", [np.int64(RIGHT), np.uint8(RIGHT), np.array(RIGHT), np.array([RIGHT])])
def test_an_integer_action_may_be_a_numpy_integer_or_an_array_of_one(action):
    env = gh_harvest.HarvestEnv()
    env.reset(seed=0, options={"layout": OPEN})
    reference = gh_harvest.HarvestEnv()
    reference.reset(seed=0, options={"layout": OPEN})
    obs, reward, *_ = env.step(action)
    expected_obs, expected_reward, *_ = reference.step(RIGHT)
    np.testing.assert_array_equal(obs, expected_obs)
    assert reward == expected_reward and robot_cell(env) == (1, 2)


def test_several_actions_or_a_huge_one_are_a_clear_error():
    env = gh_harvest.HarvestEnv()
    env.reset(seed=0, options={"layout": OPEN})
    with pytest.raises(ValueError, match=r"expected one action.*got an array of shape \(2,\)"):
        env.step(np.array([RIGHT, LEFT]))
    with pytest.raises(ValueError, match=rf"action {2**70} is out of range"):
        env.step(2**70)
    assert robot_cell(env) == (1, 1)


@pytest.mark.parametrize(
    ("kwargs", "actions", "ended"), [({}, [RIGHT, RIGHT, LEFT, LEFT], 2), ({"max_steps": 2}, [RIGHT, RIGHT], 3)]
)
def test_stepping_an_episode_that_ended_needs_a_reset(kwargs, actions, ended):
    # A robot home with a full load earned 990 again and again; one truncated went on past max_steps.
    env = gh_harvest.HarvestEnv(**kwargs)
    env.reset(seed=0, options={"layout": "BFF"})
    last = [env.step(action) for action in actions][-1]
    assert last[ended]  # terminated (index 2) or truncated (index 3)
    with pytest.raises(ResetNeeded, match=r"the episode has ended \(terminated or truncated\): call reset\(\)"):
        env.step(LEFT)
    env.reset(seed=0, options={"layout": "BFF"})
    assert env.step(RIGHT)[1] == 240.0


def test_reset_options_are_a_dict_of_known_options():
    env = gh_harvest.HarvestEnv()
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) bogus; the options are: layout"):
        env.reset(options={"bogus": 1})  # a typo of layout: it played a random greenhouse
    with pytest.raises(TypeError, match=r"options must be a dict such as \{'layout': map_text\}, or None, got str"):
        env.reset(options="layout")
    assert env.reset(seed=0, options={})[0].shape == (3, 3, 3)


@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_step_or_render_before_reset_is_a_clear_error(render_mode):
    env = gh_harvest.HarvestEnv(render_mode=render_mode)
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
        env.step(0)
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before render\(\)"):
        env.render()
    copied = pickle.loads(pickle.dumps(env))  # a copy of an env never reset needs a reset too
    with pytest.raises(ResetNeeded):
        copied.step(0)
    env.reset(seed=0, options={"layout": OPEN})
    env.step(RIGHT)
    for twin in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        np.testing.assert_array_equal(twin.step(DOWN)[0], copy.deepcopy(env).step(DOWN)[0])
    assert (env.render() is None) == (render_mode is None)
    made = gym.make("GreenhouseHarvest-v0", render_mode=render_mode)
    made.reset(seed=0)
    made.step(0)
    assert (made.render() is None) == (render_mode is None)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("B.#F\nF#..", "1 fruit\\(s\\) reachable from the base, fewer than 2"),
        ("B3F", "a plant with 3 fruits, more than fruits_per_plant=1"),
        ("BFf", "unripe fruit 'f' but ripeness_levels is 1"),
    ],
)
def test_a_reset_layout_is_checked_as_the_layout_setting_is(text, message):
    with pytest.raises(gh_harvest.ConfigError, match=message) as config_error:
        gh_harvest.HarvestConfig(layout=text)
    env = gh_harvest.HarvestEnv()
    env.reset(seed=0, options={"layout": OPEN})
    for option in (text, gh_harvest.Layout.from_string(text)):
        with pytest.raises(gh_harvest.ConfigError) as option_error:
            env.reset(seed=1, options={"layout": option})
        assert str(option_error.value) == str(config_error.value)
    assert env.layout.to_string() == OPEN.strip()  # the rejected reset changed nothing
