"""The greenhouse's parameters: one validated object, defaults from the paper's Table I."""

from __future__ import annotations

import dataclasses
import numbers
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gh_harvest.layout import MAX_SIDE, NAMED_LAYOUTS, Layout, LayoutError, as_layout, read_map_file, rows_free_cells
from gh_harvest.plain_types import is_finite_number

LAYOUT_KINDS = ("random", "rows")
# The longest episode: a bound a run's step budget and an evaluation's time can be counted against (a robot that
# never finishes would otherwise be stepped for hours without a word).
MAX_STEPS = 1_000_000
MAX_REGROW_STEPS = 2**31 - 2  # the world counts regrowth down in int32, from regrow_steps + 1

# Other APIs' keywords users reach for, pointed to ours.
SETTING_HINTS = {
    "max_episode_steps": "to limit the episode length use max_steps (max_episode_steps is gymnasium.make's "
    "TimeLimit wrapper, not a setting of the greenhouse)",
}

# The rewards of a step's events (Table I): a move, a collision, a fruit collected, the delivery at the base.
REWARD_FIELDS = ("reward_move", "reward_collision", "reward_fruit", "reward_goal")
# Learner-only shaping (a run's training_rewards): a step onto a cell not stood on before in the episode, while the
# robot still has room for fruit. The greenhouse pays nothing for it.
SHAPING_REWARDS = ("reward_new_cell",)


class ConfigError(ValueError):
    """A configuration value is out of range or unknown; the message names the field and what is allowed."""


