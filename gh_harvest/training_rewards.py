"""Rewards the learner trains on in place of the task's: ``VecTrainingRewards``, for shaping that no figure counts.

A run's ``training_rewards`` (e.g. ``{reward_collision: -1000}``) changes what the learner is paid for each event
of a step (a move, a collision, a fruit, the delivery), and ``reward_new_cell`` pays it for a step onto a cell
the robot has not stood on before in the episode while it still has room for fruit (an exploration bonus). The
env, the observation (the previous reward an agent may see included) and every validation and evaluation keep
the task's own rewards (``env``).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from gh_harvest.config import REWARD_FIELDS, SHAPING_REWARDS, HarvestConfig


class VecTrainingRewards(VecEnvWrapper):
    """Pays each step's events at ``rewards`` instead of the greenhouse's own rewards; all else passes through.

    Wrap it outermost, over any wrapper that shows the agent its previous reward: the agent then sees the
    task's rewards and only the learner is paid otherwise. The events are the ``HarvestVecEnv``'s last step's.

    :param venv: a ``HarvestVecEnv`` under any wrappers.
    :param rewards: ``REWARD_FIELDS`` to pay differently, e.g. ``{"reward_collision": -1000.0}``, and
        ``SHAPING_REWARDS`` to pay besides.
    """

    def __init__(self, venv: VecEnv, rewards: dict[str, float]):
        super().__init__(venv)
        fields = (*REWARD_FIELDS, *SHAPING_REWARDS)
        unknown = set(rewards) - set(fields)
        if unknown:
            raise ValueError(f"not rewards of a step: {', '.join(sorted(unknown))}; choose among {fields}")
        self.harvest = venv.unwrapped
        config: HarvestConfig = self.harvest.config
        self.capacity = config.capacity
        self.extra = {name: float(value) - getattr(config, name) for name, value in rewards.items()
                      if name in REWARD_FIELDS}  # fmt: skip
        self.new_cell = float(rewards.get("reward_new_cell", 0.0))
        world = self.harvest.world
        self._rows = np.arange(self.num_envs)
        self._stood = np.zeros((self.num_envs, world.cells_per_env), dtype=bool)  # cells stood on, per episode

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._stood[:] = False
        self._stood[self._rows, self.harvest.world.position] = True
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        collided, collected, terminated = self.harvest.last_events
        events = {"reward_move": 1.0, "reward_collision": collided, "reward_fruit": collected,
                  "reward_goal": terminated}  # fmt: skip
        paid = np.asarray(rewards, dtype=np.float32).copy()
        for name, extra in self.extra.items():
            paid += np.float32(extra) * events[name]
        if self.new_cell:
            paid += np.float32(self.new_cell) * self._new_cells(np.asarray(dones, dtype=bool))
        return obs, paid, dones, infos

    def _new_cells(self, dones: np.ndarray) -> np.ndarray:
        """Which robots stepped onto a cell new to their episode with room for fruit; starts the ended episodes."""
        world = self.harvest.world
        here = world.position  # an ended episode's robot is back on the base: no bonus on a last step
        new = ~self._stood[self._rows, here] & ~dones & (world.load < self.capacity)
        self._stood[dones] = False
        self._stood[self._rows, here] = True
        return new
