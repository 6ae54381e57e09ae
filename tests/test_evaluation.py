"""The shared evaluation: held-out layouts, batched play equal to one-env play, models and planners alike."""

from __future__ import annotations

import numpy as np
import pytest
from sb3_contrib import RecurrentPPO
from stable_baselines3 import DQN

from gh_harvest import HarvestConfig, HarvestEnv
from gh_harvest.errors import UserError
from gh_harvest.evaluation import episode_layouts, evaluate, evaluation_layouts
from gh_harvest.evaluation_report import EvaluationResult, format_markdown
from gh_harvest.make import make_vec_env
from gh_harvest.planners import FrontierPlanner, OraclePlanner
from gh_harvest.seeds import EVAL_SEED_START
from gh_harvest.vec_env import HarvestVecEnv


def test_episode_k_plays_the_layout_of_reset_with_seed_start_plus_k():
    layouts = evaluation_layouts(5)
    env = HarvestEnv()
    for k, layout in enumerate(layouts):
        env.reset(seed=EVAL_SEED_START + k)
        assert env.unwrapped.layout == layout
    assert layouts[0] != layouts[1]


def reference_returns(agent, n_episodes: int, recurrent: bool = False, **env_kwargs) -> list[float]:
    """The protocol written plainly: one HarvestEnv, one episode at a time."""
    returns = []
    env = HarvestEnv(**env_kwargs)
    for k in range(n_episodes):
        obs, _ = env.reset(seed=EVAL_SEED_START + k)
        if isinstance(agent, OraclePlanner | FrontierPlanner):
            agent.bind(env)
        state, start, total, done = None, np.ones(1, dtype=bool), 0.0, False
        while not done:
            action, state = agent.predict(obs[None], state=state, episode_start=start, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(int(action[0]))
            total, done, start = total + reward, terminated or truncated, np.zeros(1, dtype=bool)
        returns.append(total)
    return returns


@pytest.mark.parametrize("planner", [OraclePlanner, FrontierPlanner])
def test_batched_evaluation_equals_one_env_at_a_time(planner):
    batched = evaluate(planner(), 30, batch_size=7)
    assert list(batched.returns) == reference_returns(planner(), 30)


def test_recurrent_model_carries_its_state_like_one_env_play():
    model = RecurrentPPO("MlpLstmPolicy", HarvestVecEnv(2, seed=0), n_steps=8, seed=0, device="cpu",
                         policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]})  # fmt: skip
    batched = evaluate(model, 6)
    assert list(batched.returns) == pytest.approx(reference_returns(model, 6))


def test_frame_stacked_dqn_is_detected_and_mismatched_spaces_are_refused():
    model = DQN("MlpPolicy", make_vec_env(2, seed=0, frame_stack=4), learning_starts=0, seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]})  # fmt: skip
    result = evaluate(model, 4)
    assert result.episodes == 4
    with pytest.raises(UserError, match="shape"):
        evaluate(model, 2, env_kwargs={"view_radius": 2})


def test_a_plain_recurrent_ppo_on_a_window_sb3_transposed_plays_as_trained():
    # SB3 reads a 5x5x3 window as channel-last and trains a plain model on it turned to (3, 5, 5); its predict
    # turns the env's window the same way, so evaluate() plays it (gh-harvest's own models keep (5, 5, 3)).
    model = RecurrentPPO("MlpLstmPolicy", HarvestVecEnv(2, seed=0, view_radius=2), n_steps=8, seed=0, device="cpu",
                         policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]})  # fmt: skip
    assert model.observation_space.shape == (3, 5, 5)
    batched = evaluate(model, 4, env_kwargs={"view_radius": 2})
    assert list(batched.returns) == pytest.approx(reference_returns(model, 4, view_radius=2))


def test_a_plain_frame_stacked_dqn_on_a_window_sb3_transposed_plays_and_replays_as_trained():
    from gh_harvest.episode import GreedyEpisode
    from gh_harvest.model_wrapping import observation_wrapping

    env_kwargs = {"view_radius": 3}
    model = DQN("MlpPolicy", make_vec_env(2, seed=0, env_kwargs=env_kwargs, frame_stack=2), seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]})  # fmt: skip
    assert model.observation_space.shape == (6, 7, 7)  # the 7x7x6 stack, transposed by SB3
    wrapping = observation_wrapping(model, HarvestConfig.from_kwargs(**env_kwargs))
    assert wrapping == {"frame_stack": 2, "previous_action_reward": False}
    result = evaluate(model, 3, env_kwargs=env_kwargs)
    for k, layout in enumerate(episode_layouts(3, **env_kwargs)):
        episode = GreedyEpisode(model, layout, env_kwargs, seed=EVAL_SEED_START + k, **wrapping)
        actions = [action for action, _ in episode]
        assert len(actions) == episode.info["steps"] == result.steps[k]
        assert episode.info["collisions"] == result.collisions[k]
        assert episode.info["fruits_collected"] == result.fruits_collected[k]


def test_summary_figures_from_episodes():
    result = EvaluationResult.from_episodes(
        returns=np.array([1400.0, -2000.0]),
        successes=np.array([True, False]),
        steps=np.array([10, 200]),
        collisions=np.array([0, 3]),
        delivered=np.array([2, 0]),
    )
    assert result.success_rate == 0.5 and result.mean_return == -300.0
    assert result.min_return == -2000.0 and result.max_return == 1400.0
    assert result.collisions_per_episode == 1.5 and result.steps_per_success == 10.0
    assert result.fruits_per_100_steps == pytest.approx(100 * 2 / 210)
    assert "| frontier | 50.0 % | -300.0 |" in format_markdown({"frontier": result})


