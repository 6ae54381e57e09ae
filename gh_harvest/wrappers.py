"""The previous action and reward as observation inputs, for recurrent agents (R2D2; pomdp-baselines).

A recurrent agent that sees only the 3x3 view must infer from the pixels whether and where it moved; fed its
own last action and reward (a collision is -300), it can integrate its path directly. The paper's network
sees the observation only, so the ``paper`` preset leaves this off.

The augmented observation is one float32 vector: the original observation flattened (uint8 pixels scaled to
[0, 1]), then the one-hot previous action, then the previous reward times ``reward_scale``; the last two are
zero on an episode's first step. ``LstmQPolicy(lstm_only_inputs=n_actions + 1)`` feeds those trailing entries
to its LSTM directly, past the encoder. Both wrappers build the vector with ``augment``, so a model trained
on ``VecPreviousActionReward`` acts the same through ``PreviousActionReward``.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

DEFAULT_REWARD_SCALE = 1e-3


def augmented_space(observation_space: spaces.Box, action_space: spaces.Discrete) -> spaces.Box:
    """The flat float32 Box of ``augment``'s vectors."""
    if not isinstance(observation_space, spaces.Box) or not isinstance(action_space, spaces.Discrete):
        raise ValueError("the previous action and reward need a Box observation space and a Discrete action space")
    size = int(np.prod(observation_space.shape)) + int(action_space.n) + 1
    return spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)


def extra_inputs(action_space: spaces.Discrete) -> int:
    """How many trailing entries the wrappers add: the one-hot action and the reward."""
    return int(action_space.n) + 1


def augment(
    observation: np.ndarray, prev_action: np.ndarray, prev_reward: np.ndarray, n_actions: int, reward_scale: float
) -> np.ndarray:
    """(n, size) vectors from n observations, previous actions (-1: none, at an episode start) and rewards."""
    n = observation.shape[0]
    flat = observation.reshape(n, -1).astype(np.float32)
    if observation.dtype == np.uint8:
        flat *= 1.0 / 255.0
    one_hot = np.zeros((n, n_actions), dtype=np.float32)
    taken = np.flatnonzero(prev_action >= 0)
    one_hot[taken, prev_action[taken]] = 1.0
    reward = (np.asarray(prev_reward, dtype=np.float32) * reward_scale).reshape(n, 1)
    return np.concatenate([flat, one_hot, reward], axis=1)


def is_augmented(agent_space: spaces.Space, observation_space: spaces.Box, action_space: spaces.Discrete) -> bool:
    """Whether an agent whose observation space is ``agent_space`` expects this env's augmented vectors."""
    expected = augmented_space(observation_space, action_space)
    return isinstance(agent_space, spaces.Box) and agent_space.shape == expected.shape


class VecPreviousActionReward(VecEnvWrapper):
    """An SB3 ``VecEnv`` whose observations carry each env's previous action and reward (see the module).

    The ``terminal_observation`` of a finished episode carries that episode's last action and reward; the
    reset observation that replaces it starts the next episode with none.

    :param venv: the vectorised env (a ``Box`` observation, a ``Discrete`` action space).
    :param reward_scale: factor on the reward entry (the greenhouse's rewards run to 1,000).
    """

    def __init__(self, venv: VecEnv, reward_scale: float = DEFAULT_REWARD_SCALE):
        assert isinstance(venv.action_space, spaces.Discrete)
        super().__init__(venv, observation_space=augmented_space(venv.observation_space, venv.action_space))
        self.n_actions = int(venv.action_space.n)
        self.reward_scale = reward_scale
        self._actions = np.full(venv.num_envs, -1, dtype=np.int64)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        none = np.full(self.num_envs, -1, dtype=np.int64)
        return augment(np.asarray(obs), none, np.zeros(self.num_envs), self.n_actions, self.reward_scale)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)  # first: the env refuses bad actions in its words
        self._actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:
                infos[i]["terminal_observation"] = augment(
                    np.asarray(terminal)[None], self._actions[i : i + 1], rewards[i : i + 1], self.n_actions,
                    self.reward_scale,
                )[0]  # fmt: skip
        prev_actions = np.where(dones, -1, self._actions)
        prev_rewards = np.where(dones, 0.0, rewards)
        return (
            augment(np.asarray(obs), prev_actions, prev_rewards, self.n_actions, self.reward_scale),
            rewards,
            dones,
            infos,
        )


class PreviousActionReward(gym.Wrapper):
    """The single-env twin of ``VecPreviousActionReward``, for gymnasium code and SB3's ``evaluate_policy``.

    :param env: a gymnasium env with a ``Box`` observation and a ``Discrete`` action space.
    :param reward_scale: factor on the reward entry.
    """

    def __init__(self, env: gym.Env, reward_scale: float = DEFAULT_REWARD_SCALE):
        super().__init__(env)
        assert isinstance(env.observation_space, spaces.Box) and isinstance(env.action_space, spaces.Discrete)
        self.observation_space = augmented_space(env.observation_space, env.action_space)
        self.n_actions = int(env.action_space.n)
        self.reward_scale = reward_scale

    def _augment(self, obs: np.ndarray, action: int, reward: SupportsFloat) -> np.ndarray:
        prev = np.array([action], dtype=np.int64)
        return augment(np.asarray(obs)[None], prev, np.array([float(reward)]), self.n_actions, self.reward_scale)[0]

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self._augment(obs, -1, 0.0), info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._augment(obs, int(action), reward), reward, terminated, truncated, info
