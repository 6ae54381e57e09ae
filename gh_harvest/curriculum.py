"""A run's curriculum: stages on easier greenhouses, trained first, whose weights start the run's own training.

A run config's ``curriculum`` is a list of stages, each ``{episodes: N, env: {...}, drqn: {...}}``: greenhouse
settings over the run's own ``env`` (a smaller field, shorter episodes) and algorithm settings over its own. Each
stage trains a fresh model of them for its episodes, with its own exploration schedule and no validation, from
the weights the stage before it ended with; the run then trains from the last stage's weights on its own
greenhouse, with its own schedule, validation and goal. The stages' time counts in the run's training time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

from gh_harvest.algorithms import build_algorithm, run_wrapping
from gh_harvest.make import make_vec_env
from gh_harvest.run_config import stage_config


def train_curriculum(
    config: dict[str, Any], seed: int, on_stage: Callable[[int, int], None] | None = None
) -> tuple[dict[str, Any] | None, int]:
    """Train the config's curriculum; the last stage's weights (None without stages) and its env steps in all.

    :param on_stage: called with (stage number, stages) as each stage starts.
    """
    weights, timesteps = None, 0
    stages = config["curriculum"]
    for k, stage in enumerate(stages):
        if on_stage is not None:
            on_stage(k + 1, len(stages))
        staged = stage_config(config, stage)
        venv = make_vec_env(config["n_envs"], seed=seed + k, env_kwargs=staged["env"], **run_wrapping(config))
        model = build_algorithm(staged, venv, seed + k)
        if weights is not None:
            model.policy.load_state_dict(weights)
        episodes = stage["episodes"]
        per_env = -(-episodes // config["n_envs"])  # SB3 counts each env's episodes
        step_cap = (episodes + config["n_envs"]) * staged["env"].get("max_steps", 200)
        learn: dict[str, Any] = {"total_episodes": episodes} if config["algo"] == "drqn" else {}
        if config["algo"] == "dqn":
            model.total_episodes = episodes  # EpisodicDQN's epsilon runs over the stage's episodes
        model.learn(step_cap, callback=StopTrainingOnMaxEpisodes(per_env), **learn)
        weights, timesteps = model.policy.state_dict(), timesteps + int(model.num_timesteps)
        venv.close()
    return weights, timesteps
