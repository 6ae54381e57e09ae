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

from gh_harvest.render import render_ansi
from gh_harvest.vec_env import HarvestVecEnv

INFO_KEYS = ("fruits_collected", "fruits_total", "load", "collisions", "steps")


class HarvestVectorEnv(VectorEnv):
    """``num_envs`` greenhouses stepped together.

    As gymnasium's ``SyncVectorEnv``: ``reset(seed=s)`` seeds env i with ``s + i`` and
    ``reset(seed=[s_0, s_1, ...])`` with ``s_i`` (``None``: env i goes on with its generator);
    ``np_random_seed`` and ``np_random`` are tuples, one entry per env; ``render()`` returns a
    tuple of one frame (``rgb_array``) or text (``ansi``) per env.
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, render_mode: str | None = None, **env_kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        # ansi text is drawn here, from the batch's world.
        self.batch = HarvestVecEnv(
            num_envs, render_mode="rgb_array" if render_mode == "rgb_array" else None, **env_kwargs
        )
        self.num_envs = self.batch.num_envs
        self.render_mode = render_mode
        self.single_observation_space = self.batch.observation_space
        self.single_action_space = self.batch.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    @property
    def np_random_seed(self) -> tuple[int, ...]:
        """The seed of each env's generator, as ``SyncVectorEnv`` reports its envs' ``np_random_seed``."""
        return tuple(self.batch.rng_seeds)

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """Each env's random generator, as ``SyncVectorEnv`` reports its envs' ``np_random``."""
        return tuple(self.batch._rngs)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Every env anew (one seed for all, or one per env); the observations and infos."""
        # For this reset only, as in gymnasium.
        if seed is not None:
            self.batch.seed(seed)
        self.batch.set_options(options)
        obs = self.batch.reset()
        return obs, self._step_info()

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every env, autoresetting as ``SyncVectorEnv`` in ``SAME_STEP`` mode."""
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

    def render(self) -> tuple[Any, ...]:
        """Each env's whole field, as ``render_mode`` says."""
        if self.render_mode == "ansi":
            return tuple(render_ansi(self.batch.world, i) for i in range(self.num_envs))
        return tuple(self.batch.get_images())
