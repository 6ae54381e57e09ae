"""An episode as an animated GIF: the whole field each step, the robot's observed window outlined (Fig. 2)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gh_harvest.env import HarvestEnv
from gh_harvest.layout import Layout
from gh_harvest.planners import Planner
from gh_harvest.render import render_rgb
from gh_harvest.wrappers import PreviousActionReward


def play_frames(
    agent: Any,
    layout: Layout,
    env_kwargs: dict[str, Any] | None = None,
    frame_stack: int = 1,
    previous_action_reward: bool = False,
) -> tuple[list[np.ndarray], dict]:
    """Play one greedy episode on ``layout``; the frames (first to last state) and the final ``info``.

    Frame stacking follows SB3's ``VecFrameStack`` (zeros before the first observation), so a
    frame-stacked DQN sees what it saw in training; ``previous_action_reward`` wraps the env as
    ``make_vec_env`` does.
    """
    harvest = HarvestEnv(**(env_kwargs or {}))
    env = PreviousActionReward(harvest) if previous_action_reward else harvest
    obs, info = env.reset(options={"layout": layout})
    if isinstance(agent, Planner):
        agent.bind(harvest)
    stacked = np.concatenate([np.zeros_like(obs)] * (frame_stack - 1) + [obs], axis=-1)
    frames, state, start = [render_rgb(harvest.world, 0)], None, np.ones(1, dtype=bool)
    done = False
    while not done:
        action, state = agent.predict(stacked[None], state=state, episode_start=start, deterministic=True)
        obs, _, terminated, truncated, info = env.step(int(action[0]))
        stacked = np.concatenate([stacked[..., obs.shape[-1] :], obs], axis=-1)
        frames.append(render_rgb(harvest.world, 0))
        start, done = np.zeros(1, dtype=bool), terminated or truncated
    return frames, info


def write_gif(frames: list[np.ndarray], path: str | Path, fps: int = 4) -> None:
    """Write the frames as a looping animated GIF (the last frame held a little longer)."""
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames]
    durations = [1000 // fps] * (len(images) - 1) + [2000]
    images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0, optimize=True)
