"""The rules of the greenhouse, for a batch of independent greenhouses at once.

This is the one implementation of the paper's rules (Section III-B, Table I) that the envs step by:
``HarvestEnv`` runs a batch of one, ``HarvestVecEnv`` a batch of many (the oracle planner searches over its own
model of them, and replans whenever the world does not do what that model expected). Every step is a handful
of numpy operations over the whole batch; only loading a new layout touches one greenhouse at a time.

Each greenhouse's cells are stored flat, padded by ``view_radius`` cells of ``OUTSIDE`` on every
side, so a move off the field and the observation window at the edge need no special case.

The paper's future work (Section IV) is in the same rules, switched on by the config: several
fruits per plant and a pick action, fruit that ripens stochastically, plants that bear again after
a delay, and greenhouses that persist between episodes. The random ripening stays one batched
numpy operation and reproducible per greenhouse: each greenhouse draws a key from its own
generator at the start of an episode, and a fruit's chance to ripen at a step is a hash of
(key, step, cell), the same whichever batch the greenhouse runs in.
"""

from __future__ import annotations

import numpy as np

from gh_harvest.actions import MOVES, PICK
from gh_harvest.config import HarvestConfig
from gh_harvest.layout import Layout
from gh_harvest.random_layouts import random_layout

# Cell codes, ordered: every code >= OBSTACLE blocks.
PLANT, FRUIT, BASE, OBSTACLE, OUTSIDE = 0, 1, 2, 3, 4

# The observation's colours (Section III-B, Fig. 2).
WHITE, GREEN, GRAY, RED = (255, 255, 255), (0, 255, 0), (128, 128, 128), (255, 0, 0)
ROBOT_COLOR, ROBOT_FULL_COLOR = (0, 0, 255), (0, 0, 0)
PALETTE = np.array([WHITE, GREEN, GRAY, RED, RED], dtype=np.uint8)
_ROBOT, _ROBOT_FULL = np.array(ROBOT_COLOR, dtype=np.uint8), np.array(ROBOT_FULL_COLOR, dtype=np.uint8)


def fruit_colours(levels: int, per_plant: int) -> np.ndarray:
    """(levels, per_plant + 1, 3) colours of a plant by ripeness stages missing and fruit count.

    Ripe fruit is green as in the paper, fading towards white the more stages it lacks (red and
    blue rise); fewer fruits than a full plant darken the green. A full plant of ripe fruit is GREEN.
    """
    unripe = np.arange(levels)[:, None]
    count = np.arange(per_plant + 1)[None, :]
    pale = np.round(255 * unripe / levels) + 0 * count
    green = np.round(255 - 128 * (per_plant - count) / per_plant) + 0 * unripe
    return np.stack([pale, green, pale], axis=-1).astype(np.uint8)


_GOLDEN, _CELL = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xD1B54A32D192ED03)
_MIX1, _MIX2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def counter_uniforms(key: np.ndarray, step: np.ndarray, cell: np.ndarray) -> np.ndarray:
    """Uniform floats in [0, 1), one per (key, step, cell): a SplitMix64 hash of the three counters.

    A counter-based generator: the draw for a fruit at a step depends on nothing else, so it is the
    same for a greenhouse alone or in any batch, and a whole batch is drawn in one array operation.
    """
    with np.errstate(over="ignore"):
        x = key.astype(np.uint64) + step.astype(np.uint64) * _GOLDEN + cell.astype(np.uint64) * _CELL
        x = (x ^ (x >> np.uint64(30))) * _MIX1
        x = (x ^ (x >> np.uint64(27))) * _MIX2
        x = x ^ (x >> np.uint64(31))
    return (x >> np.uint64(11)).astype(np.float64) * 2.0**-53


