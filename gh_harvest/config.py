"""The greenhouse's parameters: one validated object, defaults from the paper's Table I."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


class ConfigError(ValueError):
    """A configuration value is out of range or unknown; the message names the field and what is allowed."""


@dataclass(frozen=True)
class HarvestConfig:
    """Every setting of the greenhouse; each field is a keyword argument of ``gymnasium.make``.

    The defaults are Table I of the paper: a 10x10 field, 2-10 fruit plants, 5-20 obstacles,
    a carrying capacity of 2, at most 200 steps, and the rewards r_g, r_f, r_o, r_m.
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
    # Fixed greenhouse map (text, see ``Layout.from_string``) played every episode instead of a random one.
    layout: str | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in ("height", "width", "min_fruits", "max_fruits", "min_obstacles", "max_obstacles"):
            _check_int(name, getattr(self, name), low=0)
        _check_int("height", self.height, low=2, high=256)
        _check_int("width", self.width, low=2, high=256)
        _check_int("capacity", self.capacity, low=1, high=100)
        _check_int("max_steps", self.max_steps, low=1)
        _check_int("view_radius", self.view_radius, low=1, high=10)
        cells = self.height * self.width
        _check_int("min_fruits", self.min_fruits, low=self.capacity, high=cells - 1, why="at least capacity")
        _check_int("max_fruits", self.max_fruits, low=self.min_fruits, high=cells - 1, why="at least min_fruits")
        _check_int("max_obstacles", self.max_obstacles, low=self.min_obstacles, why="at least min_obstacles")
        if 1 + self.max_fruits + self.max_obstacles > cells:
            raise ConfigError(
                f"max_fruits + max_obstacles + 1 (the base) = {1 + self.max_fruits + self.max_obstacles} "
                f"does not fit on a {self.height}x{self.width} field of {cells} cells; lower them or enlarge the field"
            )
        for name in ("reward_goal", "reward_fruit", "reward_collision", "reward_move"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
                raise ConfigError(f"{name} must be a number, got {value!r}")
        if self.layout is not None and not isinstance(self.layout, str):
            raise ConfigError(f"layout must be a map text or None, got {type(self.layout).__name__}")

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> HarvestConfig:
        """Build a config from keyword arguments, naming the valid keys if one is unknown."""
        valid = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - valid)
        if unknown:
            raise ConfigError(f"unknown setting(s) {', '.join(unknown)}; valid settings: {', '.join(sorted(valid))}")
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain values (for YAML run records)."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> HarvestConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _check_int(name: str, value: Any, low: int, high: int | None = None, why: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        allowed = f">= {low}" if high is None else f"between {low} and {high}"
        raise ConfigError(f"{name} must be {allowed}{f' ({why})' if why else ''}, got {value}")