def test_a_fixed_layout_plays_every_episode_on_that_map():
    result = evaluate(OraclePlanner(), 3, env_kwargs={"layout": "B.F.F\n....."})
    assert result.returns == (1420.0, 1420.0, 1420.0)


@pytest.mark.parametrize("bad", [0, -3, 1.5])
def test_episodes_must_be_positive(bad):
    with pytest.raises(UserError, match="positive"):
        evaluate(OraclePlanner(), bad)


def test_a_replayed_episode_is_the_same_episode_on_a_random_variant():
    from gh_harvest.animation import play_frames
    from gh_harvest.env import VARIANTS
    from gh_harvest.evaluation import evaluation_layouts
    from gh_harvest.planners import make_planner

    kwargs = VARIANTS["GreenhouseHarvest-Ripening-v0"]  # fruit ripens at random: the seed decides the episode
    layout = evaluation_layouts(1, 0, **kwargs)[0]
    planner = make_planner("frontier", HarvestConfig.from_kwargs(**kwargs))
    first, _ = play_frames(planner, layout, kwargs, seed=3)
    again, _ = play_frames(planner, layout, kwargs, seed=3)
    other, _ = play_frames(planner, layout, kwargs, seed=4)
    assert len(first) == len(again) and all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert len(first) != len(other) or any(not np.array_equal(a, b) for a, b in zip(first, other, strict=True))


@pytest.mark.parametrize("variant", ["GreenhouseHarvest-Ripening-v0", "GreenhouseHarvest-Static-v0"])
def test_a_replay_is_the_evaluated_episode(variant):
    from gh_harvest.animation import play_frames
    from gh_harvest.env import VARIANTS
    from gh_harvest.planners import make_planner

    kwargs = VARIANTS[variant]
    config = HarvestConfig.from_kwargs(**kwargs)
    for seed in (EVAL_SEED_START, EVAL_SEED_START + 7):
        played = evaluate(make_planner("frontier", config), 1, seed=seed, env_kwargs=kwargs)
        frames, info = play_frames(
            make_planner("frontier", config), episode_layouts(1, seed, **kwargs)[0], kwargs, seed=seed
        )
        assert len(frames) - 1 == played.steps[0] and info["is_success"] == played.successes[0]
        assert info["collisions"] == played.collisions[0]


@pytest.mark.parametrize(("env_kwargs", "episodes"), [({"view_radius": 2}, 10), ({"capacity": 3, "min_fruits": 3}, 20)])
def test_a_frontier_planner_built_without_a_config_plays_by_the_evaluated_greenhouse(env_kwargs, episodes):
    matched = evaluate(FrontierPlanner(HarvestConfig.from_kwargs(**env_kwargs)), episodes, env_kwargs=env_kwargs)
    planner = FrontierPlanner()
    played = evaluate(planner, episodes, env_kwargs=env_kwargs)
    assert played.returns == matched.returns and played.success_rate == matched.success_rate >= 0.9
    # Bound to each greenhouse in turn, it plays by each one's rules: the default one's again after.
    assert evaluate(planner, 5).returns == evaluate(FrontierPlanner(HarvestConfig()), 5).returns


def test_a_frontier_planner_built_for_another_greenhouse_is_refused():
    with pytest.raises(UserError, match=r"view_radius 1 \(the greenhouse's: 2\)"):
        evaluate(FrontierPlanner(HarvestConfig()), 2, env_kwargs={"view_radius": 2})
    with pytest.raises(UserError, match=r"capacity 2 \(the greenhouse's: 3\)"):
        evaluate(FrontierPlanner(HarvestConfig()), 2, env_kwargs={"capacity": 3, "min_fruits": 3})
    # Settings it does not play by (the rewards) are no mismatch.
    rewards = {"reward_move": -1.0}
    assert evaluate(FrontierPlanner(HarvestConfig()), 3, env_kwargs=rewards).successes == (
        evaluate(FrontierPlanner(HarvestConfig.from_kwargs(**rewards)), 3, env_kwargs=rewards).successes
    )


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_batch_size_must_be_a_positive_integer(bad):
    with pytest.raises(UserError, match=f"batch_size .*must be a positive integer, got {bad!r}"):
        evaluate(OraclePlanner(), 3, batch_size=bad)


def test_another_action_space_is_refused_in_terms_of_the_library_and_the_cli():
    from types import SimpleNamespace

    from gymnasium import spaces

    from gh_harvest.env import VARIANTS

    multi_fruit = "GreenhouseHarvest-MultiFruit-v0"
    with pytest.raises(UserError) as refused:
        evaluate(SimpleNamespace(action_space=spaces.Discrete(5)), 2)  # a model with a pick action, on v0
    message = str(refused.value)
    assert f"env_kwargs=gh_harvest.VARIANTS[{multi_fruit!r}]" in message and f"--env-id {multi_fruit}" in message
    with pytest.raises(UserError) as refused:
        evaluate(SimpleNamespace(action_space=spaces.Discrete(4)), 2, env_kwargs=VARIANTS[multi_fruit])
    message = str(refused.value)  # a 4-action model may be of several variants, v0's settings being none
    assert "env_kwargs=gh_harvest.VARIANTS[<id>], none for GreenhouseHarvest-v0; --env-id <id>" in message
    assert "one of GreenhouseHarvest-v0, GreenhouseHarvest-Static-v0" in message


def test_a_numpy_integer_batch_size_is_taken():
    from gh_harvest.planners import RandomPlanner

    assert evaluate(RandomPlanner(), 4, batch_size=np.int64(2)).episodes == 4
