"""The observation (the 3x3 colour window), rendering, check_env and determinism."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import RIGHT, assert_obs_equal
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gh_harvest

WHITE, GREEN, RED, GRAY, BLUE, BLACK = (
    (255, 255, 255),
    (0, 255, 0),
    (255, 0, 0),
    (128, 128, 128),
    (0, 0, 255),
    (0, 0, 0),
)


def test_observation_space_is_a_3x3_colour_window():
    env = gym.make("GreenhouseHarvest-v0")
    assert env.observation_space == gym.spaces.Box(0, 255, (3, 3, 3), np.uint8)
    assert env.action_space == gym.spaces.Discrete(4)


def test_each_pixel_is_the_cell_around_the_robot_in_the_palette():
    env = gh_harvest.HarvestEnv()
    obs, _ = env.reset(options={"layout": "F#.\n.B.\n..F"})
    expected = np.array([[GREEN, RED, WHITE], [WHITE, BLUE, WHITE], [WHITE, WHITE, GREEN]], dtype=np.uint8)
    assert_obs_equal(obs, expected)


def test_outside_the_field_is_red_and_the_base_gray():
    env = gh_harvest.HarvestEnv()
    env.reset(options={"layout": "B.F.\n...F"})
    obs, *_ = env.step(RIGHT)
    expected = np.array([[RED, RED, RED], [GRAY, BLUE, GREEN], [WHITE, WHITE, WHITE]], dtype=np.uint8)
    assert_obs_equal(obs, expected)


def test_the_robot_turns_black_at_full_load_and_collected_fruit_turns_white():
    env = gh_harvest.HarvestEnv(capacity=1, min_fruits=1)
    env.reset(options={"layout": "BF."})
    obs, *_ = env.step(RIGHT)
    assert tuple(obs[1, 1]) == BLACK
    obs, *_ = env.step(2)  # left, back onto the base: the episode ends
    assert tuple(obs[1, 2]) == WHITE


def test_view_radius_is_a_parameter():
    env = gym.make("GreenhouseHarvest-v0", view_radius=2)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (5, 5, 3)
    assert tuple(obs[2, 2]) == BLUE


def test_gymnasium_check_env_passes_without_warnings():
    env = gym.make("GreenhouseHarvest-v0").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_sb3_check_env_passes():
    with warnings.catch_warnings():
        # SB3 only notes that its default CnnPolicy wants images of at least 36x36; ours is a 3x3 window.
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message="The minimal resolution for an image")
        sb3_check_env(gh_harvest.HarvestEnv())


def rollout(env, seed: int, n_steps: int = 300):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [obs]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(4)))
        trace += [obs, reward, terminated, truncated, info]
        if terminated or truncated:
            trace.append(env.reset()[0])
    return trace


def test_reset_with_a_seed_is_deterministic():
    a, b = rollout(gh_harvest.HarvestEnv(), seed=7), rollout(gh_harvest.HarvestEnv(), seed=7)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray):
            assert_obs_equal(x, y)
        else:
            assert x == y
    env = gh_harvest.HarvestEnv()
    env.reset(seed=8)
    other = env.unwrapped.layout
    env.reset(seed=7)
    assert env.unwrapped.layout != other


def test_rgb_render_draws_the_field_the_window_and_the_robot():
    env = gym.make("GreenhouseHarvest-v0", render_mode="rgb_array")
    env.reset(options={"layout": "#F.F\n.B..\n...."})
    image = env.render()
    cell = 24
    assert image.shape == (3 * cell, 4 * cell, 3) and image.dtype == np.uint8
    centre = lambda r, c: tuple(image[r * cell + cell // 2, c * cell + cell // 2])  # noqa: E731
    assert centre(0, 0) == RED and centre(0, 1) == GREEN and centre(2, 3) == WHITE
    assert centre(1, 1) == BLUE  # the robot on its base
    assert tuple(image[1 * cell + 3, 1 * cell + 3]) == GRAY  # the base shows around the robot
    # The observed window (rows 0-2, cols 0-2) is outlined in yellow; outside it there is no yellow.
    yellow = np.all(image == (255, 215, 0), axis=-1)
    assert yellow[:, 3 * cell :].sum() == 0
    assert yellow[cell + 5, 0] and yellow[cell + 5, 3 * cell - 1] and yellow[0, cell + 5]


def test_ansi_render_marks_the_robot():
    env = gym.make("GreenhouseHarvest-v0", render_mode="ansi")
    env.reset(options={"layout": "#F.F\n.B.."})
    text = env.render()
    assert text.splitlines()[:2] == ["#F.F", ".R.."]
    assert "load 0/2" in text


def test_bad_render_mode_is_a_clear_error():
    with pytest.raises(ValueError, match="render_mode must be one of"):
        gh_harvest.HarvestEnv(render_mode="human")
