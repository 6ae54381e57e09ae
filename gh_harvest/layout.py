"""A greenhouse map: where the obstacles, the fruit plants and the base are.

Layouts are data. ``Layout.from_string`` reads the text map users draw their greenhouse with,
``to_string`` writes it back, and ``random_layout`` draws the paper's random greenhouses.

Text map characters, one row per line::

    B  the base (the robot starts and delivers here)
    F  a plant with fruit
    .  a plant without fruit
    #  an obstacle
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gh_harvest.config import HarvestConfig

BASE, FRUIT, PLANT, OBSTACLE = "B", "F", ".", "#"
MAP_CHARS = (BASE, FRUIT, PLANT, OBSTACLE)


class LayoutError(ValueError):
    """A map text that cannot be played (no base, an unknown character, ragged rows)."""


@dataclass(frozen=True)
class Layout:
    """One greenhouse: ``obstacles`` and ``fruit`` are (height, width) arrays, ``base`` is (row, col).

    ``fruit[r, c]`` is the number of fruits on the plant at (r, c); 0 is a plant without fruit.
    """

    obstacles: np.ndarray
    fruit: np.ndarray
    base: tuple[int, int]

    def __post_init__(self) -> None:
        obstacles = np.asarray(self.obstacles, dtype=bool)
        fruit = np.asarray(self.fruit, dtype=np.int16)
        if obstacles.ndim != 2 or obstacles.shape != fruit.shape:
            raise LayoutError(f"obstacles {obstacles.shape} and fruit {fruit.shape} must be 2-D arrays of one shape")
        row, col = (int(v) for v in self.base)
        if not (0 <= row < obstacles.shape[0] and 0 <= col < obstacles.shape[1]):
            raise LayoutError(f"base {self.base} lies outside the {obstacles.shape[0]}x{obstacles.shape[1]} field")
        if obstacles[row, col] or fruit[row, col]:
            raise LayoutError(f"the base cell {self.base} must be free of obstacles and fruit")
        if (obstacles & (fruit > 0)).any():
            raise LayoutError("a cell cannot hold both an obstacle and fruit")
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "fruit", fruit)
        object.__setattr__(self, "base", (row, col))

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of the field."""
        return self.obstacles.shape

    @property
    def n_fruits(self) -> int:
        """Fruits on the field."""
        return int(self.fruit.sum())

    def to_string(self) -> str:
        """The text map (see the module docstring), one row per line."""
        grid = np.where(self.obstacles, OBSTACLE, np.where(self.fruit > 0, FRUIT, PLANT))
        grid[self.base] = BASE
        return "\n".join("".join(row) for row in grid)

    @classmethod
    def from_string(cls, text: str) -> Layout:
        """Parse a text map; surrounding blank lines and indentation are ignored."""
        rows = [line.strip() for line in text.strip().splitlines()]
        if not rows or not rows[0]:
            raise LayoutError("the map is empty: draw one row per line with B, F, '.' and '#'")
        if len({len(row) for row in rows}) != 1:
            lengths = ", ".join(str(len(row)) for row in rows)
            raise LayoutError(f"the map's rows have different lengths ({lengths}); every row must be as long")
        grid = np.array([list(row) for row in rows])
        unknown = sorted(set(np.unique(grid)) - set(MAP_CHARS))
        if unknown:
            raise LayoutError(
                f"the map has unknown character(s) {', '.join(map(repr, unknown))}; "
                "use B (base), F (fruit plant), '.' (plant without fruit) and '#' (obstacle)"
            )
        bases = np.argwhere(grid == BASE)
        if len(bases) != 1:
            raise LayoutError(f"the map must have exactly one base 'B', it has {len(bases)}")
        return cls(obstacles=grid == OBSTACLE, fruit=(grid == FRUIT).astype(np.int16), base=tuple(bases[0]))

    @classmethod
    def from_file(cls, path: str | Path) -> Layout:
        """Read a text map from a file."""
        try:
            text = Path(path).read_text()
        except OSError as error:
            raise LayoutError(f"cannot read the map file {path}: {error.strerror}") from None
        return cls.from_string(text)

    def reachable(self) -> np.ndarray:
        """Boolean (height, width) mask of the cells the robot can reach from the base."""
        return reachable_from(~self.obstacles, self.base)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Layout)
            and self.base == other.base
            and np.array_equal(self.obstacles, other.obstacles)
            and np.array_equal(self.fruit, other.fruit)
        )


def reachable_from(passable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Cells connected to ``start`` through passable cells by up/down/left/right moves (a BFS)."""
    height, width = passable.shape
    open_cells = passable.ravel().tolist()
    seen = [False] * (height * width)
    first = start[0] * width + start[1]
    seen[first] = True
    queue = deque([first])
    while queue:
        cell = queue.popleft()
        row, col = divmod(cell, width)
        for neighbour, inside in (
            (cell - width, row > 0),
            (cell + width, row < height - 1),
            (cell - 1, col > 0),
            (cell + 1, col < width - 1),
        ):
            if inside and open_cells[neighbour] and not seen[neighbour]:
                seen[neighbour] = True
                queue.append(neighbour)
    return np.array(seen).reshape(height, width)


def random_layout(config: HarvestConfig, rng: np.random.Generator) -> Layout:
    """Draw a random greenhouse as in the paper's Section IV, resampling until it is solvable.

    Fruit and obstacle counts are uniform integers in Table I's ranges, placed with the base on
    distinct cells. A layout is solvable when at least ``capacity`` fruits can be reached from the
    base (moves are reversible, so the way back exists too). Every draw comes from ``rng``, so the
    same generator state gives the same layout.
    """
    height, width = config.height, config.width
    while True:
        n_fruits = int(rng.integers(config.min_fruits, config.max_fruits + 1))
        n_obstacles = int(rng.integers(config.min_obstacles, config.max_obstacles + 1))
        cells = rng.choice(height * width, size=1 + n_fruits + n_obstacles, replace=False)
        obstacles = np.zeros(height * width, dtype=bool)
        obstacles[cells[1 + n_fruits :]] = True
        fruit = np.zeros(height * width, dtype=np.int16)
        fruit[cells[1 : 1 + n_fruits]] = 1
        obstacles, fruit = obstacles.reshape(height, width), fruit.reshape(height, width)
        base = divmod(int(cells[0]), width)
        if fruit[reachable_from(~obstacles, base)].sum() >= config.capacity:
            return Layout(obstacles=obstacles, fruit=fruit, base=base)
