"""Invariants of the rules under arbitrary layouts and action sequences (hypothesis)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

import gh_harvest
from gh_harvest.world import OBSTACLE

CONFIG = gh_harvest.HarvestConfig()
episodes = st.tuples(st.integers(0, 2**31 - 1), st.lists(st.integers(0, 3), min_size=1, max_size=250))


@settings(max_examples=150, deadline=None)
@given(episodes)
def test_invariants_hold_on_every_step(episode):
    seed, actions = episode
    env = gh_harvest.HarvestEnv()
    _, info = env.reset(seed=seed)
    placed = info["fruits_total"]
    total_return = 0.0
    for steps, action in enumerate(actions, start=1):
        _, reward, terminated, truncated, info = env.step(action)
        total_return += reward
        world = env.world
        row, col = world.to_row_col(world.position[0])
        # The robot never stands on an obstacle nor leaves the field.
        assert 0 <= row < world.height and 0 <= col < world.width
        assert world.grid(0)[row, col] != OBSTACLE
        # Fruit is conserved: on the field plus collected equals placed.
        assert env.unwrapped.layout.n_fruits + info["fruits_collected"] == placed
        assert 0 <= info["load"] <= CONFIG.capacity and info["load"] == info["fruits_collected"]
        # The return is the sum of the event rewards.
        expected = (
            steps * CONFIG.reward_move
            + info["collisions"] * CONFIG.reward_collision
            + info["fruits_collected"] * CONFIG.reward_fruit
            + info["is_success"] * CONFIG.reward_goal
        )
        assert total_return == expected
        assert terminated == info["is_success"]
        assert truncated == (steps >= CONFIG.max_steps and not terminated)
        if terminated or truncated:
            break


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_every_random_layout_has_enough_reachable_fruit(seed):
    env = gh_harvest.HarvestEnv()
    env.reset(seed=seed)
    layout = env.unwrapped.layout
    assert layout.fruit[layout.reachable()].sum() >= CONFIG.capacity
    assert 2 <= layout.n_fruits <= 10 and 5 <= layout.obstacles.sum() <= 20
