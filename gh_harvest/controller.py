"""The robot's policy loop: ``reset()`` when an episode begins, then ``act(observation, reward)`` at every step.

``Controller`` keeps what a recurrent policy carries between steps besides the observation: the previous action,
the previous reward and (in subclasses) the recurrent state. ``gh_harvest.agent.Agent`` runs a model zip with torch,
``gh_harvest.deploy.OnnxAgent`` an exported ONNX file with onnxruntime alone; both play a plain env, one robot
(a ``(3, 3, 3)`` window in, an ``int`` out) or a batch of them (``(n, 3, 3, 3)`` in, ``n`` actions out).
This module needs numpy and gymnasium only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces


class Controller:
    """``reset()`` / ``act(observation, reward)`` bookkeeping; a subclass implements ``_step``.

    :param observation_shape: one robot's observation, as the env (or the robot's camera) gives it.
    :param observation_dtype: its dtype; integer arrays in range are cast to it, anything else is refused.
    :param n_actions: the number of actions.
    """

    def __init__(self, observation_shape: tuple[int, ...], observation_dtype: Any, n_actions: int):
        self.observation_shape = tuple(int(d) for d in observation_shape)
        self.observation_dtype = np.dtype(observation_dtype)
        pixels = self.observation_dtype == np.uint8
        low, high = (0, 255) if pixels else (-np.inf, np.inf)
        self.observation_space = spaces.Box(low, high, self.observation_shape, self.observation_dtype)
        self.action_space = spaces.Discrete(n_actions)
        self.n_actions = n_actions
        self.q_values: np.ndarray | None = None  # of the last ``act``: (n_actions,), or (n, n_actions) for a batch
        self._n: int | None = None  # robots in the episodes under way (None: none begun)
        self._starts = np.ones(0, dtype=bool)  # which of them begin an episode at the next act
        self._prev_action = np.zeros(0, dtype=np.int64)

    def reset(self, envs: Any = None) -> None:
        """Begin a new episode at the next ``act``: for every robot, or for those ``envs`` (indices or a mask).

        The recurrent state goes back to zeros and the previous action and reward to none, as at the start of every
        training episode.
        """
        if envs is None:
            self._starts[:] = True
            return
        if self._n is None:
            raise ValueError("reset(envs) names robots of a batch under way; call act first, or reset() for all")
        self._starts[np.asarray(envs)] = True

    def act(self, observation: Any, reward: Any = 0.0) -> int | np.ndarray:
        """The greedy action for ``observation``, given ``reward``, what the previous action earned.

        :param observation: one robot's window ``observation_shape``, or a batch ``(n, *observation_shape)``.
        :param reward: the reward of the step that led to ``observation`` (the env's units; one per robot for a
            batch); ignored on an episode's first step.
        :return: an ``int`` for one robot, an int64 array of ``n`` actions for a batch.
        """
        batch, single = self._as_batch(observation)
        n = len(batch)
        if n != self._n:
            if self._n is not None and not self._starts.all():
                raise ValueError(
                    f"act got {n} observations while the episodes under way have {self._n} robots; call reset() "
                    "to begin new episodes with another number"
                )
            self._begin(n)
            self._n, self._starts = n, np.ones(n, dtype=bool)
            self._prev_action = np.full(n, -1, dtype=np.int64)
        rewards = np.asarray(reward, dtype=np.float32)
        rewards = np.full(n, rewards) if rewards.ndim == 0 else rewards.reshape(-1)  # contiguous, as runtimes take
        if rewards.shape != (n,):
            raise ValueError(f"reward must be a number or one per robot ({n}), got shape {np.shape(reward)}")
        starts = self._starts
        prev_action, prev_reward = self._prev_action, rewards
        if starts.any():  # per step on a robot: only an episode's first step pays for these
            prev_action = np.where(starts, -1, prev_action)
            prev_reward = np.where(starts, np.float32(0.0), prev_reward)
            self._starts = np.zeros(n, dtype=bool)
        actions, q_values = self._step(batch, prev_action, prev_reward, starts)
        self._prev_action = np.asarray(actions, dtype=np.int64).reshape(n)
        self.q_values = None if q_values is None else (q_values[0] if single else q_values)
        return int(self._prev_action[0]) if single else self._prev_action.copy()

    def _as_batch(self, observation: Any) -> tuple[np.ndarray, bool]:
        """``observation`` as a batch of the recorded dtype, and whether it was one robot's; one-line errors."""
        obs = np.asarray(observation)
        if obs.shape == self.observation_shape:
            obs, single = obs[None], True
        elif obs.shape[1:] == self.observation_shape and len(obs) > 0:
            single = False
        else:
            raise ValueError(
                f"observation has shape {obs.shape}; this policy takes one robot's window {self.observation_shape} "
                f"or a batch (n, {', '.join(map(str, self.observation_shape))})"
            )
        if obs.dtype != self.observation_dtype and not self._castable(obs):
            raise ValueError(
                f"observation is a {obs.dtype} array; this policy takes {self.observation_dtype} values as the env "
                f"gives them{' (colour pixels 0-255, not scaled)' if self.observation_dtype == np.uint8 else ''}"
            )
        return obs.astype(self.observation_dtype, copy=False), single

    def _castable(self, obs: np.ndarray) -> bool:
        """Whether ``obs`` holds exactly values of the policy's dtype: integers in its range, or numbers for floats."""
        if self.observation_dtype.kind == "f":
            return obs.dtype.kind in "iuf"
        info = np.iinfo(self.observation_dtype)
        return obs.dtype.kind in "iu" and info.min <= obs.min() and obs.max() <= info.max

    def _begin(self, n: int) -> None:
        """Make room for the state of ``n`` robots (``act`` zeroes it at each episode's start)."""

    def _step(
        self, observations: np.ndarray, prev_actions: np.ndarray, prev_rewards: np.ndarray, starts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Actions (n,) and Q-values (n, n_actions) or None; ``prev_actions`` is -1 and ``prev_rewards`` 0 where
        ``starts`` (an episode begins: zero the state there)."""
        raise NotImplementedError
