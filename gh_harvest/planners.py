"""Scripted baselines the learned agents are measured against: random moves, frontier exploration, the oracle.

Every planner acts on a batch of greenhouses through the interface of a Stable-Baselines3 recurrent
policy, ``predict(observation, state, episode_start, deterministic) -> (actions, state)``: ``state``
is a list with one memory per greenhouse, and ``episode_start[i]`` forgets greenhouse ``i``'s memory.
So ``gh_harvest.evaluation.evaluate`` plays models and planners alike.

- ``RandomPlanner``: uniform random moves (the floor).
- ``FrontierPlanner``: sees only the robot's window, as the agents do, and remembers what it saw; it
  drives to the nearest known fruit, else to the nearest frontier of the unexplored, and home when full.
- ``OraclePlanner``: reads the whole hidden map and drives the shortest route that collects
  ``capacity`` fruits and returns to the base (the upper bound).

On the variants (``gh_harvest.env.VARIANTS``): the static and rows greenhouses need nothing new. With
ripening, both pick only ripe fruit; the frontier planner waits by the unripe fruit it saw once nothing
else is left, and the oracle replans as fruit ripens but does not foresee it. With the pick action
(several fruits per plant), both pick as long as the plant under the robot has ripe fruit and the load
has room: the frontier planner reads both from the robot pixel, the oracle's route search picks too.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gh_harvest.actions import MOVES, PICK
from gh_harvest.config import HarvestConfig
from gh_harvest.errors import UserError
from gh_harvest.world import FRUIT, GRAY, GREEN, OBSTACLE, RED, ROBOT_FULL_COLOR, WHITE

# What the frontier planner knows of a seen cell.
FREE, FRUIT_CELL, HOME, BLOCKED, UNRIPE_CELL = "free", "fruit", "home", "blocked", "unripe"
PASSABLE = (FREE, FRUIT_CELL, HOME, UNRIPE_CELL)
_COLOUR_TO_BELIEF = {WHITE: FREE, GREEN: FRUIT_CELL, GRAY: HOME, RED: BLOCKED}
_STEPS = [(int(dr), int(dc)) for dr, dc in MOVES]


def _belief(colour: tuple[int, ...]) -> str:
    """What a window pixel shows; the variants shade plants (``world.fruit_colours``): red = blue < green."""
    if colour in _COLOUR_TO_BELIEF:
        return _COLOUR_TO_BELIEF[colour]
    red, green, blue = colour
    if red == blue < green:
        return FRUIT_CELL if red == 0 else UNRIPE_CELL
    return FREE  # an unknown colour: passable, no fruit


class Planner:
    """A scripted agent for a batch of greenhouses, with the ``predict`` signature of SB3 recurrent policies."""

    def bind(self, env: Any) -> None:
        """Called by ``evaluate`` with the (unwrapped) environment before playing: the oracle reads its hidden map,
        the frontier planner its rules (``FrontierPlanner.bind``)."""

    def initial_memory(self, i: int) -> Any:
        """A fresh memory for greenhouse ``i`` at the start of an episode."""
        return None

    def act(self, i: int, observation: np.ndarray, memory: Any) -> int:
        """The action for greenhouse ``i`` (its memory may be updated in place)."""
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray,
        state: list[Any] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
        active: np.ndarray | None = None,
    ) -> tuple[np.ndarray, list[Any]]:
        """Actions for a batch of observations ``(n, side, side, 3)``; ``active`` (bool, n) skips finished envs.

        As SB3's ``predict``, one greenhouse's unbatched ``(side, side, 3)`` window gets one unbatched action (a
        0-d array); its ``state`` is still a list of one memory, and ``episode_start``/``active`` may be scalars.
        """
        observation = np.asarray(observation)
        single = observation.ndim == 3
        if single:
            observation = observation[None]
            episode_start = None if episode_start is None else np.atleast_1d(episode_start)
            active = None if active is None else np.atleast_1d(active)
        n = len(observation)
        if state is None:
            state = [None] * n
            episode_start = np.ones(n, dtype=bool)
        if episode_start is None:
            episode_start = np.zeros(n, dtype=bool)
        state = list(state)
        actions = np.zeros(n, dtype=np.int64)
        for i in range(n):
            if active is not None and not active[i]:
                continue
            if episode_start[i] or state[i] is None:
                state[i] = self.initial_memory(i)
            actions[i] = self.act(i, observation[i], state[i])
        return (actions.squeeze(axis=0) if single else actions), state


class RandomPlanner(Planner):
    """Uniformly random moves, from its own seeded generator."""

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)

    def act(self, i: int, observation: np.ndarray, memory: Any) -> int:
        return int(self.rng.integers(len(_STEPS)))


@dataclass
class FrontierMemory:
    """What one robot remembers: the cells it has seen, relative to the base, where it is, what it carries."""

    known: dict[tuple[int, int], str] = field(default_factory=lambda: {(0, 0): HOME})
    position: tuple[int, int] = (0, 0)
    load: int = 0


class FrontierPlanner(Planner):
    """Explores with the robot's own window: nearest known fruit, else nearest unexplored frontier, home when full.

    It acts only from its observations and the memory of its own moves. It starts at the base, moves
    only into cells it has seen to be passable (so every move succeeds and dead reckoning is exact) and
    counts the fruits it picks; a full-load robot pixel in the window confirms the count.

    It plays by the greenhouse's ``capacity``, ``view_radius`` and ``pick_action``. Built without a ``config``, it
    takes them from the environment ``bind`` gives it (``evaluate`` does; Table I's until then); built for a
    ``config``, ``bind`` refuses a greenhouse whose rules differ (as ``evaluate`` refuses a model of another one).
    """

    def __init__(self, config: HarvestConfig | None = None):
        self.config_given = config is not None
        self._play_by(config or HarvestConfig())

    def _play_by(self, config: HarvestConfig) -> None:
        self.capacity = config.capacity
        self.radius = config.view_radius
        self.pick_action = config.pick_action

    def bind(self, env: Any) -> None:
        """Play by ``env.config``'s rules (``HarvestEnv``, ``HarvestVecEnv``); a ``UserError`` if built for others."""
        # gymnasium's wrappers pass no attributes through.
        config = getattr(getattr(env, "unwrapped", env), "config", None)
        if not isinstance(config, HarvestConfig):
            return  # unknown rules: keep its own
        if not self.config_given:
            self._play_by(config)
            return
        # Another window or load misreads every view; nothing else matters.
        built = {"capacity": self.capacity, "view_radius": self.radius, "pick_action": self.pick_action}
        wrong = [
            f"{key} {value} (the greenhouse's: {getattr(config, key)})"
            for key, value in built.items()
            if getattr(config, key) != value
        ]
        if wrong:
            raise UserError(
                f"this FrontierPlanner was built for another greenhouse: {', '.join(wrong)}; build it with that "
                "greenhouse's HarvestConfig, or with none to take the settings of the env it plays"
            )

    def initial_memory(self, i: int) -> FrontierMemory:
        return FrontierMemory()

    def act(self, i: int, observation: np.ndarray, memory: FrontierMemory) -> int:
        self._remember(observation, memory)
        known = memory.known
        if self.pick_action and memory.load < self.capacity and known[memory.position] == FRUIT_CELL:
            return PICK

        def passable(cell: tuple[int, int]) -> bool:
            return known.get(cell) in PASSABLE

        if memory.load >= self.capacity:
            action = _first_step(memory.position, passable, _is(known, HOME))
        else:  # a fruit behind an obstacle: explore on
            action = _first_step(memory.position, passable, _is(known, FRUIT_CELL))
            if action is None:
                action = _first_step(memory.position, passable, self._frontier(known))
            if action is None:  # all seen: pace by unripe fruit to watch it
                action = _first_step(memory.position, passable, _is(known, UNRIPE_CELL))
        if action is None:  # nothing left: pace rather than collide
            action = next((a for a, step in enumerate(_STEPS) if passable(_add(memory.position, step))), 0)
        self._move(memory, action)
        return action

    def _remember(self, observation: np.ndarray, memory: FrontierMemory) -> None:
        row, col = memory.position
        side = 2 * self.radius + 1
        for dr in range(side):
            for dc in range(side):
                if dr == dc == self.radius:
                    continue  # its own pixel hides the cell
                colour = tuple(int(v) for v in observation[dr, dc])
                memory.known[(row + dr - self.radius, col + dc - self.radius)] = _belief(colour)
        centre = tuple(int(v) for v in observation[self.radius, self.radius])
        if self.pick_action:  # red: ripe fruit under it; blue: the load
            if memory.position != (0, 0):
                memory.known[memory.position] = FRUIT_CELL if centre[0] > 0 else FREE
            memory.load = round((255 - centre[2]) * self.capacity / 255)
        elif centre == ROBOT_FULL_COLOR:
            memory.load = max(memory.load, self.capacity)

    def _move(self, memory: FrontierMemory, action: int) -> None:
        target = _add(memory.position, _STEPS[action])
        if memory.known.get(target) not in PASSABLE:
            return  # only pacing picks a blocked cell: it stays
        memory.position = target
        if memory.known[target] == FRUIT_CELL and memory.load < self.capacity and not self.pick_action:
            memory.load += 1
            memory.known[target] = FREE  # looked at again once the robot steps off

    def _frontier(self, known: dict[tuple[int, int], str]) -> Callable[[tuple[int, int]], bool]:
        span = range(-self.radius, self.radius + 1)
        window = [(dr, dc) for dr in span for dc in span]

        def unexplored_in_view(cell: tuple[int, int]) -> bool:
            return any(_add(cell, offset) not in known for offset in window)

        return unexplored_in_view


@dataclass
class OracleMemory:
    """The route being driven and the world state it expects next (a surprise makes it plan again)."""

    route: deque = field(default_factory=deque)
    expected: tuple | None = None


class OraclePlanner(Planner):
    """Reads the hidden map and drives a shortest route that collects ``capacity`` fruits and returns.

    The search runs over (cell, fruits picked from each plant) states with the environment's rules
    (entering a plant below capacity always picks a fruit; with the pick action, picking does), so the
    route is exact, also when a shortest path crosses other fruit. The search is exhaustive, so it suits
    Table I's capacity of 2; states grow combinatorially with ``capacity`` and the number of fruit plants.
    Only ripe fruit counts, and fruit that ripens or regrows later is not foreseen (it replans then).
    """

    def __init__(self) -> None:
        self.env: Any = None

    def bind(self, env: Any) -> None:
        """Read the hidden map of ``env`` (a ``HarvestEnv`` or ``HarvestVecEnv``: whatever holds ``world``)."""
        self.env = env

    def initial_memory(self, i: int) -> OracleMemory:
        return OracleMemory()

    def act(self, i: int, observation: np.ndarray, memory: OracleMemory) -> int:
        if self.env is None:
            raise RuntimeError("OraclePlanner reads the hidden map: call bind(env) with the environment first")
        world = self.env.world
        now = (int(world.position[i]), int(world.load[i]), int(world.fruit_grid(i).sum()), int(world.steps[i]))
        if not memory.route or memory.expected != now:
            memory.route = deque(oracle_route(world, i))
        action = memory.route.popleft() if memory.route else _idle_action(world, i)
        memory.expected = self._expected_state(world, i, action, now)
        return action

    @staticmethod
    def _expected_state(world: Any, i: int, action: int, now: tuple) -> tuple:
        """(position, load, fruits, steps) of greenhouse ``i`` after ``action`` as the route expects it."""
        position, load, fruits, steps = now
        target = position + int(world.move_offsets[action])
        code = int(world.cells[world.env_starts[i] + target])
        if code >= OBSTACLE:
            return (position, load, fruits, steps + 1)
        picked = code == FRUIT and load < world.config.capacity
        if world.config.pick_action:
            picked = picked and action == PICK
        return (target, load + picked, fruits - picked, steps + 1)


def oracle_route(world: Any, i: int) -> list[int]:
    """Shortest action sequence from greenhouse ``i``'s current state that fills the load and reaches the base.

    An empty list when no such route exists (too few reachable fruits): the caller then idles.
    """
    grid, fruit = world.grid(i), world.fruit_grid(i)
    height, width = grid.shape
    passable = grid < OBSTACLE
    start = world.to_row_col(world.position[i])
    base = world.to_row_col(world.base[i])
    capacity, load = world.config.capacity, int(world.load[i])
    plants = [tuple(int(v) for v in cell) for cell in np.argwhere((fruit > 0) & (grid == FRUIT))]  # ripe fruit
    plant_index = {cell: j for j, cell in enumerate(plants)}
    counts = [int(fruit[cell]) for cell in plants]
    pick_action = world.config.pick_action

    def neighbours(cell: tuple[int, int]) -> Iterable[tuple[int, tuple[int, int]]]:
        for action, (dr, dc) in enumerate(_STEPS):
            row, col = cell[0] + dr, cell[1] + dc
            if 0 <= row < height and 0 <= col < width and passable[row, col]:
                yield action, (row, col)

    def moves(cell: tuple[int, int], picks: tuple[int, ...]) -> Iterable[tuple[int, tuple[int, int], tuple]]:
        """(action, cell, picks) after each action from a search state: entering picks, or picking does."""
        for action, neighbour in neighbours(cell):
            j = plant_index.get(neighbour)
            if not pick_action and j is not None and picks[j] < counts[j]:
                yield action, neighbour, picks[:j] + (picks[j] + 1,) + picks[j + 1 :]
            else:
                yield action, neighbour, picks
        j = plant_index.get(cell)
        if pick_action and j is not None and picks[j] < counts[j]:
            yield PICK, cell, picks[:j] + (picks[j] + 1,) + picks[j + 1 :]

    # Moves are reversible: a BFS from the base gives the way home.
    home_step: dict[tuple[int, int], int | None] = {base: None}
    queue = deque([base])
    while queue:
        cell = queue.popleft()
        for action, neighbour in neighbours(cell):
            if neighbour not in home_step:
                home_step[neighbour] = action ^ 1  # the opposite move
                queue.append(neighbour)
    distance_home = _distances(home_step, base)

    if load >= capacity:
        return _walk_home(start, home_step)

    first = (start, (0,) * len(plants))
    parent: dict[tuple, tuple | None] = {first: None}
    depth = {first: 0}
    best: tuple[int, tuple, int, tuple[int, int]] | None = None  # (cost, state, action, cell filled at)
    queue = deque([first])
    while queue:
        state = queue.popleft()
        cell, picks = state
        for action, neighbour, new_picks in moves(cell, picks):
            if load + sum(new_picks) >= capacity:
                if neighbour in distance_home:
                    cost = depth[state] + 1 + distance_home[neighbour]
                    if best is None or cost < best[0]:
                        best = (cost, state, action, neighbour)
                continue
            new_state = (neighbour, new_picks)
            if new_state not in parent:
                parent[new_state] = (state, action)
                depth[new_state] = depth[state] + 1
                queue.append(new_state)
    if best is None:
        return []
    _, state, action, filled_at = best
    route = [action]
    while parent[state] is not None:
        state, action = parent[state]
        route.append(action)
    route.reverse()
    return route + _walk_home(filled_at, home_step)


def _idle_action(world: Any, i: int) -> int:
    """A move that hits nothing, for waiting (for fruit to ripen or regrow) without collisions."""
    position = world.env_starts[i] + world.position[i]
    codes = world.cells[position + world.move_offsets[: len(_STEPS)]]
    return int(np.argmax(codes < OBSTACLE))


def _distances(home_step: dict[tuple[int, int], int | None], base: tuple[int, int]) -> dict[tuple[int, int], int]:
    distance = {base: 0}
    for cell in home_step:  # BFS order: a cell's next step comes before it
        if cell != base:
            step = _STEPS[home_step[cell]]
            distance[cell] = distance[_add(cell, step)] + 1
    return distance


def _walk_home(cell: tuple[int, int], home_step: dict[tuple[int, int], int | None]) -> list[int]:
    route = []
    while home_step.get(cell) is not None:
        action = home_step[cell]
        route.append(action)
        cell = _add(cell, _STEPS[action])
    return route


def _first_step(
    start: tuple[int, int],
    passable: Callable[[tuple[int, int]], bool],
    is_goal: Callable[[tuple[int, int]], bool],
) -> int | None:
    """The first move of a shortest path through passable cells to the nearest goal cell (None if none)."""
    first_action: dict[tuple[int, int], int | None] = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell != start and is_goal(cell):
            return first_action[cell]
        for action, step in enumerate(_STEPS):
            neighbour = _add(cell, step)
            if neighbour not in first_action and passable(neighbour):
                first_action[neighbour] = action if cell == start else first_action[cell]
                queue.append(neighbour)
    return None


def _is(known: dict[tuple[int, int], str], belief: str) -> Callable[[tuple[int, int]], bool]:
    return lambda cell: known.get(cell) == belief


def _add(cell: tuple[int, int], step: tuple[int, int]) -> tuple[int, int]:
    return cell[0] + step[0], cell[1] + step[1]


PLANNERS: dict[str, type[Planner]] = {"random": RandomPlanner, "frontier": FrontierPlanner, "oracle": OraclePlanner}


def make_planner(name: str, config: HarvestConfig | None = None, seed: int | None = None) -> Planner:
    """A planner by name (``random``, ``frontier``, ``oracle``) for greenhouses of ``config``."""
    if name == "random":
        return RandomPlanner(seed)
    if name == "frontier":
        return FrontierPlanner(config)
    if name == "oracle":
        return OraclePlanner()
    raise ValueError(f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}")


__all__ = ["FrontierPlanner", "OraclePlanner", "Planner", "RandomPlanner", "make_planner", "oracle_route"]
