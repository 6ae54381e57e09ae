"""The scripted baselines: the frontier planner sees only the window, the oracle drives optimal routes."""

from __future__ import annotations

import numpy as np
import pytest

from gh_harvest import HarvestEnv
from gh_harvest.evaluation import evaluate
from gh_harvest.planners import FrontierPlanner, OraclePlanner, RandomPlanner, make_planner
from gh_harvest.seeds import EVAL_SEED_START


def play_single(planner, text: str, bind: bool = False, **kwargs):
    """One episode of ``planner`` on a map through a plain HarvestEnv: (return, info, actions).

    Only with ``bind`` does the planner get the env, and with it the hidden map (the oracle needs it).
    """
    env = HarvestEnv(**kwargs)
    obs, _ = env.reset(seed=0, options={"layout": text})
    if bind:
        planner.bind(env)
    state, start, total, actions = None, np.ones(1, dtype=bool), 0.0, []
    while True:
        action, state = planner.predict(obs[None], state, start)
        actions.append(int(action[0]))
        obs, reward, terminated, truncated, info = env.step(int(action[0]))
        total += reward
        start = np.zeros(1, dtype=bool)
        if terminated or truncated:
            return total, info, actions


def test_oracle_drives_the_shortest_route():
    # Two fruits to the right: 4 steps out, 4 back.
    total, info, actions = play_single(OraclePlanner(), "B.F.F\n.....", bind=True)
    assert info["is_success"] and info["steps"] == 8 and total == 1000 + 2 * 250 - 8 * 10
    assert actions == [3, 3, 3, 3, 2, 2, 2, 2]


def test_oracle_counts_fruit_picked_on_the_way():
    # The only way to the far fruits crosses the near one, which is picked on entering (load 1 of 2).
    total, info, _ = play_single(OraclePlanner(), "BF.F\n####\n...F", bind=True)
    assert info["is_success"] and info["steps"] == 6 and total == 1500 - 60


def test_oracle_beats_or_equals_frontier_on_every_layout():
    oracle, frontier = evaluate(OraclePlanner(), 60), evaluate(FrontierPlanner(), 60)
    assert all(o >= f for o, f in zip(oracle.returns, frontier.returns, strict=True))
    assert oracle.success_rate == 1.0 and oracle.collisions_per_episode == 0


def test_frontier_explores_from_its_window_only():
    # The fruit is out of sight behind a corridor; the planner is never bound to the env (no hidden map).
    total, info, _ = play_single(FrontierPlanner(), "B..#F\n##.#.\n...#.\n.##..\n....F")
    assert info["is_success"] and info["collisions"] == 0
    # Fruit out of sight to the left, or to the right: the oracle, which reads the map, sets off toward it;
    # the frontier planner sees the same empty window in both and makes the same first move.
    left, right = ".......\nFF.B...\n.......", ".......\n...B.FF\n......."
    oracle = [play_single(OraclePlanner(), text, bind=True)[2][0] for text in (left, right)]
    assert oracle == [2, 3]
    frontier = [play_single(FrontierPlanner(), text) for text in (left, right)]
    assert frontier[0][2][0] == frontier[1][2][0]
    assert all(info["is_success"] for _, info, _ in frontier)
    # Bound, it still acts on the window only: the same first move with the hidden map in reach.
    assert [play_single(FrontierPlanner(), text, bind=True)[2] for text in (left, right)] == [a for *_, a in frontier]


def test_frontier_gets_a_fruit_seen_behind_an_obstacle_by_exploring():
    total, info, _ = play_single(FrontierPlanner(), "B#F.\n..#.\n....\nF...")
    assert info["is_success"]


def test_frontier_and_random_levels_on_table_i_layouts():
    frontier, random = evaluate(FrontierPlanner(), 200), evaluate(RandomPlanner(seed=0), 200)
    assert frontier.success_rate >= 0.97 and frontier.collisions_per_episode == 0 and frontier.mean_return > 1000
    assert random.mean_return < -5000 < frontier.mean_return


def test_random_planner_is_reproducible():
    first, second = evaluate(RandomPlanner(seed=3), 20), evaluate(RandomPlanner(seed=3), 20)
    assert first.returns == second.returns


def test_make_planner_names():
    assert isinstance(make_planner("frontier"), FrontierPlanner)
    with pytest.raises(ValueError, match="frontier"):
        make_planner("greedy")


def test_oracle_needs_the_env():
    env = HarvestEnv()
    obs, _ = env.reset(seed=0)
    with pytest.raises(RuntimeError, match="bind"):
        OraclePlanner().predict(obs[None])


@pytest.mark.parametrize("name", ["random", "frontier", "oracle"])
def test_an_unbatched_observation_gets_an_unbatched_action_as_in_sb3(name):
    # SB3's predict takes one env's observation without the batch axis and answers one action without it.
    env = HarvestEnv()
    batched, single = make_planner(name, seed=0), make_planner(name, seed=0)
    batched.bind(env)
    single.bind(env)
    obs, _ = env.reset(seed=EVAL_SEED_START)
    state_b = state_s = None
    for step in range(40):
        start = np.array([step == 0])
        action_b, state_b = batched.predict(obs[None], state_b, start)
        action_s, state_s = single.predict(obs, state_s, bool(step == 0))
        assert action_b.shape == (1,) and action_s.shape == () and int(action_s) == int(action_b[0])
        assert len(state_s) == 1
        obs, _, terminated, truncated, _ = env.step(action_s)
        if terminated or truncated:
            break


def test_a_frontier_planner_bound_to_a_gym_make_env_plays_by_its_rules():
    import gymnasium as gym

    planner = FrontierPlanner()
    env = gym.make("GreenhouseHarvest-MultiFruit-v0")  # behind gymnasium's wrappers, which hide .config
    planner.bind(env)
    config = env.unwrapped.config
    assert (planner.capacity, planner.pick_action) == (config.capacity, config.pick_action) != (2, False)
