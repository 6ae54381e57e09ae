"""A model plays from its zip alone: the inputs record, ``gh_harvest.agent.Agent`` on the plain env, and ``predict``
on the plain env refusing in one line where the model takes more than the window."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from cli_helpers import run_cli
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import gh_harvest
from gh_harvest.agent import Agent
from gh_harvest.algorithms import EpisodicDQN, WindowRecurrentPPO
from gh_harvest.drqn import DRQN
from gh_harvest.equivalence import Recorded
from gh_harvest.evaluation import episode_layouts, evaluate
from gh_harvest.make import make_vec_env
from gh_harvest.model_inputs import INFERRED, RECORDED, read_inputs
from gh_harvest.seeds import EVAL_SEED_START

MODELS = Path(__file__).resolve().parents[1] / "models"
SHIPPED = ["drqn-visits", "drqn-odometry", "drqn-paper-network"]
EPISODES = 1000


class RecordedPredict:
    """A model as ``evaluate`` plays it (behind its training wrappers, through ``predict``), keeping its actions."""

    def __init__(self, model):
        self.model = model
        self.observation_space, self.action_space = model.observation_space, model.action_space
        self.inputs = getattr(model, "inputs", None)
        self.actions: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        actions, state = self.model.predict(observation, state=state, episode_start=episode_start,
                                            deterministic=deterministic)  # fmt: skip
        self.actions.append(np.array(actions))
        return actions, state


def played_actions(recorded_actions: list[np.ndarray], steps: tuple[int, ...]) -> list[list[int]]:
    """Each episode's actions, from the batches of a one-batch evaluation (episode k is env k, from step 0)."""
    table = np.stack(recorded_actions)
    return [table[: steps[k], k].tolist() for k in range(len(steps))]


@pytest.mark.parametrize("name", SHIPPED)
def test_the_agent_takes_the_training_pipeline_s_actions_on_1000_held_out_episodes(name):
    model = DRQN.load(MODELS / f"{name}.zip", device="cpu")
    pipeline = RecordedPredict(model)
    expected = evaluate(pipeline, EPISODES, batch_size=EPISODES)
    agent = Recorded(Agent.load(MODELS / f"{name}.zip"))
    result = evaluate(agent, EPISODES, batch_size=EPISODES)
    assert played_actions(agent.actions, result.steps) == played_actions(pipeline.actions, expected.steps)
    assert result.returns == expected.returns and result.successes == expected.successes


def test_one_robot_plays_a_plain_gymnasium_env_step_by_step_as_evaluate_does():
    agent = Agent.load(MODELS / "drqn-visits.zip")
    expected = evaluate(agent, 20)
    env = gym.make("GreenhouseHarvest-v0")
    for k, layout in enumerate(episode_layouts(20)):
        observation, _ = env.reset(seed=EVAL_SEED_START + k, options={"layout": layout})
        agent.reset()
        reward, episode_return, done = 0.0, 0.0, False
        while not done:
            action = agent.act(observation, reward)
            assert isinstance(action, int) and agent.q_values.shape == (4,)
            observation, reward, terminated, truncated, info = env.step(action)
            episode_return += reward
            done = terminated or truncated
        assert episode_return == expected.returns[k] and info["steps"] == expected.steps[k], k


def test_a_model_that_takes_the_previous_action_and_reward_refuses_the_plain_env_in_one_line():
    model = DRQN.load(MODELS / "drqn-visits.zip", device="cpu")
    env = Monitor(gym.make("GreenhouseHarvest-v0"))
    observation, _ = env.reset(seed=0)
    for batch in (observation, observation[None]):
        with pytest.raises(ValueError, match=r"previous action and reward") as error:
            model.predict(batch, deterministic=True)
        message = str(error.value)
        assert "\n" not in message and "gh_harvest.agent.Agent" in message and "PreviousActionReward" in message
    with pytest.raises(ValueError, match=r"gh_harvest\.agent\.Agent"):
        evaluate_policy(model, env, n_eval_episodes=1)
    # Wrapped as the message says, SB3's evaluate_policy plays it.
    returns, _ = evaluate_policy(model, gh_harvest.wrappers.PreviousActionReward(env), 1, return_episode_rewards=True)
    assert len(returns) == 1


def test_a_model_of_the_window_alone_plays_the_plain_env_through_predict():
    model = DRQN.load(MODELS / "drqn-paper-network.zip", device="cpu")
    env = Monitor(gym.make("GreenhouseHarvest-v0"))
    action, state = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == () and state[0].shape == (1, 1, 64)
    returns, _ = evaluate_policy(model, env, n_eval_episodes=2, return_episode_rewards=True)
    assert len(returns) == 2


@pytest.mark.parametrize("name", SHIPPED)
def test_a_zip_saved_before_the_record_has_its_inputs_read_from_its_observation_space(name):
    with zipfile.ZipFile(MODELS / f"{name}.zip") as archive:
        assert "inputs" not in json.loads(archive.read("data"))  # the shipped zips predate the record
    inputs = Agent.load(MODELS / f"{name}.zip").inputs
    assert inputs["source"] == INFERRED and inputs["observation"] == {"shape": [3, 3, 3], "dtype": "uint8"}
    previous = None if name == "drqn-paper-network" else {"reward_scale": 0.001}
    assert inputs["previous_action_reward"] == previous and inputs["frame_stack"] == 1


