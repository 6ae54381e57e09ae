"""What ``gh-harvest train --env-id VARIANT`` trains without ``--preset``: the variant's preset."""

from __future__ import annotations

import pytest

from gh_harvest import VARIANTS
from gh_harvest.run_config import DEFAULT_PRESET, VARIANT_PRESETS, load_preset, resolve


def test_every_variant_has_a_preset_that_trains_it_to_a_goal_relative_to_the_frontier_planner():
    assert set(VARIANT_PRESETS) == set(VARIANTS)
    for env_id in VARIANTS:
        config = resolve(None, overrides={"env_id": env_id})
        assert config["env_id"] == env_id and config["algo"] == "drqn"
        assert config["validation_goal"]["return_vs_frontier"] >= 0.9
        assert config["env"] == {**config["env"], **VARIANTS[env_id]}


@pytest.mark.parametrize("name", sorted(set(VARIANT_PRESETS.values()) - {"frontier-goal"}))
def test_a_variant_s_own_preset_names_its_greenhouse(name):
    env_id = load_preset(name)["env_id"]
    assert VARIANT_PRESETS[env_id] == name


def test_the_base_greenhouse_and_the_baselines_keep_their_defaults():
    assert resolve(None)["validation_goal"] == load_preset(DEFAULT_PRESET)["validation_goal"]
    rows = resolve(None, overrides={"env_id": "GreenhouseHarvest-Rows-v0", "algo": "dqn"})
    assert rows["validation_goal"] is None and rows["episodes"] == load_preset("paper")["episodes"]
    # An explicit preset wins over the variant's.
    assert resolve("fast", overrides={"env_id": "GreenhouseHarvest-Rows-v0"})["training_rewards"] == {
        "reward_collision": -1000
    }
