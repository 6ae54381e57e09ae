"""The rules of the greenhouse, for a batch of independent greenhouses at once.

This is the one implementation of the paper's rules (Section III-B, Table I): ``HarvestEnv`` runs a
batch of one, ``HarvestVecEnv`` a batch of many. Every step is a handful of numpy operations over
the whole batch; only loading a new layout touches one greenhouse at a time.

Each greenhouse's cells are stored flat, padded by ``view_radius`` cells of ``OUTSIDE`` on every
side, so a move off the field and the observation window at the edge need no special case.
"""

from __future__ import annotations

import numpy as np

from gh_harvest.config import HarvestConfig
from gh_harvest.layout import Layout

# Cell codes; the order matters: every code >= OBSTACLE blocks the robot.
PLANT, FRUIT, BASE, OBSTACLE, OUTSIDE = 0, 1, 2, 3, 4

# Colour pixels of the observation (Section III-B, Fig. 2).
WHITE, GREEN, GRAY, RED = (255, 255, 255), (0, 255, 0), (128, 128, 128), (255, 0, 0)
ROBOT_COLOR, ROBOT_FULL_COLOR = (0, 0, 255), (0, 0, 0)
PALETTE = np.array([WHITE, GREEN, GRAY, RED, RED], dtype=np.uint8)

# Actions: 0 up (row - 1), 1 down (row + 1), 2 left (col - 1), 3 right (col + 1).
ACTION_NAMES = ("up", "down", "left", "right")
MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)])


class World:
    """The state of ``n`` greenhouses of one shape, and ``step``, the rules that advance them all."""

    def __init__(self, config: HarvestConfig, n: int, height: int | None = None, width: int | None = None):
        self.config = config
        self.n = n
        self.height = config.height if height is None else height
        self.width = config.width if width is None else width
        self.pad = config.view_radius
        self.padded_width = self.width + 2 * self.pad
        self.cells_per_env = (self.height + 2 * self.pad) * self.padded_width
        # Flat index offsets from a cell to its neighbours: the moves, and the observation window.
        self.move_offsets = MOVES[:, 0] * self.padded_width + MOVES[:, 1]
        span = np.arange(-self.pad, self.pad + 1)
        self.window_offsets = (span[:, None] * self.padded_width + span[None, :]).ravel()
        self.env_starts = np.arange(n) * self.cells_per_env

        self.cells = np.full(n * self.cells_per_env, OUTSIDE, dtype=np.uint8)
        self.fruit = np.zeros(n * self.cells_per_env, dtype=np.int16)
        self.position = np.zeros(n, dtype=np.int64)  # flat padded index within the greenhouse
        self.base = np.zeros(n, dtype=np.int64)
        self.load = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.collisions = np.zeros(n, dtype=np.int64)
        self.fruits_collected = np.zeros(n, dtype=np.int64)
        self.fruits_total = np.zeros(n, dtype=np.int64)

    def grid(self, i: int) -> np.ndarray:
        """Cell codes of greenhouse ``i`` as a (height, width) view, without the padding."""
        padded = self.cells[i * self.cells_per_env : (i + 1) * self.cells_per_env]
        padded = padded.reshape(self.height + 2 * self.pad, self.padded_width)
        return padded[self.pad : self.pad + self.height, self.pad : self.pad + self.width]

    def fruit_grid(self, i: int) -> np.ndarray:
        """Fruit counts of greenhouse ``i`` as a (height, width) view."""
        padded = self.fruit[i * self.cells_per_env : (i + 1) * self.cells_per_env]
        padded = padded.reshape(self.height + 2 * self.pad, self.padded_width)
        return padded[self.pad : self.pad + self.height, self.pad : self.pad + self.width]

    def to_flat(self, row: int, col: int) -> int:
        """Flat padded index of field cell (row, col)."""
        return (row + self.pad) * self.padded_width + col + self.pad

    def to_row_col(self, flat: int) -> tuple[int, int]:
        """Field (row, col) of a flat padded index."""
        row, col = divmod(int(flat), self.padded_width)
        return row - self.pad, col - self.pad

    def load_layout(self, i: int, layout: Layout) -> None:
        """Start a new episode in greenhouse ``i`` on ``layout``, the robot at the base, empty."""
        if layout.shape != (self.height, self.width):
            raise ValueError(f"layout is {layout.shape}, this world holds {(self.height, self.width)} greenhouses")
        grid, fruit = self.grid(i), self.fruit_grid(i)
        grid[...] = np.where(layout.obstacles, OBSTACLE, np.where(layout.fruit > 0, FRUIT, PLANT))
        grid[layout.base] = BASE
        fruit[...] = layout.fruit
        self.base[i] = self.position[i] = self.to_flat(*layout.base)
        self.load[i] = self.steps[i] = self.collisions[i] = self.fruits_collected[i] = 0
        self.fruits_total[i] = layout.n_fruits

    def layout(self, i: int) -> Layout:
        """The current state of greenhouse ``i`` as a layout (fruit already collected is gone)."""
        grid = self.grid(i)
        return Layout(obstacles=grid == OBSTACLE, fruit=self.fruit_grid(i).copy(), base=self.to_row_col(self.base[i]))

    def observe(self) -> np.ndarray:
        """The (n, 2r+1, 2r+1, 3) uint8 colour window around each robot; the centre is the robot."""
        return self._observe(self.env_starts + self.position, self.load)

    def observe_one(self, i: int) -> np.ndarray:
        """The colour window of greenhouse ``i`` alone."""
        return self._observe(self.env_starts[i : i + 1] + self.position[i : i + 1], self.load[i : i + 1])[0]

    def _observe(self, flat_position: np.ndarray, load: np.ndarray) -> np.ndarray:
        pixels = PALETTE[self.cells[flat_position[:, None] + self.window_offsets]]
        full = load >= self.config.capacity
        pixels[:, len(self.window_offsets) // 2] = np.where(full[:, None], ROBOT_FULL_COLOR, ROBOT_COLOR)
        side = 2 * self.pad + 1
        return pixels.reshape(len(flat_position), side, side, 3)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply one action per greenhouse.

        Returns ``(reward, terminated, truncated, collided, collected)`` arrays of length n. Every step
        costs ``reward_move``; a move into an obstacle or off the field is a collision (the robot stays);
        entering a fruit plant below capacity collects one fruit; entering the base at full load ends
        the episode with ``reward_goal``; the episode is truncated after ``max_steps``.
        """
        config = self.config
        target = self.position + self.move_offsets[actions]
        flat_target = self.env_starts + target
        code = self.cells[flat_target]
        collided = code >= OBSTACLE
        self.position = np.where(collided, self.position, target)

        collected = (code == FRUIT) & (self.load < config.capacity)
        picked = flat_target[collected]
        self.fruit[picked] -= 1
        self.cells[picked[self.fruit[picked] == 0]] = PLANT
        self.load += collected

        terminated = (code == BASE) & (self.load >= config.capacity)
        self.steps += 1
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