@dataclass(frozen=True)
class HarvestConfig:
    """Every setting of the greenhouse; each field is a keyword argument of ``gymnasium.make``.

    The defaults are Table I of the paper: a 10x10 field, 2-10 fruit plants, 5-20 obstacles,
    a carrying capacity of 2, at most 200 steps, and the rewards r_g, r_f, r_o, r_m. The fields
    after ``layout`` are the paper's future work (Section IV); their defaults switch each one off,
    so the defaults play exactly the paper's greenhouse.

    :param layout: a fixed greenhouse played every episode instead of a random one: a map text (see
        ``Layout.from_string``), the name of one of ``NAMED_LAYOUTS`` or the path of a map file (a str or a Path);
        stored as the map text it names, so a run's recorded config replays the same greenhouse.
    :param layout_kind: how random greenhouses are drawn: ``"random"`` scatters fruit and obstacles (the paper),
        ``"rows"`` lays out a commercial pipe-rail greenhouse (plant rows, aisles, a headland path; ``rows_layout``).
    :param persistent: the greenhouse carries over between episodes: a reset without a seed (and without a layout
        option) keeps the field as the last episode left it; only the robot goes back to the base.
    :param regrow_steps: steps after its last fruit is picked until a plant bears ``fruits_per_plant`` fruits
        again (0: never).
    :param staggered: a fresh greenhouse starts mid-season, as one harvested for a while: each fruit plant bears
        with chance 1/2, else it is regrowing with 1..regrow_steps steps to go (uniformly).
    :param fruits_per_plant: fruits on a fruit plant (the paper's k: 1).
    :param pick_action: an explicit pick action (action 4) collects one fruit from the plant the robot stands on;
        entering a plant then collects nothing, so the robot decides how many fruits to take.
    :param ripeness_levels: ripeness stages of a fruit; only the last (ripe) can be picked (1: all fruit is ripe).
    :param ripen_prob: the chance per step that an unripe fruit advances one ripeness stage.
    """

    height: int = 10
    width: int = 10
    min_fruits: int = 2
    max_fruits: int = 10
    min_obstacles: int = 5
    max_obstacles: int = 20
    capacity: int = 2
    max_steps: int = 200
    view_radius: int = 1
    reward_goal: float = 1000.0
    reward_fruit: float = 250.0
    reward_collision: float = -300.0
    reward_move: float = -10.0
    layout: str | None = field(default=None, repr=False)
    layout_kind: str = "random"
    persistent: bool = False
    regrow_steps: int = 0
    staggered: bool = False
    fruits_per_plant: int = 1
    pick_action: bool = False
    ripeness_levels: int = 1
    ripen_prob: float = 0.1

    def __post_init__(self) -> None:
        self._plain_numbers()
        for name in ("height", "width", "min_fruits", "max_fruits", "min_obstacles", "max_obstacles"):
            _check_int(name, getattr(self, name), low=0)
        _check_int("height", self.height, low=2, high=MAX_SIDE)
        _check_int("width", self.width, low=2, high=MAX_SIDE)
        _check_int("capacity", self.capacity, low=1, high=100)
        _check_int("max_steps", self.max_steps, low=1, high=MAX_STEPS)
        _check_int("view_radius", self.view_radius, low=1, high=10)
        _check_int("fruits_per_plant", self.fruits_per_plant, low=1, high=9)
        cells = self.height * self.width
        k = self.fruits_per_plant
        fewest, why = (self.capacity, "at least capacity") if k == 1 else (-(-self.capacity // k), "capacity / k")
        _check_int("min_fruits", self.min_fruits, low=fewest, high=cells - 1, why=why)
        _check_int("max_fruits", self.max_fruits, low=self.min_fruits, high=cells - 1, why="at least min_fruits")
        _check_int("max_obstacles", self.max_obstacles, low=self.min_obstacles, why="at least min_obstacles")
        if self.layout_kind not in LAYOUT_KINDS:
            raise ConfigError(f"layout_kind must be one of {', '.join(LAYOUT_KINDS)}, got {self.layout_kind!r}")
        if self.layout_kind == "rows":
            free = rows_free_cells(self.height, self.width)
            if self.max_fruits + self.max_obstacles > free:
                raise ConfigError(
                    f"max_fruits + max_obstacles = {self.max_fruits + self.max_obstacles} does not fit in the {free} "
                    f"aisle cells of a {self.height}x{self.width} rows greenhouse; lower them or enlarge the field"
                )
        elif 1 + self.max_fruits + self.max_obstacles > cells:
            raise ConfigError(
                f"max_fruits + max_obstacles + 1 (the base) = {1 + self.max_fruits + self.max_obstacles} "
                f"does not fit on a {self.height}x{self.width} field of {cells} cells; lower them or enlarge the field"
            )
        for name in REWARD_FIELDS:
            value = getattr(self, name)
            if not is_finite_number(value):
                raise ConfigError(f"{name} must be a number, not infinite or NaN, got {value!r}")  # inf: NaN returns
        for name in ("persistent", "staggered", "pick_action"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")
        _check_int("regrow_steps", self.regrow_steps, low=0, high=MAX_REGROW_STEPS)
        if self.persistent and self.regrow_steps == 0:
            raise ConfigError(
                "a persistent greenhouse with regrow_steps=0 runs out of fruit for good; set regrow_steps >= 1"
            )
        if self.staggered and self.regrow_steps == 0:
            raise ConfigError("a staggered greenhouse needs plants that regrow; set regrow_steps >= 1")
        _check_int("ripeness_levels", self.ripeness_levels, low=1, high=16)
        prob = self.ripen_prob
        if isinstance(prob, bool) or not isinstance(prob, (int, float)) or not 0.0 <= prob <= 1.0:
            raise ConfigError(f"ripen_prob must be a probability between 0 and 1, got {prob!r}")
        if self.layout is not None:
            object.__setattr__(self, "layout", self._check_layout(self.layout))

    def _plain_numbers(self) -> None:
        """Store numpy numbers (``np.int64(6)``, ``np.float32(5.0)``, ``np.True_``) as Python ones, before the checks.

        So a config built from numpy values (a sweep's grid, a tuner's sample) is accepted and stays
        YAML/JSON-serialisable. Only whole numbers become ints; a bool stays a bool (refused by the number checks).
        """
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == "bool" and isinstance(value, np.bool_):
                object.__setattr__(self, f.name, bool(value))
                continue
            if type(value) in (int, float, bool) or not isinstance(value, numbers.Real):
                continue  # plain, or no number: checked below
            if f.type == "int" and isinstance(value, numbers.Integral):
                object.__setattr__(self, f.name, int(value))
            elif f.type == "float":
                object.__setattr__(self, f.name, int(value) if isinstance(value, numbers.Integral) else float(value))

    def _check_layout(self, spec: Any) -> str:
        """The map text ``spec`` names, checked to be playable under this config."""
        if isinstance(spec, os.PathLike):
            spec = os.fspath(spec)
        if not isinstance(spec, str):
            raise ConfigError(f"layout must be a map text, a layout name or a map file, got {type(spec).__name__}")
        try:
            if spec in NAMED_LAYOUTS:
                text = NAMED_LAYOUTS[spec]
            elif "\n" in spec.strip() or not _is_file(spec):
                text = spec
            else:
                text = read_map_file(spec)
            layout = Layout.from_string(text)
        except LayoutError as error:
            if spec not in NAMED_LAYOUTS and "\n" not in spec.strip() and not _is_file(spec):
                raise ConfigError(
                    f"layout {spec!r} is neither a named layout ({', '.join(NAMED_LAYOUTS)}) nor an existing map "
                    f"file, and as a map text: {error}"
                ) from None
            raise ConfigError(f"layout: {error}") from None
        self.check_layout(layout)
        return text

    def check_layout(self, layout: Layout) -> None:
        """Raise ``ConfigError`` unless ``layout`` is playable under this config.

        The checks of the ``layout`` field, applied to reset-option layouts too: no plant bears more
        than ``fruits_per_plant``, unripe fruit needs ripening, and enough fruit is reachable to end
        an episode.
        """
        if layout.fruit.max(initial=0) > self.fruits_per_plant:
            raise ConfigError(
                f"the layout has a plant with {layout.fruit.max()} fruits, more than fruits_per_plant="
                f"{self.fruits_per_plant}; raise fruits_per_plant or draw fewer"
            )
        if layout.unripe.any() and self.ripeness_levels == 1:
            raise ConfigError("the layout has unripe fruit 'f' but ripeness_levels is 1; set ripeness_levels >= 2")
        needed, reachable = self.fruit_needed(), self.fruit_to_harvest(layout)
        if reachable < needed:
            ripening = " that can ripen" if self.ripeness_levels > 1 and self.ripen_prob == 0 else ""
            raise ConfigError(
                f"the layout has {reachable} fruit(s) reachable from the base{ripening}, fewer than {needed} "
                f"(capacity={self.capacity}, regrow_steps={self.regrow_steps}), so no episode can end; "
                "add fruit, lower capacity or let plants regrow"
            )

    def fruit_needed(self) -> int:
        """Fruits a greenhouse must offer for an episode to end: a plant that regrows can fill the robot alone,
        unless its new fruit never ripens (it regrows unripe; with ``ripen_prob`` 0 it stays so)."""
        regrown_ripens = self.ripeness_levels == 1 or self.ripen_prob > 0
        return 1 if self.regrow_steps and regrown_ripens else self.capacity

    def fruit_to_harvest(self, layout: Layout) -> int:
        """Fruits of ``layout`` the robot can reach and pick: unripe fruit counts only if it can ripen."""
        pickable = layout.reachable()
        if self.ripeness_levels > 1 and self.ripen_prob == 0:
            pickable &= layout.unripe == 0
        return int(layout.fruit[pickable].sum())

    def option_layout(self, option: Layout | str) -> Layout:
        """The ``Layout`` of a reset option (a layout or its map text), checked by ``check_layout``."""
        layout = as_layout(option)
        self.check_layout(layout)
        return layout

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> HarvestConfig:
        """Build a config from keyword arguments, naming the valid keys if one is unknown."""
        valid = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - valid)
        if unknown:
            hints = "".join(f"; {SETTING_HINTS[key]}" for key in unknown if key in SETTING_HINTS)
            raise ConfigError(
                f"unknown setting(s) {', '.join(unknown)}; valid settings: {', '.join(sorted(valid))}{hints}"
            )
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain values (for YAML run records)."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> HarvestConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _is_file(path: str) -> bool:
    try:
        return Path(path).is_file()
    except (OSError, ValueError):  # a name too long, or a NUL byte: not a file
        return False


def _check_int(name: str, value: Any, low: int, high: int | None = None, why: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        allowed = f">= {low}" if high is None else f"between {low} and {high}"
        raise ConfigError(f"{name} must be {allowed}{f' ({why})' if why else ''}, got {value}")
