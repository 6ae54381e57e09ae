"""The batched greenhouse for gymnasium users: ``gymnasium.make_vec("GreenhouseHarvest-v0", num_envs=n)``.

A thin gymnasium ``VectorEnv`` face on ``HarvestVecEnv``, so both APIs share one batched core. It
autoresets in the same step (``metadata["autoreset_mode"]`` is ``SAME_STEP``): the last observation
and info of a finished episode are in ``infos["final_obs"]`` and ``infos["final_info"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from gh_harvest.vec_env import HarvestVecEnv

INFO_KEYS = ("fruits_collected", "fruits_total", "load", "collisions", "steps")


class HarvestVectorEnv(VectorEnv):
    """``num_envs`` greenhouses stepped together; ``reset(seed=s)`` seeds env i with ``s + i``."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, render_mode: str | None = None, **env_kwargs: Any):
        self.batch = HarvestVecEnv(num_envs, render_mode=render_mode, **env_kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.single_observation_space = self.batch.observation_space
        self.single_action_space = self.batch.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # This reset's seed and options only, as in gymnasium (HarvestVecEnv.reset leaves none pending).
        if seed is not None:
            self.batch.seed(seed)
        self.batch.set_options(options)
        obs = self.batch.reset()
        return obs, self._step_info()

    def step(self, actions):
        obs, rewards, dones, episode_infos = self.batch.step(np.asarray(actions))
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        finished = np.flatnonzero(dones).tolist()
        for i in finished:
            truncated[i] = episode_infos[i].pop("TimeLimit.truncated")
            terminated[i] = not truncated[i]
        infos = self._step_info()
        for i in finished:
            final_obs = episode_infos[i].pop("terminal_observation")
            infos = self._add_info(infos, {"final_obs": final_obs, "final_info": episode_infos[i]}, i)
        return obs, rewards, terminated, truncated, infos

    def _step_info(self) -> dict[str, np.ndarray]:
        """The infos of every env's current episode; ``is_success`` is False throughout.

        A finished episode has already been reset (its success is in ``final_info``), and an episode
        that goes on has not succeeded yet: as gymnasium's ``SyncVectorEnv`` in ``SAME_STEP`` mode.
        """
        world = self.batch.world
        infos = {key: getattr(world, key).copy() for key in INFO_KEYS}
        infos["is_success"] = np.zeros(self.num_envs, dtype=bool)
        everyone = np.ones(self.num_envs, dtype=bool)
        infos.update({f"_{key}": everyone for key in list(infos)})
        return infos

    def render(self):
        return tuple(self.batch.get_images())
