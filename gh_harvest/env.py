"""``GreenhouseHarvest-v0``: the paper's partially observable greenhouse as a gymnasium environment; its variants.

``VARIANTS`` holds the paper's future work (Section IV) as registered variants, each the same environment under
its keyword arguments (``gym.spec(env_id).kwargs``, which ``HarvestVecEnv`` takes too):

- ``Static``: one fixed greenhouse; unpicked fruit stays for the next episode and a picked plant bears again 100
  steps later; a seeded reset starts it mid-season (about half the plants regrowing);
- ``Ripening``: fruit ripens in 4 stages, one per step with chance 0.1, and only ripe fruit can be picked; the
  observation shades fruit from pale (unripe) to green (ripe);
- ``MultiFruit``: three fruits per plant, room for four, and a pick action: the robot decides how many to take;
- ``Rows``: a commercial pipe-rail greenhouse, 10 aisles between long plant rows off a headland path.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.error import ResetNeeded

from gh_harvest.actions import action_names, as_action
from gh_harvest.config import ConfigError, HarvestConfig
from gh_harvest.layout import Layout
from gh_harvest.render import render_ansi, render_rgb
from gh_harvest.world import World

VARIANTS: dict[str, dict[str, Any]] = {
    "GreenhouseHarvest-Static-v0": {
        # Staggered: held-out episodes differ in which plants bear.
        "layout": "greenhouse-10x10",
        "persistent": True,
        "regrow_steps": 100,
        "staggered": True,
    },
    "GreenhouseHarvest-Ripening-v0": {"ripeness_levels": 4, "ripen_prob": 0.1},
    "GreenhouseHarvest-MultiFruit-v0": {"fruits_per_plant": 3, "capacity": 4, "pick_action": True},
    "GreenhouseHarvest-Rows-v0": {
        "layout_kind": "rows",
        "height": 20,
        "width": 40,
        "min_fruits": 10,
        "max_fruits": 40,
        "min_obstacles": 0,
        "max_obstacles": 10,
        "max_steps": 800,
    },
}


def observation_space(config: HarvestConfig) -> spaces.Box:
    """The colour window the robot sees: (2r+1, 2r+1, 3) uint8 pixels."""
    side = 2 * config.view_radius + 1
    return spaces.Box(0, 255, (side, side, 3), np.uint8)


RESET_OPTIONS = ("layout",)


def reset_options(options: Any) -> dict[str, Any]:
    """``reset``'s ``options``, checked: None or a dict of ``RESET_OPTIONS`` (a typo of one would be ignored, and
    a random greenhouse played instead of the one asked for)."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options must be a dict such as {{'layout': map_text}}, or None, got {type(options).__name__}")
    unknown = sorted(map(str, set(options) - set(RESET_OPTIONS)))
    if unknown:
        raise ValueError(f"unknown reset option(s) {', '.join(unknown)}; the options are: {', '.join(RESET_OPTIONS)}")
    return options


class HarvestEnv(gym.Env):
    """A robot collects fruit on a greenhouse grid it sees only around itself, and brings it home.

    Every keyword argument is a field of ``HarvestConfig`` (defaults: the paper's Table I).
    ``reset(options={"layout": text_or_layout})`` plays exactly that map, of any size, once it passes
    the checks of the ``layout`` setting (``HarvestConfig.check_layout``).
    ``info`` holds ``fruits_collected``, ``fruits_total``, ``load``, ``collisions``, ``steps``
    and ``is_success`` (True on the final step of a completed harvest).

    With ``persistent=True`` a reset without a seed or a layout option goes on in the greenhouse as
    the last episode left it; a seeded reset starts it afresh.

    The env ends its episodes itself after ``max_steps``, so the spec ``gym.make`` gives it says so in
    ``max_episode_steps``; ``gym.make(..., max_episode_steps=N)`` (gymnasium's ``TimeLimit``) may end them
    sooner, and a longer N, which would never be reached, is refused (pass ``max_steps=N``).
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}
    _spec: EnvSpec | None = None

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        self.config = HarvestConfig.from_kwargs(**kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = observation_space(self.config)
        self._action_names = action_names(self.config)
        self.action_space = spaces.Discrete(len(self._action_names))
        self._fixed_layout = Layout.from_string(self.config.layout) if self.config.layout else None
        self.world = World(self.config, 1)
        self._has_reset = False  # OrderEnforcing's check, for use without gym.make
        self._ended = False  # terminated or truncated: step() needs a reset()

    @property
    def spec(self) -> EnvSpec | None:
        """The spec ``gym.make`` made this env from (None without it), ``max_episode_steps`` at ``max_steps``."""
        return self._spec

    @spec.setter
    def spec(self, spec: EnvSpec | None) -> None:
        # make's frame is the only sight of the TimeLimit it adds next.
        make = sys._getframe(1)
        if make.f_globals.get("__name__") == "gymnasium.envs.registration" and make.f_code.co_name == "make":
            made_from = make.f_locals.get("env_spec")
            limit = make.f_locals.get("max_episode_steps") or getattr(made_from, "max_episode_steps", None)
            if isinstance(limit, int) and limit > self.config.max_steps:
                raise ConfigError(
                    f"max_episode_steps={limit} (gymnasium's TimeLimit) is never reached: the greenhouse ends its "
                    f"episodes after max_steps={self.config.max_steps}; pass max_steps={limit} instead"
                )
        self._spec = None if spec is None else dataclasses.replace(spec, max_episode_steps=self.config.max_steps)

    @property
    def layout(self) -> Layout:
        """The current greenhouse (fruit already collected is gone)."""
        return self.world.layout(0)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode (``options={"layout": ...}`` plays a given greenhouse); the observation and info."""
        option = reset_options(options).get("layout")
        layout = self._fixed_layout if option is None else self.config.option_layout(option)
        super().reset(seed=seed)
        fresh = seed is not None or option is not None
        shape = (self.config.height, self.config.width) if layout is None else layout.shape
        if not self.world.continues(0, fresh) and shape != (self.world.height, self.world.width):
            self.world = World(self.config, 1, *shape)
        self.world.new_episode(0, self.np_random, layout, fresh)
        self._has_reset, self._ended = True, False
        return self.world.observe()[0], self.world.info(0, success=False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One move (or pick) of the robot, by the rules of ``World.step``."""
        if not self._has_reset:
            raise ResetNeeded("call reset() before step(): the greenhouse has no episode yet")
        if self._ended:  # the robot would go on harvesting (and earning) in an episode that is over
            raise ResetNeeded("the episode has ended (terminated or truncated): call reset() before step()")
        actions = as_action(action, self._action_names)
        reward, terminated, truncated, _, _ = self.world.step(actions)
        self._ended = bool(terminated[0] or truncated[0])
        info = self.world.info(0, success=bool(terminated[0]))
        return self.world.observe()[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self) -> np.ndarray | str | None:
        """The whole field (``rgb_array``: Fig. 2's picture; ``ansi``: a text map), not the robot's view."""
        if not self._has_reset:
            raise ResetNeeded("call reset() before render(): the greenhouse has no episode yet")
        if self.render_mode == "rgb_array":
            return render_rgb(self.world, 0)
        if self.render_mode == "ansi":
            return render_ansi(self.world, 0)
        return None
