"""An episode as an animated GIF: the whole field each step, the robot's observed window outlined (Fig. 2)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gh_harvest.episode import GreedyEpisode
from gh_harvest.layout import Layout
from gh_harvest.render import render_rgb


def play_frames(
    agent: Any,
    layout: Layout | None,
    env_kwargs: dict[str, Any] | None = None,
    frame_stack: int = 1,
    previous_action_reward: bool = False,
    seed: int = 0,
) -> tuple[list[np.ndarray], dict]:
    """Play one greedy episode on ``layout`` (see ``GreedyEpisode``): its frames, first to last state, and last info."""
    episode = GreedyEpisode(agent, layout, env_kwargs, frame_stack, previous_action_reward, seed)
    frames = [render_rgb(episode.harvest.world, 0) for _ in episode]
    frames.append(render_rgb(episode.harvest.world, 0))
    return frames, episode.info


def write_gif(frames: list[np.ndarray], path: str | Path, fps: int = 4) -> None:
    """Write the frames as a looping animated GIF (the last frame held a little longer)."""
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames]
    durations = [1000 // fps] * (len(images) - 1) + [2000]
    images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0, optimize=True)