class World:
    """The state of ``n`` greenhouses of one shape, and ``step``, the rules that advance them all.

    Cells are flat, padded by the view radius (``OUTSIDE``): ``cells`` (codes), ``fruit`` (counts), ``unripe`` (the
    ripeness stages a plant's fruit still lacks; it is ``FRUIT`` only at 0) and ``regrow_timer`` (steps until an
    emptied plant bears again; 0: not regrowing). Per greenhouse: ``position``, ``base``, ``load``, ``steps``,
    ``collisions``, ``fruits_collected``, ``fruits_total``, ``keys`` (the episode's ripening key) and ``started``.
    Plants are drawn in shades of fruit count and ripeness (``colour_table``) only where the config has either.
    """

    def __init__(self, config: HarvestConfig, n: int, height: int | None = None, width: int | None = None):
        self.config = config
        self.n = n
        self.height = config.height if height is None else height
        self.width = config.width if width is None else width
        self.pad = config.view_radius
        self.padded_width = self.width + 2 * self.pad
        self.cells_per_env = (self.height + 2 * self.pad) * self.padded_width
        # Flat offsets: one add per move or window cell.
        self.move_offsets = MOVES[:, 0] * self.padded_width + MOVES[:, 1]
        if config.pick_action:
            self.move_offsets = np.append(self.move_offsets, 0)  # picking stays on the cell
        span = np.arange(-self.pad, self.pad + 1)
        self.window_offsets = (span[:, None] * self.padded_width + span[None, :]).ravel()
        self.env_starts = np.arange(n) * self.cells_per_env
        rows, cols = np.mgrid[0 : self.height, 0 : self.width]
        self.field_offsets = ((rows + self.pad) * self.padded_width + cols + self.pad).ravel()
        # Shades only where counts or ripeness exist.
        self.graded = config.fruits_per_plant > 1 or config.ripeness_levels > 1
        levels, per_plant = config.ripeness_levels, config.fruits_per_plant
        table = np.broadcast_to(PALETTE[:, None, None], (len(PALETTE), levels, per_plant + 1, 3)).copy()
        table[[PLANT, FRUIT], :, 1:] = fruit_colours(levels, per_plant)[:, 1:]
        self.colour_table = table.reshape(-1, 3)  # [(code * levels + unripe) * (k + 1) + fruit]

        self.cells = np.full(n * self.cells_per_env, OUTSIDE, dtype=np.uint8)
        self.fruit = np.zeros(n * self.cells_per_env, dtype=np.int16)
        self.position = np.zeros(n, dtype=np.int64)  # flat, padded
        self.base = np.zeros(n, dtype=np.int64)
        self.load = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.collisions = np.zeros(n, dtype=np.int64)
        self.fruits_collected = np.zeros(n, dtype=np.int64)
        self.fruits_total = np.zeros(n, dtype=np.int64)
        self.unripe = np.zeros(n * self.cells_per_env, dtype=np.uint8)
        self.regrow_timer = np.zeros(n * self.cells_per_env, dtype=np.int32)
        self.keys = np.zeros(n, dtype=np.uint64)
        self.started = np.zeros(n, dtype=bool)  # a persistent one goes on

    def grid(self, i: int) -> np.ndarray:
        """Cell codes of greenhouse ``i`` as a (height, width) view, without the padding."""
        return self._field(self.cells, i)

    def fruit_grid(self, i: int) -> np.ndarray:
        """Fruit counts of greenhouse ``i`` as a (height, width) view."""
        return self._field(self.fruit, i)

    def to_flat(self, row: int, col: int) -> int:
        """Flat padded index of field cell (row, col)."""
        return (row + self.pad) * self.padded_width + col + self.pad

    def to_row_col(self, flat: int) -> tuple[int, int]:
        """Field (row, col) of a flat padded index."""
        row, col = divmod(int(flat), self.padded_width)
        return row - self.pad, col - self.pad

    def _field(self, array: np.ndarray, i: int) -> np.ndarray:
        padded = array[i * self.cells_per_env : (i + 1) * self.cells_per_env]
        padded = padded.reshape(self.height + 2 * self.pad, self.padded_width)
        return padded[self.pad : self.pad + self.height, self.pad : self.pad + self.width]

    def continues(self, i: int, fresh: bool) -> bool:
        """Whether greenhouse ``i``'s next episode goes on in the field as it stands (a persistent one)."""
        return self.config.persistent and bool(self.started[i]) and not fresh

    def new_episode(self, i: int, rng: np.random.Generator, layout: Layout | None, fresh: bool) -> None:
        """Start greenhouse ``i``'s next episode, drawing what is random from ``rng``.

        A persistent greenhouse that has run goes on as it was left unless ``fresh``; otherwise
        greenhouse ``i`` is set up anew on ``layout``, or on a random layout when it is None.
        """
        if self.continues(i, fresh):
            self.restart(i)
        else:
            self.load_layout(i, random_layout(self.config, rng) if layout is None else layout)
            if self.config.staggered:
                self._stagger(i, rng)
        if self.config.ripeness_levels > 1:
            self.keys[i] = rng.integers(2**64, dtype=np.uint64)

    def load_layout(self, i: int, layout: Layout) -> None:
        """Start a new episode in greenhouse ``i`` on ``layout``, the robot at the base, empty."""
        if layout.shape != (self.height, self.width):
            raise ValueError(f"layout is {layout.shape}, this world holds {(self.height, self.width)} greenhouses")
        config = self.config
        ripe = layout.fruit > 0
        if config.ripeness_levels > 1:
            self._field(self.unripe, i)[...] = np.minimum(layout.unripe, config.ripeness_levels - 1)
            ripe &= layout.unripe == 0
        elif layout.unripe.any():
            raise ValueError("the map has unripe fruit 'f' but ripeness_levels is 1; set ripeness_levels >= 2")
        if config.regrow_steps:
            self._field(self.regrow_timer, i)[...] = 0
        grid = self.grid(i)
        grid[...] = np.where(layout.obstacles, OBSTACLE, np.where(ripe, FRUIT, PLANT))
        grid[layout.base] = BASE
        self.fruit_grid(i)[...] = layout.fruit
        self.base[i] = self.to_flat(*layout.base)
        self.restart(i, fruits=layout.n_fruits)

    def _stagger(self, i: int, rng: np.random.Generator) -> None:
        """Put greenhouse ``i``'s fruit plants at random points of their regrowth (see ``staggered``)."""
        start = self.env_starts[i]
        plants = start + self.field_offsets[self.fruit[start + self.field_offsets] > 0]
        regrowing = plants[rng.random(len(plants)) < 0.5]
        self.fruit[regrowing] = 0
        self.unripe[regrowing] = 0
        self.cells[regrowing] = PLANT
        self.regrow_timer[regrowing] = rng.integers(1, self.config.regrow_steps + 1, len(regrowing))
        self.restart(i)

    def restart(self, i: int, fruits: int | None = None) -> None:
        """A new episode in greenhouse ``i`` as the field stands: the robot at the base, empty, counters at 0.

        ``fruits`` is the fruit on the field, when the caller knows it.
        """
        self.position[i] = self.base[i]
        self.load[i] = self.steps[i] = self.collisions[i] = self.fruits_collected[i] = 0
        self.fruits_total[i] = int(self.fruit_grid(i).sum()) if fruits is None else fruits
        self.started[i] = True

    def layout(self, i: int) -> Layout:
        """The current state of greenhouse ``i`` as a layout (fruit already collected is gone)."""
        grid = self.grid(i)
        return Layout(
            obstacles=grid == OBSTACLE,
            fruit=self.fruit_grid(i).copy(),
            base=self.to_row_col(self.base[i]),
            unripe=self._field(self.unripe, i).copy(),
        )

    def observe(self) -> np.ndarray:
        """The (n, 2r+1, 2r+1, 3) uint8 colour window around each robot; the centre is the robot."""
        return self._observe(self.env_starts + self.position, self.load)

    def observe_one(self, i: int) -> np.ndarray:
        """The colour window of greenhouse ``i`` alone."""
        return self._observe(self.env_starts[i : i + 1] + self.position[i : i + 1], self.load[i : i + 1])[0]

    def colours(self, flat: np.ndarray) -> np.ndarray:
        """The colour pixels of cells at flat indices ``flat`` (any shape), without the robot."""
        if self.graded:
            config = self.config
            row = self.cells[flat].astype(np.intp) * config.ripeness_levels + self.unripe[flat]
            return self.colour_table[row * (config.fruits_per_plant + 1) + self.fruit[flat]]
        return PALETTE[self.cells[flat]]

    def field_colours(self, i: int) -> np.ndarray:
        """The (height, width, 3) colours of greenhouse ``i``'s field, without the robot."""
        return self.colours(self.env_starts[i] + self.field_offsets).reshape(self.height, self.width, 3)

    def robot_colours(self, flat_position: np.ndarray, load: np.ndarray) -> np.ndarray:
        """The (n, 3) colours of robots at ``flat_position`` with ``load``: blue, black at full load.

        With the pick action the robot stands on the plants it picks from and would hide them, so its
        red channel shows the ripe fruit under it (0-128 for none to ``fruits_per_plant``) and its blue
        fades with the load (255 empty, 0 full: blue and black as in the paper). Green stays 0, so the
        robot never looks like a cell.
        """
        config = self.config
        full = load >= config.capacity
        if not config.pick_action:
            return np.where(full[:, None], _ROBOT_FULL, _ROBOT)
        ripe_under = np.where(self.cells[flat_position] == FRUIT, self.fruit[flat_position], 0)
        red = np.round(128 * ripe_under / config.fruits_per_plant)
        blue = np.round(255 * (1 - np.minimum(load, config.capacity) / config.capacity))
        return np.stack([red, np.zeros_like(red), blue], axis=-1).astype(np.uint8)

    def _observe(self, flat_position: np.ndarray, load: np.ndarray) -> np.ndarray:
        pixels = self.colours(flat_position[:, None] + self.window_offsets)
        pixels[:, len(self.window_offsets) // 2] = self.robot_colours(flat_position, load)
        side = 2 * self.pad + 1
        return pixels.reshape(len(flat_position), side, side, 3)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply one action per greenhouse.

        Returns ``(reward, terminated, truncated, collided, collected)`` arrays of length n. Every step
        costs ``reward_move``; a move into an obstacle or off the field is a collision (the robot stays);
        entering a plant with ripe fruit below capacity collects one fruit (with ``pick_action``,
        picking on it does, and entering does not); entering the base at full load ends the episode
        with ``reward_goal``; the episode is truncated after ``max_steps``. Then unripe fruit may
        ripen and emptied plants regrow.
        """
        config = self.config
        target = self.position + self.move_offsets[actions]
        flat_target = self.env_starts + target
        code = self.cells[flat_target]
        collided = code >= OBSTACLE
        self.position = np.where(collided, self.position, target)

        collected = (code == FRUIT) & (self.load < config.capacity)
        if config.pick_action:
            collected &= actions == PICK
        picked = flat_target[collected]
        self.fruit[picked] -= 1
        emptied = picked[self.fruit[picked] == 0]
        self.cells[emptied] = PLANT
        self.load += collected

        terminated = (code == BASE) & (self.load >= config.capacity)
        self.steps += 1
        if config.ripeness_levels > 1:
            self._ripen()
        if config.regrow_steps:
            self.regrow_timer[emptied] = config.regrow_steps + 1  # counted down below, this step too
            self._regrow()
        truncated = (self.steps >= config.max_steps) & ~terminated
        self.collisions += collided
        self.fruits_collected += collected

        reward = (
            config.reward_move
            + config.reward_collision * collided
            + config.reward_fruit * collected
            + config.reward_goal * terminated
        )
        return reward.astype(np.float32), terminated, truncated, collided, collected

    def _ripen(self) -> None:
        """Each unripe fruit advances one stage with chance ``ripen_prob``; at the last it is ripe."""
        growing = np.flatnonzero(self.unripe)
        if not growing.size:
            return
        env = growing // self.cells_per_env
        chance = counter_uniforms(self.keys[env], self.steps[env], growing - self.env_starts[env])
        advanced = growing[chance < self.config.ripen_prob]
        self.unripe[advanced] -= 1
        self.cells[advanced[self.unripe[advanced] == 0]] = FRUIT

    def _regrow(self) -> None:
        """Count down the emptied plants; at 0 a plant bears a full set of new (unripe) fruit."""
        waiting = np.flatnonzero(self.regrow_timer)
        if not waiting.size:
            return
        self.regrow_timer[waiting] -= 1
        grown = waiting[self.regrow_timer[waiting] == 0]
        config = self.config
        self.fruit[grown] = config.fruits_per_plant
        self.unripe[grown] = config.ripeness_levels - 1
        if config.ripeness_levels == 1:
            self.cells[grown] = FRUIT
        self.fruits_total += config.fruits_per_plant * np.bincount(grown // self.cells_per_env, minlength=self.n)

    def info(self, i: int, success: bool) -> dict:
        """The episode counters of greenhouse ``i`` as a gymnasium ``info`` dict."""
        return {
            "fruits_collected": int(self.fruits_collected[i]),
            "fruits_total": int(self.fruits_total[i]),
            "load": int(self.load[i]),
            "collisions": int(self.collisions[i]),
            "steps": int(self.steps[i]),
            "is_success": bool(success),
        }
