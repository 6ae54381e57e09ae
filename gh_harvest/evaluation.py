"""Evaluation on held-out greenhouses: one protocol for trained models and planners alike.

Episode ``k`` plays the layout of ``HarvestEnv.reset(seed=EVAL_SEED_START + k)``. Training seeds are
small (``seed .. seed + n_envs - 1``), so these layouts are never trained on. The episodes run in
batches through ``HarvestVecEnv`` (env ``i`` of a batch plays exactly one episode, its layout passed by
``set_options``), so a thousand episodes take a few hundred batched steps.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from typing import Any

import numpy as np

from gh_harvest.config import HarvestConfig
from gh_harvest.controller import Controller
from gh_harvest.env import HarvestEnv
from gh_harvest.errors import UserError
from gh_harvest.evaluation_report import EvaluationResult
from gh_harvest.layout import Layout
from gh_harvest.make import make_vec_env
from gh_harvest.model_wrapping import observation_wrapping
from gh_harvest.planners import Planner
from gh_harvest.seeds import EVAL_SEED_START


def episode_layouts(n_episodes: int, seed: int = EVAL_SEED_START, **env_kwargs: Any) -> list[Layout | None]:
    """The layout option ``evaluate`` plays episode k with (reset with ``seed + k``): the layout that reset draws,
    or None for every episode where the config has a layout of its own.

    ``GreedyEpisode(agent, episode_layouts(1, s, **kw)[0], kw, seed=s)`` replays that very episode, its random
    ripening and regrowth included.
    """
    if HarvestConfig.from_kwargs(**env_kwargs).layout is not None:
        return [None] * n_episodes
    return list(evaluation_layouts(n_episodes, seed, **env_kwargs))


def evaluation_layouts(n_episodes: int, seed: int = EVAL_SEED_START, **env_kwargs: Any) -> list[Layout]:
    """The layouts of episodes ``0 .. n_episodes - 1``: those of ``HarvestEnv.reset(seed=seed + k)``."""
    env = HarvestEnv(**env_kwargs)
    layouts = []
    for k in range(n_episodes):
        env.reset(seed=seed + k)
        layouts.append(env.layout)
    return layouts


def _check_count(what: str, value: Any) -> None:
    """A ``UserError`` unless ``value`` is a positive int (a bool is none)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise UserError(f"{what} must be a positive integer, got {value!r}")


def evaluate(
    agent: Any,
    n_episodes: int = 1000,
    seed: int = EVAL_SEED_START,
    env_kwargs: dict[str, Any] | None = None,
    deterministic: bool = True,
    batch_size: int = 1000,
    on_episodes: Callable[[int], None] | None = None,
) -> EvaluationResult:
    """Play ``n_episodes`` held-out episodes with ``agent`` and summarise them.

    ``agent`` is anything with ``predict(observation, state, episode_start, deterministic)``: an SB3
    model (recurrent ones carry their state), a ``Controller`` (``agent.Agent``, ``deploy.OnnxAgent``:
    ``act(observation, reward)`` on the plain env), a ``Planner`` (bound to each batch's env: a ``FrontierPlanner``
    built without a config plays by its rules, one built for others is refused). ``env_kwargs`` are ``HarvestConfig``
    fields (a ``layout`` in them plays that one map every episode). ``on_episodes(n)`` is called as
    ``n`` more episodes finish (for progress bars). ``batch_size``: how many episodes play at once, at most.
    """
    _check_count("the number of evaluation episodes", n_episodes)
    _check_count("the evaluation batch_size (episodes played at once)", batch_size)
    env_kwargs = dict(env_kwargs or {})
    config = HarvestConfig.from_kwargs(**env_kwargs)
    wrapping = observation_wrapping(agent, config)
    layouts = episode_layouts(n_episodes, seed, **env_kwargs)

    returns = np.zeros(n_episodes)
    successes = np.zeros(n_episodes, dtype=bool)
    steps = np.zeros(n_episodes, dtype=np.int64)
    collisions = np.zeros(n_episodes, dtype=np.int64)
    delivered = np.zeros(n_episodes, dtype=np.int64)
    collected = np.zeros(n_episodes, dtype=np.int64)
    for first in range(0, n_episodes, batch_size):
        n = min(batch_size, n_episodes - first)
        venv = make_vec_env(n, seed=seed + first, env_kwargs=env_kwargs, **wrapping)
        if config.layout is None:
            venv.set_options([{"layout": layout} for layout in layouts[first : first + n]])
        if isinstance(agent, Planner):
            agent.bind(venv.unwrapped)
        episode = slice(first, first + n)
        _play_batch(agent, venv, deterministic, returns[episode], successes[episode], steps[episode],
                    collisions[episode], delivered[episode], collected[episode], on_episodes)  # fmt: skip
        venv.close()
    return EvaluationResult.from_episodes(returns, successes, steps, collisions, delivered, collected)


def _play_batch(
    agent: Any,
    venv: Any,
    deterministic: bool,
    returns: np.ndarray,
    successes: np.ndarray,
    steps: np.ndarray,
    collisions: np.ndarray,
    delivered: np.ndarray,
    collected: np.ndarray,
    on_episodes: Callable[[int], None] | None,
) -> None:
    """Step every env of ``venv`` until each has finished its first episode, filling the per-episode arrays."""
    n = venv.num_envs
    observation = venv.reset()
    state = None
    episode_start = np.ones(n, dtype=bool)
    running = np.ones(n, dtype=bool)
    reward = np.zeros(n, dtype=np.float32)
    if isinstance(agent, Controller):
        agent.reset()
    while running.any():
        if isinstance(agent, Planner):
            actions, state = agent.predict(observation, state, episode_start, deterministic, active=running)
        elif isinstance(agent, Controller):  # greedy always: a controller is what goes on the robot
            actions = agent.act(observation, reward)
        else:
            actions, state = agent.predict(observation, state=state, episode_start=episode_start,
                                           deterministic=deterministic)  # fmt: skip
        observation, reward, done, infos = venv.step(actions)
        if isinstance(agent, Controller) and done.any():
            agent.reset(np.flatnonzero(done))
        returns[running] += reward[running]
        finished = np.flatnonzero(done & running)
        for i in finished.tolist():
            info = infos[i]
            successes[i] = info["is_success"]
            steps[i] = info["steps"]
            collisions[i] = info["collisions"]
            delivered[i] = info["fruits_collected"] if info["is_success"] else 0
            collected[i] = info["fruits_collected"]
        running[finished] = False
        episode_start = done
        if on_episodes is not None and len(finished):
            on_episodes(len(finished))
