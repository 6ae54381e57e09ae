"""Building the batched greenhouse for training and evaluation.

Training and evaluation must see the same observations, so both build their envs here: ``HarvestVecEnv`` for
the batch, on the ``HarvestConfig`` keyword arguments a run resolved (``env_ids.env_kwargs``), frame stacking
(along the colour axis) for the memoryless DQN baseline, the previous action and reward as inputs for recurrent
agents that ask for them, and DRQN's visit targets.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecEnv, VecFrameStack, VecMonitor

from gh_harvest.training_rewards import VecTrainingRewards
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.visits import VecVisitTargets
from gh_harvest.wrappers import VecPreviousActionReward


def make_vec_env(
    n_envs: int,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    frame_stack: int = 1,
    previous_action_reward: bool = False,
    visit_targets: bool = False,
    home_targets: bool = False,
    monitor: bool = False,
    training_rewards: dict[str, float] | None = None,
) -> VecEnv:
    """``n_envs`` greenhouses in one ``HarvestVecEnv``, stacking the last ``frame_stack`` observations if > 1,
    and appending each env's previous action and reward (``VecPreviousActionReward``) if asked; ``visit_targets``
    adds DRQN's ``auxiliary_loss`` targets to the infos (``VecVisitTargets``, on the raw windows), ``home_targets``
    the direction of the base to them. ``monitor`` records each episode's return and length for SB3's
    ``rollout/ep_rew_mean`` and ``ep_len_mean`` (``VecMonitor``, on the raw rewards); ``training_rewards`` pays
    the learner otherwise (``VecTrainingRewards``, outermost: what the agent observes keeps the task's rewards)."""
    harvest = HarvestVecEnv(n_envs, seed=seed, **(env_kwargs or {}))
    venv: VecEnv = VecMonitor(harvest) if monitor else harvest
    if visit_targets:
        venv = VecVisitTargets(venv, (harvest.world.height, harvest.world.width), home_direction=home_targets)
    if frame_stack > 1:
        venv = VecFrameStack(venv, frame_stack, channels_order="last")
    if previous_action_reward:
        venv = VecPreviousActionReward(venv)
    if training_rewards:
        venv = VecTrainingRewards(venv, training_rewards)
    return venv
