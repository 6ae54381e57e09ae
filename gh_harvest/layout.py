"""A greenhouse map: where the obstacles, the fruit plants and the base are.

Layouts are data. ``Layout.from_string`` reads the text map users draw their greenhouse with,
``to_string`` writes it back; ``random_layouts`` draws the paper's random greenhouses from a config.

Text map characters, one row per line::

    B    the base (the robot starts and delivers here)
    F    a plant with (one) ripe fruit
    2-9  a plant with that many ripe fruits (``fruits_per_plant`` > 1)
    f    a plant with unripe fruit, one ripeness stage short of ripe (``ripeness_levels`` > 1)
    .    a plant without fruit
    #    an obstacle
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Map text characters (not world.py's cell codes).
BASE_CHAR, FRUIT_CHAR, PLANT_CHAR, OBSTACLE_CHAR, UNRIPE_CHAR = "B", "F", ".", "#", "f"
COUNTS = "23456789"
MAX_FRUITS_PER_PLANT = 9  # the largest count character
MAP_CHARS = (BASE_CHAR, FRUIT_CHAR, PLANT_CHAR, OBSTACLE_CHAR, UNRIPE_CHAR, *COUNTS)
# The longest side of a greenhouse, drawn or random: the planners keep a dict entry per cell, so a 3000x3000 map
# took minutes and gigabytes before its first step.
MAX_SIDE = 256

# Played by name: ``HarvestConfig(layout=NAME)``.
NAMED_LAYOUTS = {
    # Fixed benches and posts, for the Static variant.
    "greenhouse-10x10": """
        F...#....F
        .##.#.##..
        .F#...#F..
        ..#.F.#...
        B...##...F
        ..#....#..
        .F#.F..#F.
        ..##..##..
        .........F
        F..#..F...
    """,
}


class LayoutError(ValueError):
    """A map text that cannot be played (no base, an unknown character, ragged rows)."""


@dataclass(frozen=True)
class Layout:
    """One greenhouse: ``obstacles`` and ``fruit`` are (height, width) arrays, ``base`` is (row, col).

    ``fruit[r, c]`` is the number of fruits on the plant at (r, c); 0 is a plant without fruit.
    ``unripe[r, c]`` is how many ripeness stages the plant's fruit still lacks (0: ripe, or no fruit).
    """

    obstacles: np.ndarray
    fruit: np.ndarray
    base: tuple[int, int]
    unripe: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        obstacles = np.asarray(self.obstacles, dtype=bool)
        fruit = np.asarray(self.fruit, dtype=np.int16)
        if obstacles.ndim != 2 or obstacles.shape != fruit.shape:
            raise LayoutError(f"obstacles {obstacles.shape} and fruit {fruit.shape} must be 2-D arrays of one shape")
        _check_size(*obstacles.shape)
        if self.unripe is None:
            unripe = np.zeros(fruit.shape, np.uint8)
        else:
            unripe = np.asarray(self.unripe, dtype=np.uint8)
            if unripe.shape != fruit.shape or (unripe[fruit == 0] > 0).any():
                raise LayoutError(f"unripe {unripe.shape} must match fruit {fruit.shape}, 0 where there is no fruit")
        row, col = (int(v) for v in self.base)
        if not (0 <= row < obstacles.shape[0] and 0 <= col < obstacles.shape[1]):
            raise LayoutError(f"base {self.base} lies outside the {obstacles.shape[0]}x{obstacles.shape[1]} field")
        if obstacles[row, col] or fruit[row, col]:
            raise LayoutError(f"the base cell {self.base} must be free of obstacles and fruit")
        if (obstacles & (fruit > 0)).any():
            raise LayoutError("a cell cannot hold both an obstacle and fruit")
        if fruit.min(initial=0) < 0:
            raise LayoutError(f"fruit counts must be >= 0, the layout has {fruit.min()}")
        if fruit.max(initial=0) > MAX_FRUITS_PER_PLANT:
            raise LayoutError(f"a plant bears at most {MAX_FRUITS_PER_PLANT} fruits, the layout has {fruit.max()}")
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "fruit", fruit)
        object.__setattr__(self, "base", (row, col))
        object.__setattr__(self, "unripe", unripe)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of the field."""
        return self.obstacles.shape

    @property
    def n_fruits(self) -> int:
        """Fruits on the field."""
        return int(self.fruit.sum())

    def to_string(self) -> str:
        """The text map (see the module docstring), one row per line.

        Unripe fruit is written ``f`` whatever its stage and count, so only maps of ripe fruit
        (or unripe fruit one stage short, single fruits) read back exactly.
        """
        counts = np.array([PLANT_CHAR, FRUIT_CHAR, *COUNTS])[self.fruit]
        grid = np.where(self.obstacles, OBSTACLE_CHAR, np.where(self.unripe > 0, UNRIPE_CHAR, counts))
        grid[self.base] = BASE_CHAR
        return "\n".join("".join(row) for row in grid)

    @classmethod
    def from_string(cls, text: str) -> Layout:
        """Parse a text map; surrounding blank lines and indentation are ignored."""
        rows = [line.strip() for line in text.strip().splitlines()]
        if not rows or not rows[0]:
            raise LayoutError("the map is empty: draw one row per line with B, F, '.' and '#'")
        if len({len(row) for row in rows}) != 1:
            lengths = ", ".join(str(len(row)) for row in rows[:20]) + (", ..." if len(rows) > 20 else "")
            raise LayoutError(f"the map's rows have different lengths ({lengths}); every row must be as long")
        _check_size(len(rows), len(rows[0]))  # before the grid is built
        grid = np.array([list(row) for row in rows])
        unknown = sorted({str(char) for char in np.unique(grid)} - set(MAP_CHARS))
        if unknown:
            raise LayoutError(
                f"the map has unknown character(s) {', '.join(map(repr, unknown))}; "
                "use B (base), F (fruit plant), 2-9 (plant with that many fruits), f (unripe fruit), "
                "'.' (plant without fruit) and '#' (obstacle)"
            )
        bases = np.argwhere(grid == BASE_CHAR)
        if len(bases) != 1:
            raise LayoutError(f"the map must have exactly one base 'B', it has {len(bases)}")
        fruit = (grid == FRUIT_CHAR) | (grid == UNRIPE_CHAR)
        for count in COUNTS:
            fruit = np.where(grid == count, int(count), fruit)
        return cls(
            obstacles=grid == OBSTACLE_CHAR,
            fruit=fruit.astype(np.int16),
            base=tuple(bases[0]),
            unripe=(grid == UNRIPE_CHAR).astype(np.uint8),
        )

    @classmethod
    def from_file(cls, path: str | Path) -> Layout:
        """Read a text map from a file."""
        return cls.from_string(read_map_file(path))

    def reachable(self) -> np.ndarray:
        """Boolean (height, width) mask of the cells the robot can reach from the base."""
        return reachable_from(~self.obstacles, self.base)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Layout)
            and self.base == other.base
            and np.array_equal(self.obstacles, other.obstacles)
            and np.array_equal(self.fruit, other.fruit)
            and np.array_equal(self.unripe, other.unripe)
        )


