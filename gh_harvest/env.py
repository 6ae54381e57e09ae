"""``GreenhouseHarvest-v0``: the paper's partially observable greenhouse as a gymnasium environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gh_harvest.config import HarvestConfig
from gh_harvest.layout import Layout, random_layout
from gh_harvest.render import render_ansi, render_rgb
from gh_harvest.world import ACTION_NAMES, World


def observation_space(config: HarvestConfig) -> spaces.Box:
    """The colour window the robot sees: (2r+1, 2r+1, 3) uint8 pixels."""
    side = 2 * config.view_radius + 1
    return spaces.Box(0, 255, (side, side, 3), np.uint8)


class HarvestEnv(gym.Env):
    """A robot collects fruit on a greenhouse grid it sees only around itself, and brings it home.

    Every keyword argument is a field of ``HarvestConfig`` (defaults: the paper's Table I).
    ``reset(options={"layout": text_or_layout})`` plays exactly that map, of any size.
    ``info`` holds ``fruits_collected``, ``fruits_total``, ``load``, ``collisions``, ``steps``
    and ``is_success`` (True on the final step of a completed harvest).
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        self.config = HarvestConfig.from_kwargs(**kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = observation_space(self.config)
        self.action_space = spaces.Discrete(len(ACTION_NAMES))
        self._fixed_layout = Layout.from_string(self.config.layout) if self.config.layout else None
        self.world = World(self.config, 1)

    @property
    def layout(self) -> Layout:
        """The current greenhouse (fruit already collected is gone)."""
        return self.world.layout(0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        layout = (options or {}).get("layout", self._fixed_layout)
        if layout is None:
            layout = random_layout(self.config, self.np_random)
        elif isinstance(layout, str):
            layout = Layout.from_string(layout)
        elif not isinstance(layout, Layout):
            raise TypeError(f"options['layout'] must be a map text or a Layout, got {type(layout).__name__}")
        if layout.shape != (self.world.height, self.world.width):
            self.world = World(self.config, 1, *layout.shape)
        self.world.load_layout(0, layout)
        return self.world.observe()[0], self.world.info(0, success=False)

    def step(self, action):
        reward, terminated, truncated, _, _ = self.world.step(np.array([action], dtype=np.int64))
        info = self.world.info(0, success=bool(terminated[0]))
        return self.world.observe()[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self):
        if self.render_mode == "rgb_array":
            return render_rgb(self.world, 0)
        if self.render_mode == "ansi":
            return render_ansi(self.world, 0)
        return None
