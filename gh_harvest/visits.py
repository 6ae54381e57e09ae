"""Where the robot has stood, by dead reckoning from its own view and moves: the targets of DRQN's ``auxiliary_loss``.

The robot starts every episode on the base, and a move fails exactly when the cell it heads for shows an obstacle
or the field's edge in the window it acted on (both red; nothing else is). So the agent side can track the cells
it has stood on, relative to the base, from the observations and its own actions alone, with nothing from the
env's state. ``VecVisitTargets`` does that for a batch and puts each step's targets in ``info["auxiliary_target"]``:
whether the robot had stood, earlier in the episode, on the cell up, down, left and right of it, and on its own;
with ``home_direction``, then whether the base lies above, below, left and right of it (the way home, which a full
robot must find without seeing the base). They are learning targets only; nothing of them reaches the observation.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from gh_harvest.actions import MOVES
from gh_harvest.world import RED

VISIT_TARGETS = 5  # the four neighbours (action order), then its own cell
HOME_TARGETS = 4  # home_direction: the base is up, down, left, right


class VecVisitTargets(VecEnvWrapper):
    """Adds ``info["auxiliary_target"]`` to every step of a greenhouse ``VecEnv`` (see the module).

    Each step's targets belong to the observation the action was taken from. The observations, rewards and
    dones pass through unchanged.

    :param venv: a greenhouse ``VecEnv`` with its raw ``(side, side, 3)`` colour windows (before any other
        observation wrapper) and the four moves as actions 0-3 (a fifth action, the pick, stays in place).
    :param field_shape: the field's (height, width), which bounds how far from the base the robot gets.
    :param home_direction: add the ``HOME_TARGETS`` entries (see the module) after the ``VISIT_TARGETS``.
    """

    def __init__(self, venv: VecEnv, field_shape: tuple[int, int], home_direction: bool = False):
        space = venv.observation_space
        if not (
            isinstance(space, spaces.Box) and len(space.shape) == 3 and space.shape[0] >= 3 and space.shape[2] == 3
        ):
            raise ValueError(f"VecVisitTargets needs the raw colour windows (side >= 3, side, 3), got {space}")
        assert isinstance(venv.action_space, spaces.Discrete)
        super().__init__(venv)
        height, width = field_shape
        # Centred on the base: room for any offset and its neighbours.
        self._row_length = 2 * width + 1
        self._base_row, self._base_column = height, width
        self._centre = self._base_row * self._row_length + self._base_column
        self.home_direction = home_direction
        self.n_targets = VISIT_TARGETS + (HOME_TARGETS if home_direction else 0)
        moves = np.zeros((int(venv.action_space.n), 2), dtype=np.int64)  # a pick stays put
        moves[: len(MOVES)] = MOVES
        self._moves = moves
        self._step_offsets = moves[:, 0] * self._row_length + moves[:, 1]
        self._target_offsets = np.append(self._step_offsets[: len(MOVES)], 0)
        self._radius = space.shape[0] // 2
        self._rows = np.arange(venv.num_envs)
        self._visited = np.zeros((venv.num_envs, (2 * height + 1) * self._row_length), dtype=bool)
        self._position = np.full(venv.num_envs, self._centre, dtype=np.int64)
        self._last_obs = np.zeros((venv.num_envs, *space.shape), dtype=space.dtype)
        self._targets = np.zeros((venv.num_envs, self.n_targets), dtype=np.float32)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._visited[:] = False
        self._position[:] = self._centre
        self._last_obs = np.asarray(obs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)  # first: bad actions must not move the reckoning
        actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)
        here = self._position
        stood = self._visited[self._rows[:, None], here[:, None] + self._target_offsets]
        if self.home_direction:
            rows = here // self._row_length - self._base_row  # offset from the base
            columns = here % self._row_length - self._base_column
            home = np.stack([rows > 0, rows < 0, columns > 0, columns < 0], axis=1)
            stood = np.concatenate([stood, home], axis=1)
        self._targets = stood.astype(np.float32)
        self._visited[self._rows, here] = True
        heading = self._last_obs[
            self._rows, self._radius + self._moves[actions, 0], self._radius + self._moves[actions, 1]
        ]
        blocked = np.all(heading == RED, axis=-1)
        self._position = np.where(blocked, here, here + self._step_offsets[actions])

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            info["auxiliary_target"] = self._targets[i]
        finished = np.flatnonzero(dones)
        self._visited[finished] = False  # the next episode starts on the base
        self._position[finished] = self._centre
        self._last_obs = np.asarray(obs)
        return obs, rewards, dones, infos
