"""Random greenhouses drawn from a ``HarvestConfig``: the paper's scattered ones and the pipe-rail rows."""

from __future__ import annotations

import numpy as np

from gh_harvest.config import HarvestConfig
from gh_harvest.layout import Layout, LayoutError, plant_rows, reachable_from

# Draws before giving up: ripe fruit may be too rare.
MAX_RIPENESS_DRAWS = 10_000


def random_layout(config: HarvestConfig, rng: np.random.Generator) -> Layout:
    """Draw a random greenhouse of ``config.layout_kind``, resampling until it is solvable.

    A layout is solvable when at least ``capacity`` fruits can be reached from the base and picked
    (moves are reversible, so the way back exists too; see ``HarvestConfig.fruit_to_harvest``). Each
    fruit plant bears ``fruits_per_plant`` fruits; with ripening, each plant's fruit starts at a
    uniformly drawn ripeness stage. Every draw comes from ``rng``, so the same generator state gives
    the same layout.
    """
    draw = rows_layout if config.layout_kind == "rows" else scattered_layout
    for _ in range(MAX_RIPENESS_DRAWS):
        layout = draw(config, rng)
        if config.fruits_per_plant == 1 and config.ripeness_levels == 1:
            return layout
        fruit = layout.fruit * config.fruits_per_plant
        unripe = None
        if config.ripeness_levels > 1:
            unripe = np.where(fruit > 0, rng.integers(0, config.ripeness_levels, fruit.shape), 0)
        layout = Layout(obstacles=layout.obstacles, fruit=fruit, base=layout.base, unripe=unripe)
        # Short only if fruit never ripens (ripen_prob 0).
        if config.fruit_to_harvest(layout) >= config.fruit_needed():
            return layout
    raise LayoutError(
        f"no greenhouse in {MAX_RIPENESS_DRAWS:,} draws had {config.fruit_needed()} ripe fruits to reach (ripen_prob 0 "
        "leaves unripe fruit unripe); raise ripen_prob, lower capacity or ripeness_levels, or add fruit"
    )


def scattered_layout(config: HarvestConfig, rng: np.random.Generator) -> Layout:
    """The paper's random greenhouse (Section IV): fruit plants, obstacles and the base on random cells.

    Fruit and obstacle counts are uniform integers in Table I's ranges, placed with the base on
    distinct cells, until at least ``capacity`` fruits are reachable (one fruit per plant here).
    """
    height, width = config.height, config.width
    k = config.fruits_per_plant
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
        if k * fruit[reachable_from(~obstacles, base)].sum() >= config.capacity:
            return Layout(obstacles=obstacles, fruit=fruit, base=base)


def rows_layout(config: HarvestConfig, rng: np.random.Generator) -> Layout:
    """A commercial (pipe-rail) greenhouse: long plant rows, an aisle between each two, a headland path.

    The plant rows run along the field (every odd row) and block the robot; the aisles between
    them are the pipe rails the robot drives on, open only at the headland path along the first
    column, and the fruit hangs into the aisles (a fruit on an aisle cell is picked from there).
    The base is at the end of the headland path, the bottom-left cell. Fruit and loose obstacles
    (trolleys, crates) are drawn onto aisle cells in Table I's count ranges, resampled until at
    least ``capacity`` fruits are reachable.
    """
    height, width = config.height, config.width
    rows = plant_rows(height, width)
    base = (height - 1, 0)
    aisle = np.flatnonzero(~rows.ravel() & (np.arange(height * width) % width != 0))
    k = config.fruits_per_plant
    while True:
        n_fruits = int(rng.integers(config.min_fruits, config.max_fruits + 1))
        n_obstacles = int(rng.integers(config.min_obstacles, config.max_obstacles + 1))
        cells = rng.choice(aisle, size=n_fruits + n_obstacles, replace=False)
        obstacles = rows.ravel().copy()
        obstacles[cells[n_fruits:]] = True
        fruit = np.zeros(height * width, dtype=np.int16)
        fruit[cells[:n_fruits]] = 1
        obstacles, fruit = obstacles.reshape(height, width), fruit.reshape(height, width)
        if k * fruit[reachable_from(~obstacles, base)].sum() >= config.capacity:
            return Layout(obstacles=obstacles, fruit=fruit, base=base)
