"""The previous action and reward as inputs: the wrappers' vectors, their lockstep twins, and DRQN on them."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import gh_harvest
from gh_harvest.drqn import DRQN
from gh_harvest.errors import UserError
from gh_harvest.evaluation import evaluate, evaluation_layouts
from gh_harvest.make import make_vec_env
from gh_harvest.model_wrapping import observation_wrapping
from gh_harvest.run_config import resolve
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.wrappers import PreviousActionReward, VecPreviousActionReward

N_PIXELS = 27  # the 3x3 view's colour pixels
SMALL = {"height": 3, "width": 3, "min_fruits": 3, "max_fruits": 5, "min_obstacles": 0, "max_obstacles": 1}


def split(vector: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    return vector[:N_PIXELS], vector[N_PIXELS : N_PIXELS + 4], float(vector[-1])


def test_vectors_hold_the_scaled_view_then_the_previous_action_and_reward():
    base = HarvestVecEnv(3, seed=0)
    venv = VecPreviousActionReward(base, reward_scale=0.01)
    assert venv.observation_space.shape == (N_PIXELS + 5,)
    first = venv.reset()
    assert np.all(first[:, N_PIXELS:] == 0.0)
    pixels = base.world.observe()
    np.testing.assert_allclose(first[:, :N_PIXELS], pixels.reshape(3, -1) / 255.0)
    obs, rewards, _, _ = venv.step(np.array([0, 2, 3]))
    for i, action in enumerate([0, 2, 3]):
        view, one_hot, reward = split(obs[i])
        np.testing.assert_allclose(view, base.world.observe()[i].reshape(-1) / 255.0)
        assert one_hot.tolist() == [1.0 if a == action else 0.0 for a in range(4)]
        assert reward == pytest.approx(rewards[i] * 0.01)


def test_an_episode_end_keeps_its_last_action_and_the_next_episode_starts_with_none():
    venv = VecPreviousActionReward(HarvestVecEnv(2, seed=3, max_steps=5), reward_scale=1.0)
    venv.reset()
    for _ in range(4):
        venv.step(np.array([1, 1]))
    obs, rewards, dones, infos = venv.step(np.array([2, 3]))
    assert dones.all()
    for i, action in enumerate([2, 3]):
        _, last_action, last_reward = split(infos[i]["terminal_observation"])
        assert last_action.argmax() == action and last_reward == rewards[i]
        assert np.all(obs[i, N_PIXELS:] == 0.0)


@pytest.mark.parametrize("kwargs", [{}, SMALL])
def test_single_env_wrapper_matches_the_vec_wrapper_in_lockstep(kwargs):
    venv = VecPreviousActionReward(HarvestVecEnv(3, seed=5, **kwargs))
    singles = [PreviousActionReward(gh_harvest.HarvestEnv(**kwargs)) for _ in range(3)]
    vec_obs = venv.reset()
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(vec_obs[i], env.reset(seed=5 + i)[0])
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(600):
        actions = rng.integers(0, 4, 3)
        vec_obs, _, dones, infos = venv.step(actions)
        for i, env in enumerate(singles):
            obs, _, terminated, truncated, _ = env.step(int(actions[i]))
            if terminated or truncated:
                episodes += 1
                np.testing.assert_array_equal(infos[i]["terminal_observation"], obs)
                obs, _ = env.reset()
            np.testing.assert_array_equal(vec_obs[i], obs)
    assert episodes >= 6


def test_drqn_feeds_the_extra_inputs_to_the_lstm_and_evaluation_rewraps_the_env():
    venv = make_vec_env(4, seed=0, previous_action_reward=True)
    model = DRQN("LstmQPolicy", venv, learning_starts=64, batch_size=4, seq_len=8, burn_in=4, train_freq=4,
                 policy_kwargs={"lstm_only_inputs": 5, "net_arch": [16], "lstm_hidden_size": 16}, seed=0)  # fmt: skip
    assert model.q_net.encoder[0].in_features == N_PIXELS
    assert model.q_net.lstm.input_size == 16 + 5
    model.learn(400)
    assert model._n_updates > 0
    assert observation_wrapping(model, gh_harvest.HarvestConfig()) == {
        "frame_stack": 1,
        "previous_action_reward": True,
    }
    batched = evaluate(model, 4)
    # SB3's own evaluate_policy on the single-env wrapper plays the same first layouts the same way.
    returns = []
    for layout in evaluation_layouts(4):
        single = DummyVecEnv([lambda: PreviousActionReward(Monitor(gh_harvest.HarvestEnv()))])
        single.set_options({"layout": layout})
        episode_returns, _ = evaluate_policy(model, single, n_eval_episodes=1, return_episode_rewards=True)
        returns.append(episode_returns[0])
    assert returns == pytest.approx(list(batched.returns))


def test_run_config_rejects_previous_action_reward_for_dqn_and_non_booleans():
    assert resolve("paper")["previous_action_reward"] is False
    with pytest.raises(UserError, match="recurrent"):
        resolve("paper", overrides={"algo": "dqn", "previous_action_reward": True})
    with pytest.raises(UserError, match="true or false"):
        resolve("paper", overrides={"previous_action_reward": "yes"})


def test_lstm_only_inputs_must_leave_the_encoder_something():
    with pytest.raises(ValueError, match="lstm_only_inputs"):
        DRQN("LstmQPolicy", HarvestVecEnv(1, seed=0), policy_kwargs={"lstm_only_inputs": 27})


def test_the_odometry_preset_is_the_paper_preset_plus_its_additions():
    paper, odometry = resolve("paper"), resolve("odometry")
    assert odometry["previous_action_reward"] is True and odometry["drqn"]["action_count_loss"] == 1.0
    assert (odometry["validate_every"], odometry["validate_from"]) == (500, 10000)
    assert paper["previous_action_reward"] is False and "action_count_loss" not in paper["drqn"]
    assert paper["validate_every"] == 0
    assert odometry["drqn"]["exploration_decay"] == "exponential" and "exploration_decay" not in paper["drqn"]
    odometry["drqn"].pop("action_count_loss")
    odometry["drqn"].pop("exploration_decay")
    same_run_keys = {key: paper[key] for key in ("previous_action_reward", "validate_every", "validate_from")}
    assert {**odometry, **same_run_keys} == paper
    with pytest.raises(UserError, match="odometry, paper"):
        resolve("nonexistent")


def test_the_visits_preset_is_the_odometry_preset_plus_visit_targets_a_q_head_layer_and_a_collision_limit():
    odometry, visits = resolve("odometry"), resolve("visits")
    assert visits["visit_targets"] is True and odometry["visit_targets"] is False
    assert visits["drqn"].pop("auxiliary_loss") == 1.0 and "auxiliary_loss" not in odometry["drqn"]
    assert visits["drqn"]["policy_kwargs"].pop("q_net_arch") == [64]
    assert (visits["validation_episodes"], visits["validation_max_collisions"]) == (1000, 0.05)
    assert (odometry["validation_episodes"], odometry["validation_max_collisions"]) == (200, None)
    assert {**visits, "visit_targets": False, "validation_episodes": 200, "validation_max_collisions": None} == odometry