def tiny_drqn(venv, policy="LstmQPolicy", **policy_kwargs):
    return DRQN(policy, venv, learning_starts=64, batch_size=4, seq_len=8, burn_in=4, train_freq=4, seed=0,
                policy_kwargs={"net_arch": [16], "lstm_hidden_size": 16, **policy_kwargs})  # fmt: skip


def test_a_new_model_records_its_inputs_in_its_zip_and_plays_from_it(tmp_path):
    env_kwargs = {"view_radius": 2, "max_steps": 60}
    venv = make_vec_env(4, seed=0, env_kwargs=env_kwargs, previous_action_reward=True)
    model = tiny_drqn(venv, lstm_only_inputs=5)
    model.learn(300)
    expected = {"format": 1, "observation": {"shape": [5, 5, 3], "dtype": "uint8"}, "frame_stack": 1,
                "previous_action_reward": {"reward_scale": 0.001}}  # fmt: skip
    assert {key: model.inputs[key] for key in expected} == expected
    assert model.inputs["env"]["view_radius"] == 2 and model.inputs["env"]["max_steps"] == 60
    model.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        assert json.loads(archive.read("data"))["inputs"] == model.inputs
    agent = Agent.load(tmp_path / "model.zip")  # no run config beside it: the record names the env
    assert agent.inputs["source"] == RECORDED and agent.observation_shape == (5, 5, 3)
    assert evaluate(agent, 30, env_kwargs=env_kwargs).returns == evaluate(model, 30, env_kwargs=env_kwargs).returns


def test_a_record_of_another_window_is_refused_on_this_greenhouse():
    model = tiny_drqn(make_vec_env(2, seed=0, env_kwargs={"view_radius": 2}))
    with pytest.raises(gh_harvest.errors.UserError, match=r"\(5, 5, 3\).*\(3, 3, 3\)"):
        evaluate(model, 2)


def test_frame_stacked_dqn_and_recurrent_ppo_play_from_their_zips_too(tmp_path):
    dqn = EpisodicDQN("MlpPolicy", make_vec_env(2, seed=0, frame_stack=3), learning_starts=0, seed=0, device="cpu",
                      policy_kwargs={"net_arch": [8]})  # fmt: skip
    ppo = WindowRecurrentPPO("MlpLstmPolicy", make_vec_env(2, seed=0, previous_action_reward=True), n_steps=8,
                             seed=0, device="cpu", policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]})  # fmt: skip
    assert dqn.inputs["frame_stack"] == 3 and ppo.inputs["previous_action_reward"] == {"reward_scale": 0.001}
    for name, model in (("dqn", dqn), ("ppo", ppo)):
        model.save(tmp_path / f"{name}.zip")
        agent = Agent.load(tmp_path / f"{name}.zip")
        assert evaluate(agent, 12).returns == evaluate(model, 12).returns, name
    with pytest.raises(ValueError, match=r"last 3 \(3, 3, 3\) windows stacked.*VecFrameStack"):
        dqn.predict(np.zeros((3, 3, 3), dtype=np.uint8))


def test_a_plain_sb3_model_without_a_record_is_read_from_its_space():
    model = RecurrentPPO("MlpLstmPolicy", make_vec_env(2, seed=0), n_steps=8, seed=0, device="cpu",
                         policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]})  # fmt: skip
    assert not hasattr(model, "inputs") and read_inputs(model)["source"] == INFERRED
    assert evaluate(Agent(model), 6).returns == evaluate(model, 6).returns


def test_the_agent_refuses_what_is_not_one_window_or_a_batch_of_them_in_one_line():
    agent = Agent.load(MODELS / "drqn-paper-network.zip")
    window = np.zeros((3, 3, 3), dtype=np.uint8)
    for bad, match in (
        (np.zeros((5, 5, 3), dtype=np.uint8), r"shape \(5, 5, 3\).*\(3, 3, 3\)"),
        (window.astype(np.float32) / 255, r"float32.*uint8"),
        (window.astype(np.int64) + 300, r"int64.*uint8"),
    ):
        with pytest.raises(ValueError, match=match):
            agent.act(bad)
    assert agent.act(window.astype(np.int64)) in range(4)  # integers in range: the same pixels
    agent.reset()
    agent.act(np.zeros((4, 3, 3, 3), dtype=np.uint8), np.zeros(4))
    with pytest.raises(ValueError, match=r"2 observations while the episodes under way have 4 robots"):
        agent.act(np.zeros((2, 3, 3, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"reward must be a number or one per robot \(4\)"):
        agent.act(np.zeros((4, 3, 3, 3), dtype=np.uint8), np.zeros(3))
    agent.reset()
    assert agent.act(np.zeros((2, 3, 3, 3), dtype=np.uint8)).shape == (2,)  # a new batch after reset()


@pytest.mark.parametrize("name", SHIPPED)
def test_gh_harvest_evaluate_plays_the_zips_saved_before_the_record(capsys, name):
    code, out, err = run_cli(capsys, "evaluate", "--model", MODELS / f"{name}.zip", "--episodes", "20",
                             "--no-progress", "--no-compare")  # fmt: skip
    assert code == 0, err
    played = evaluate(DRQN.load(MODELS / f"{name}.zip", device="cpu"), 20)
    assert f"{100 * played.success_rate:.1f} %" in out
