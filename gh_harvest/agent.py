"""``Agent``: a trained model that plays the plain env from its zip alone, one step at a time.

    from gh_harvest.agent import Agent

    agent = Agent.load("models/drqn-visits.zip")
    observation, info = env.reset(seed=1)
    agent.reset()
    reward = 0.0
    while True:
        observation, reward, terminated, truncated, info = env.step(agent.act(observation, reward))
        if terminated or truncated:
            break

The model's inputs record (``gh_harvest.model_inputs``) says what training put around the observation; the agent
builds the same (the previous action and reward, stacked frames) and keeps the recurrent state, so it takes the
actions ``evaluate`` takes with the model behind its training wrappers.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from gh_harvest.algorithms import load_model
from gh_harvest.config import HarvestConfig
from gh_harvest.controller import Controller
from gh_harvest.env_ids import model_env
from gh_harvest.model_inputs import read_inputs
from gh_harvest.wrappers import augment


class Agent(Controller):
    """A model of any of ``drqn``, ``recurrent-ppo``, ``dqn`` as a controller: ``reset()``, then ``act(observation,
    reward)`` per step (see ``Controller``); ``q_values`` holds the last step's for a DRQN.

    :param model: the model (trained, or loaded by ``load``).
    :param inputs: its inputs (``model_inputs.read_inputs``); by default its record, or for a model saved without
        one, read from its observation space on the default greenhouse.
    """

    def __init__(self, model: BaseAlgorithm, inputs: dict[str, Any] | None = None):
        inputs = read_inputs(model) if inputs is None else inputs
        observation = inputs["observation"]
        super().__init__(tuple(observation["shape"]), observation["dtype"], int(model.action_space.n))
        self.model = model
        self.inputs = inputs
        self.frame_stack = inputs["frame_stack"]
        scale = inputs["previous_action_reward"]
        self.reward_scale = None if scale is None else scale["reward_scale"]
        self._state: Any = None
        self._stacked: np.ndarray | None = None

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu", env_kwargs: dict[str, Any] | None = None) -> Agent:
        """The agent of a model zip. ``env_kwargs`` (``HarvestConfig`` fields) matter only for a zip saved without
        an inputs record, read on that greenhouse; by default the run's ``config.yaml`` beside the zip, else the
        default env."""
        model = load_model(path, device=device)
        if getattr(model, "inputs", None) is not None:
            return cls(model, read_inputs(model))
        if env_kwargs is None:
            env_kwargs = model_env(path)[1]
        return cls(model, read_inputs(model, HarvestConfig.from_kwargs(**env_kwargs)))

    def _begin(self, n: int) -> None:
        self._state = None
        if self.frame_stack > 1:
            *window, channels = self.observation_shape
            self._stacked = np.zeros((n, *window, channels * self.frame_stack), dtype=self.observation_dtype)

    def _step(
        self, observations: np.ndarray, prev_actions: np.ndarray, prev_rewards: np.ndarray, starts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        x = observations
        if self._stacked is not None:  # as VecFrameStack: zeros before an episode's first observation
            channels = self.observation_shape[-1]
            self._stacked[starts] = 0
            self._stacked = np.concatenate([self._stacked[..., channels:], observations], axis=-1)
            x = self._stacked
        if self.reward_scale is not None:
            x = augment(x, prev_actions, prev_rewards, self.n_actions, self.reward_scale)
        policy = self.model.policy
        if hasattr(policy, "predict_with_q"):  # a DRQN policy: the same greedy step as its predict, with the values
            actions, q_values, self._state, _ = policy.predict_with_q(x, self._state, starts)
            return actions, q_values
        actions, self._state = self.model.predict(x, state=self._state, episode_start=starts, deterministic=True)
        return actions, None