def _check_size(height: int, width: int) -> None:
    if height > MAX_SIDE or width > MAX_SIDE:
        raise LayoutError(f"the map is {height}x{width} cells; a greenhouse has at most {MAX_SIDE} cells a side")


def read_map_file(path: str | Path) -> str:
    """The text of a map file; ``LayoutError`` if it cannot be read as text."""
    try:
        return Path(path).read_text()
    except OSError as error:
        raise LayoutError(f"cannot read the map file {path}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise LayoutError(f"cannot read the map file {path}: not a text file; draw the map as text") from None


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


def as_layout(layout: Layout | str) -> Layout:
    """A ``Layout`` from a layout or its map text (a reset option, say)."""
    if isinstance(layout, Layout):
        return layout
    if isinstance(layout, str):
        return Layout.from_string(layout)
    raise TypeError(f"a layout must be a map text or a Layout, got {type(layout).__name__}")


def plant_rows(height: int, width: int) -> np.ndarray:
    """The plant rows of a pipe-rail greenhouse: every odd row but its first column (the headland path)."""
    rows = np.zeros((height, width), dtype=bool)
    rows[1::2, 1:] = True
    return rows


def rows_free_cells(height: int, width: int) -> int:
    """Aisle cells of a ``height`` x ``width`` rows greenhouse, where fruit and loose obstacles go."""
    return ((height + 1) // 2) * (width - 1)
