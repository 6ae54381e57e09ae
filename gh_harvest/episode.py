"""One greedy episode on a given layout, played step by step with the agent's env wrapped as in training."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from gh_harvest.env import HarvestEnv
from gh_harvest.layout import Layout
from gh_harvest.planners import Planner
from gh_harvest.wrappers import PreviousActionReward


class GreedyEpisode:
    """Iterating plays the episode: each item is ``(action, state)``, the agent's greedy choice and its new state.

    While a loop body runs, ``harvest`` shows the world the action was chosen in (before the env takes it);
    after the loop, the final world, and ``info`` is the last step's info. Frame stacking follows SB3's
    ``VecFrameStack`` (zeros before the first observation), so a frame-stacked DQN sees what it saw in
    training; ``previous_action_reward`` wraps the env as ``make_vec_env`` does.

    :param agent: anything with SB3's recurrent ``predict`` (a model or a planner).
    :param layout: the greenhouse to play, as a reset option; None plays the env's own (``reset(seed=seed)``).
        ``gh_harvest.evaluation.episode_layouts`` gives the one that replays an evaluated episode exactly.
    :param env_kwargs: ``HarvestConfig`` fields of the env.
    :param seed: seed of the env's reset: the randomness of the episode (fruit ripening, regrowth), so that the
        same call plays the same episode.
    """

    def __init__(
        self,
        agent: Any,
        layout: Layout | None,
        env_kwargs: dict[str, Any] | None = None,
        frame_stack: int = 1,
        previous_action_reward: bool = False,
        seed: int = 0,
    ):
        self.agent = agent
        self.seed = seed
        self.layout = layout
        self.frame_stack = frame_stack
        self.harvest = HarvestEnv(**(env_kwargs or {}))
        self.env = PreviousActionReward(self.harvest) if previous_action_reward else self.harvest
        self.info: dict[str, Any] = {}

    def __iter__(self) -> Iterator[tuple[int, Any]]:
        options = None if self.layout is None else {"layout": self.layout}
        obs, self.info = self.env.reset(seed=self.seed, options=options)
        if isinstance(self.agent, Planner):
            self.agent.bind(self.harvest)
        stacked = np.concatenate([np.zeros_like(obs)] * (self.frame_stack - 1) + [obs], axis=-1)
        state, start, done = None, np.ones(1, dtype=bool), False
        while not done:
            action, state = self.agent.predict(stacked[None], state=state, episode_start=start, deterministic=True)
            yield int(action[0]), state
            obs, _, terminated, truncated, self.info = self.env.step(int(action[0]))
            stacked = np.concatenate([stacked[..., obs.shape[-1] :], obs], axis=-1)
            start, done = np.zeros(1, dtype=bool), terminated or truncated
