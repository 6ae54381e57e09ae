"""Text maps, random layouts and config validation."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from gh_harvest import ConfigError, HarvestConfig, Layout, LayoutError, random_layout
from gh_harvest.layout import reachable_from

MAP = """
    F#..
    .B.F
    ##..
"""


def test_a_text_map_round_trips():
    layout = Layout.from_string(MAP)
    assert layout.shape == (3, 4)
    assert layout.base == (1, 1)
    assert layout.n_fruits == 2
    assert layout.obstacles.sum() == 3
    assert layout.to_string() == "F#..\n.B.F\n##.."
    assert Layout.from_string(layout.to_string()) == layout


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("....\n..F.", "exactly one base"),
        ("B..B", "exactly one base"),
        ("B.x.", r"unknown character\(s\) 'x'; use B"),
        ("B...\n..", "different lengths"),
        ("", "empty"),
    ],
)
def test_a_bad_map_is_a_clear_error(text, message):
    with pytest.raises(LayoutError, match=message):
        Layout.from_string(text)


@pytest.mark.parametrize(
    ("fruit", "message"),
    [(-1, "fruit counts must be >= 0, the layout has -1"), (10, "a plant bears at most 9 fruits, the layout has 10")],
)
def test_a_layout_with_impossible_fruit_counts_is_refused(fruit, message):
    with pytest.raises(LayoutError, match=message):
        Layout(obstacles=np.zeros((1, 3), bool), fruit=np.array([[0, fruit, 1]]), base=(0, 0))


def test_a_map_file_can_be_given_as_a_path(tmp_path):
    (tmp_path / "map.txt").write_text(MAP)
    config = HarvestConfig(layout=tmp_path / "map.txt")
    assert config.layout == MAP and HarvestConfig(layout=str(tmp_path / "map.txt")) == config
    (tmp_path / "map.png").write_bytes(b"\x89PNG\r\n\x1a\n\xff")
    with pytest.raises(ConfigError, match=r"cannot read the map file .*map.png: not a text file"):
        HarvestConfig(layout=tmp_path / "map.png")


def test_a_missing_map_file_is_a_clear_error(tmp_path):
    with pytest.raises(LayoutError, match="cannot read the map file"):
        Layout.from_file(tmp_path / "nope.txt")
    (tmp_path / "map.txt").write_text(MAP)
    assert Layout.from_file(tmp_path / "map.txt") == Layout.from_string(MAP)


def test_random_layouts_follow_table_i_and_are_solvable():
    config = HarvestConfig()
    rng = np.random.default_rng(0)
    fruit_counts, obstacle_counts = set(), set()
    for _ in range(500):
        layout = random_layout(config, rng)
        assert layout.shape == (10, 10)
        fruit_counts.add(layout.n_fruits)
        obstacle_counts.add(int(layout.obstacles.sum()))
        assert not layout.obstacles[layout.base] and layout.fruit[layout.base] == 0
        assert layout.fruit[layout.reachable()].sum() >= config.capacity
    assert fruit_counts == set(range(2, 11))
    assert obstacle_counts == set(range(5, 21))


def test_random_layouts_resample_until_solvable():
    # Walls everywhere but few cells: most draws cut the base off; every returned layout is solvable.
    config = HarvestConfig(height=4, width=4, min_fruits=2, max_fruits=2, min_obstacles=9, max_obstacles=9)
    rng = np.random.default_rng(1)
    for _ in range(50):
        layout = random_layout(config, rng)
        assert layout.fruit[reachable_from(~layout.obstacles, layout.base)].sum() >= 2


def test_reachability_is_four_connected():
    passable = ~Layout.from_string("B#.\n#..\n...").obstacles
    reach = reachable_from(passable, (0, 0))
    assert reach.sum() == 1
    assert reachable_from(passable, (2, 2)).sum() == 6


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"capacity": 0}, "capacity must be between 1 and 100"),
        ({"height": 1}, "height must be between 2 and 256"),
        ({"max_fruits": 1}, "max_fruits must be between 2"),
        ({"min_fruits": 1}, r"min_fruits must be between 2 and 99 \(at least capacity\), got 1"),
        ({"min_obstacles": 30}, "max_obstacles must be >= 30"),
        ({"max_obstacles": 95}, "does not fit on a 10x10 field"),
        ({"max_steps": 0}, "max_steps must be between 1 and 1000000"),
        ({"view_radius": 1.5}, "view_radius must be an integer"),
        ({"reward_goal": "a lot"}, "reward_goal must be a number"),
        ({"reward_move": float("nan")}, "reward_move must be a number"),
    ],
)
def test_config_errors_name_the_field_and_the_allowed_range(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        gym.make("GreenhouseHarvest-v0", **kwargs)


def test_an_unknown_setting_names_the_valid_ones():
    with pytest.raises(ConfigError, match="unknown setting.*fruits.*valid settings: capacity"):
        gym.make("GreenhouseHarvest-v0", fruits=3)


def test_the_defaults_are_table_i():
    config = HarvestConfig()
    assert (config.height, config.width) == (10, 10)
    assert (config.min_fruits, config.max_fruits, config.min_obstacles, config.max_obstacles) == (2, 10, 5, 20)
    assert (config.capacity, config.max_steps) == (2, 200)
    assert (config.reward_goal, config.reward_fruit, config.reward_collision, config.reward_move) == (
        1000,
        250,
        -300,
        -10,
    )


def test_numpy_numbers_are_taken_and_stored_as_plain_numbers():
    given = {
        "height": np.int64(6),
        "capacity": np.int32(3),
        "reward_goal": np.float32(5.0),
        "ripen_prob": np.float64(0.5),
    }
    config = HarvestConfig(**given, min_fruits=3)
    assert config == HarvestConfig(height=6, capacity=3, reward_goal=5.0, ripen_prob=0.5, min_fruits=3)
    assert [type(getattr(config, name)) for name in given] == [int, int, float, float]
    assert json.loads(json.dumps(config.to_dict())) == config.to_dict()  # serialisable, as run records need
    assert gym.make("GreenhouseHarvest-v0", width=np.uint8(7)).unwrapped.config.width == 7
    assert config.replace(max_steps=np.int16(50)).max_steps == 50
    flagged = HarvestConfig(persistent=np.True_, regrow_steps=5, pick_action=np.bool_(False))
    assert (flagged.persistent, flagged.pick_action) == (True, False) and type(flagged.persistent) is bool
    for kwargs, message in (
        ({"height": np.float64(6.0)}, "height must be an integer"),
        ({"height": np.bool_(True)}, "height must be an integer"),
        ({"reward_move": np.float32("nan")}, "reward_move must be a number"),
    ):
        with pytest.raises(ConfigError, match=message):
            HarvestConfig(**kwargs)


def test_max_episode_steps_is_pointed_to_max_steps():
    with pytest.raises(ConfigError, match=r"unknown setting\(s\) max_episode_steps; .*use max_steps"):
        HarvestConfig.from_kwargs(max_episode_steps=5)
