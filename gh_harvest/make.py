"""Building the batched greenhouse for training and evaluation, and reading a registered env id's settings.

Training and evaluation must see the same observations, so both build their envs here: ``HarvestVecEnv`` for
the batch, on the ``HarvestConfig`` keyword arguments a run resolved (an env id's registered ones, read by
``registered_kwargs``, under the run's overrides: ``run_config.env_kwargs``),
frame stacking (along the colour axis) for the memoryless DQN baseline, the previous action and
reward as inputs for recurrent agents that ask for them, and DRQN's visit targets.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack

from gh_harvest.errors import UserError
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.visits import VecVisitTargets
from gh_harvest.wrappers import VecPreviousActionReward

DEFAULT_ENV_ID = "GreenhouseHarvest-v0"


def registered_kwargs(env_id: str) -> dict[str, Any]:
    """The ``HarvestConfig`` keyword arguments an env id was registered with."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        ids = sorted(name for name in gym.registry if name.startswith("GreenhouseHarvest"))
        raise UserError(f"unknown env id {env_id!r}; registered greenhouse ids: {', '.join(ids)}") from None
    entry = spec.entry_point if isinstance(spec.entry_point, str) else ""
    if not entry.startswith("gh_harvest."):
        raise UserError(f"env id {env_id!r} is not a greenhouse environment of gh_harvest (entry point {entry!r})")
    return dict(spec.kwargs)


def make_vec_env(
    n_envs: int,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    frame_stack: int = 1,
    previous_action_reward: bool = False,
    visit_targets: bool = False,
    home_targets: bool = False,
) -> VecEnv:
    """``n_envs`` greenhouses in one ``HarvestVecEnv``, stacking the last ``frame_stack`` observations if > 1,
    and appending each env's previous action and reward (``VecPreviousActionReward``) if asked; ``visit_targets``
    adds DRQN's ``auxiliary_loss`` targets to the infos (``VecVisitTargets``, on the raw windows), ``home_targets``
    the direction of the base to them."""
    harvest = HarvestVecEnv(n_envs, seed=seed, **(env_kwargs or {}))
    venv: VecEnv = harvest
    if visit_targets:
        venv = VecVisitTargets(harvest, (harvest.world.height, harvest.world.width), home_direction=home_targets)
    if frame_stack > 1:
        venv = VecFrameStack(venv, frame_stack, channels_order="last")
    if previous_action_reward:
        venv = VecPreviousActionReward(venv)
    return venv
