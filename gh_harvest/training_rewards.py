"""Rewards the learner trains on in place of the task's: ``VecTrainingRewards``, for shaping that no figure counts.

A run's ``training_rewards`` (e.g. ``{reward_collision: -1000}``) changes what the learner is paid for each event
of a step (a move, a collision, a fruit, the delivery) while the env, the observation (the previous reward an
agent may see included) and every validation and evaluation keep the task's own rewards (``env``).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from gh_harvest.config import REWARD_FIELDS, HarvestConfig


class VecTrainingRewards(VecEnvWrapper):
    """Pays each step's events at ``rewards`` instead of the greenhouse's own rewards; all else passes through.

    Wrap it outermost, over any wrapper that shows the agent its previous reward: the agent then sees the
    task's rewards and only the learner is paid otherwise. The events are the ``HarvestVecEnv``'s last step's.

    :param venv: a ``HarvestVecEnv`` under any wrappers.
    :param rewards: ``REWARD_FIELDS`` to pay differently, e.g. ``{"reward_collision": -1000.0}``.
    """

    def __init__(self, venv: VecEnv, rewards: dict[str, float]):
        super().__init__(venv)
        unknown = set(rewards) - set(REWARD_FIELDS)
        if unknown:
            raise ValueError(f"not rewards of a step: {', '.join(sorted(unknown))}; choose among {REWARD_FIELDS}")
        self.harvest = venv.unwrapped
        config: HarvestConfig = self.harvest.config
        self.extra = {name: float(value) - getattr(config, name) for name, value in rewards.items()}

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        collided, collected, terminated = self.harvest.last_events
        events = {"reward_move": 1.0, "reward_collision": collided, "reward_fruit": collected,
                  "reward_goal": terminated}  # fmt: skip
        paid = np.asarray(rewards, dtype=np.float32).copy()
        for name, extra in self.extra.items():
            paid += np.float32(extra) * events[name]
        return obs, paid, dones, infos
