"""``SequenceReplayBuffer``: stores transitions with the LSTM state that acted on them, samples windows of them."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer
from stable_baselines3.common.vec_env import VecNormalize


class Extent(NamedTuple):
    """What ``sample`` may read: the write pointer and fullness at a moment, less ``reserve`` oldest steps per env.

    A learner sampling while collection goes on reads a frozen extent, and reserves the steps the collector
    will overwrite meanwhile (the oldest ones, once the buffer is full).
    """

    pos: int
    full: bool
    reserve: int = 0


class SequenceSamples(NamedTuple):
    """A batch of ``batch`` windows of ``window = burn_in + seq_len`` steps, time first.

    ``observations`` has ``window + 1`` rows: the window's first observation, then each step's next
    observation (inside an episode that is the following step's observation; at the episode's end it is
    the terminal observation, so a truncated last step bootstraps from the right state). Rows after
    ``valid`` turns False belong to another episode or to unwritten memory: they never reach the loss.
    """

    observations: th.Tensor  # (window + 1, batch, *obs_shape), raw dtype
    actions: th.Tensor  # (window, batch) int64
    rewards: th.Tensor  # (window, batch) float32
    terminated: th.Tensor  # (window, batch) float32: no bootstrap
    episode_end: th.Tensor  # (window, batch) bool: terminated or truncated
    valid: th.Tensor  # (window, batch) bool: in the window's episode
    loss_mask: th.Tensor  # (window, batch) float32: valid, after burn-in
    state: tuple[th.Tensor, th.Tensor]  # (h, c), each (n_layers, batch, hidden)
    action_counts: th.Tensor  # (window, batch, n_actions): counts so far
    auxiliary_targets: th.Tensor | None = None  # (window, batch, k)
    weights: th.Tensor | None = None  # (batch,); None: uniform replay
    starts: tuple[np.ndarray, np.ndarray] | None = None  # (physical step, env) of each training start


def tensor_of(x: np.ndarray, device: th.device | str) -> th.Tensor:
    """A float32 tensor of ``x`` on ``device``."""
    return th.as_tensor(np.asarray(x, dtype=np.float32), device=device)


class SequenceReplayBuffer(BaseBuffer):
    """A circular replay memory per env, sampled as fixed-length windows for a recurrent Q-network.

    Each stored step keeps the recurrent state that chose its action (zero at an episode's start) and its
    index within the episode. Two ways to cut windows:

    * ``episode_windows=False`` (R2D2): a training start is drawn uniformly over all stored steps; the window
      opens up to ``burn_in`` steps earlier (never before the episode's start) from the stored state there, and
      only the ``seq_len`` steps from the training start on are trained; the burn-in only refreshes the state (the
      loss of the trained steps still back-propagates through it: the window is one LSTM call).
    * ``episode_windows=True``: windows open at an episode's first step, from the zero state, and cover
      ``seq_len`` steps (set it to the episode limit to cover whole episodes).

    A window stops at its episode's last step and at the newest stored step (the write pointer), so it never
    mixes two episodes nor reads overwritten memory.

    :param buffer_size: total transitions kept, over all envs.
    :param observation_space: observation space.
    :param action_space: ``Discrete`` action space.
    :param device: torch device of the samples.
    :param n_envs: number of parallel envs writing to the buffer.
    :param seq_len: trained steps per window.
    :param burn_in: steps before the trained part that only warm up the stored state.
    :param episode_windows: cut windows at episode starts instead of anywhere.
    :param balance_episodes: draw a stored episode uniformly, then a training start uniformly within it, so a
        200-step episode is trained on as often as a 20-step one (instead of ten times as often).
    :param auxiliary_targets: entries of each step's ``info["auxiliary_target"]`` to store (0: none stored).
    :param optimize_memory_usage: unsupported (accepted for SB3's constructor call); must be False.
    :param priority_exponent: prioritized replay (R2D2's): a training start is drawn with probability proportional
        to its priority to this power (0: uniformly); a new step's priority is the highest of the last update, and
        ``update_priorities`` sets the priorities of the windows just trained on.
    :param importance_exponent: the importance-sampling exponent of prioritized draws' loss weights (1: unbiased).
    :param seed: seed of the buffer's own generator of windows (``rng``), apart from numpy's global one, so
        sampling on a learner thread draws the same windows however the threads interleave.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        seq_len: int = 40,
        burn_in: int = 20,
        episode_windows: bool = False,
        balance_episodes: bool = False,
        auxiliary_targets: int = 0,
        optimize_memory_usage: bool = False,
        priority_exponent: float = 0.0,
        importance_exponent: float = 0.6,
        seed: int | None = None,
    ):
        super().__init__(buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = max(buffer_size // n_envs, 1)  # per env, as SB3's ReplayBuffer
        if optimize_memory_usage:
            raise ValueError("SequenceReplayBuffer keeps next observations anyway; use optimize_memory_usage=False")
        if seq_len < 1 or burn_in < 0:
            raise ValueError(f"seq_len must be >= 1 and burn_in >= 0, got seq_len={seq_len}, burn_in={burn_in}")
        self.seq_len = seq_len
        self.burn_in = 0 if episode_windows else burn_in
        self.episode_windows = episode_windows
        self.balance_episodes = balance_episodes
        self.rng = np.random.default_rng(seed)
        if priority_exponent and (episode_windows or balance_episodes):
            raise ValueError(
                "prioritized replay draws training starts anywhere: not with episode_windows or balance_episodes"
            )
        self.priority_exponent = priority_exponent
        self.importance_exponent = importance_exponent
        self.max_priority = 1.0
        shape = (self.buffer_size, self.n_envs)
        self.observations = np.zeros((*shape, *self.obs_shape), dtype=observation_space.dtype)
        self.next_observations = np.zeros_like(self.observations)
        self.actions = np.zeros(shape, dtype=np.int64)
        self.rewards = np.zeros(shape, dtype=np.float32)
        self.terminated = np.zeros(shape, dtype=bool)
        self.episode_end = np.zeros(shape, dtype=bool)
        self.episode_step = np.zeros(shape, dtype=np.int64)
        # Targets of DRQN's action-count loss
        self.n_actions = int(action_space.n)  # type: ignore[attr-defined]
        self.action_counts = np.zeros((*shape, self.n_actions), dtype=np.float32)
        self._running_counts = np.zeros((self.n_envs, self.n_actions), dtype=np.float32)
        self.auxiliary_targets = np.zeros((*shape, auxiliary_targets), dtype=np.float32) if auxiliary_targets else None
        # NaN: not yet drawn (then max_priority)
        self.scaled_priorities = np.full(shape, np.nan, dtype=np.float64) if priority_exponent else None
        # Sized by the first state stored
        self.hidden: np.ndarray | None = None
        self.cell: np.ndarray | None = None

    @property
    def window(self) -> int:
        """Steps per sampled window: burn-in plus trained steps."""
        return self.burn_in + self.seq_len

    def add(  # type: ignore[override]
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
        state: tuple[np.ndarray, np.ndarray],
        episode_step: np.ndarray,
    ) -> None:
        """Store one step of every env.

        :param state: (h, c), each (n_layers, n_envs, hidden): the state that chose ``action``.
        :param episode_step: index of this step within its episode, per env (0 at the first step).
        """
        h, c = (np.asarray(s, dtype=np.float32).transpose(1, 0, 2) for s in state)
        if self.hidden is None:
            self.hidden = np.zeros((self.buffer_size, *h.shape), dtype=np.float32)
            self.cell = np.zeros_like(self.hidden)
        assert self.cell is not None
        timeout = np.array([info.get("TimeLimit.truncated", False) for info in infos], dtype=bool)
        done = np.asarray(done, dtype=bool).reshape(self.n_envs)
        p = self.pos
        self.observations[p] = np.asarray(obs).reshape(self.n_envs, *self.obs_shape)
        self.next_observations[p] = np.asarray(next_obs).reshape(self.n_envs, *self.obs_shape)
        self.actions[p] = np.asarray(action).reshape(self.n_envs)
        self.rewards[p] = np.asarray(reward).reshape(self.n_envs)
        self.terminated[p] = done & ~timeout
        self.episode_end[p] = done
        self.episode_step[p] = episode_step
        if self.scaled_priorities is not None:
            self.scaled_priorities[p] = np.nan
        self.hidden[p] = h
        self.cell[p] = c
        self._running_counts[np.asarray(episode_step).reshape(self.n_envs) == 0] = 0.0
        self.action_counts[p] = self._running_counts
        self._running_counts[np.arange(self.n_envs), self.actions[p]] += 1.0
        if self.auxiliary_targets is not None:
            try:
                self.auxiliary_targets[p] = [info["auxiliary_target"] for info in infos]
            except KeyError:
                raise ValueError(
                    "auxiliary targets are stored but a step's info has no 'auxiliary_target' "
                    "(gh_harvest.visits.VecVisitTargets provides them)"
                ) from None
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def truncate_last_steps(self) -> None:
        """End every env's newest episode at its newest stored step, as a truncation (it bootstraps).

        Called when collection restarts from a fresh ``env.reset()`` (a new ``learn`` or a loaded buffer), so the
        next stored steps, of new episodes, are never read as a continuation of the old ones.
        """
        if self.size() > 0:
            newest = (self.pos - 1) % self.buffer_size
            self.episode_end[newest] = True

    def extent(self, reserve: int = 0) -> Extent:
        """The steps stored now, for a later ``sample``; ``reserve``: steps per env about to be overwritten."""
        return Extent(self.pos, self.full, reserve if self.full else 0)

    def _stored(self, extent: Extent | None) -> tuple[int, int]:
        """How many steps per env ``extent`` (None: now) holds, and the physical index of its oldest."""
        pos, full, reserve = extent or self.extent()
        if not full:
            return pos, 0
        return self.buffer_size - reserve, (pos + reserve) % self.buffer_size

    def _window_starts(self, batch_size: int, count: int, oldest: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per window: env, logical index (0 = oldest stored step) of its first step, and of its first trained step."""
        rng = self.rng
        if self.episode_windows:
            # Only episodes whose start is still stored
            starts = np.flatnonzero(np.roll(self.episode_step[:count], -oldest, axis=0).ravel() == 0)
            if len(starts) == 0:
                raise self._no_episode_start()
            pick = starts[rng.integers(0, len(starts), size=batch_size)]
            first, env = np.divmod(pick, self.n_envs)
            return env, first, first
        if self.balance_episodes:
            env, episode_start, length = self._episode_spans(count, oldest)
            pick = rng.integers(0, len(env), size=batch_size)
            env, episode_start = env[pick], episode_start[pick]
            train_start = episode_start + (rng.random(batch_size) * length[pick]).astype(np.int64)
            return env, np.maximum(train_start - self.burn_in, episode_start), train_start
        if self.scaled_priorities is not None:
            env, train_start = self._prioritized_starts(batch_size, count, oldest)
        else:
            env = rng.integers(0, self.n_envs, size=batch_size)
            train_start = rng.integers(0, count, size=batch_size)
        steps_into_episode = self.episode_step[(oldest + train_start) % self.buffer_size, env]
        first = np.maximum.reduce([train_start - self.burn_in, train_start - steps_into_episode, np.zeros_like(env)])
        return env, first, train_start

    def _prioritized_starts(self, batch_size: int, count: int, oldest: int) -> tuple[np.ndarray, np.ndarray]:
        """Envs and logical training starts drawn by priority (``priority_exponent``); keeps their probabilities."""
        assert self.scaled_priorities is not None
        rows = (oldest + np.arange(count)) % self.buffer_size
        scaled = self.scaled_priorities[rows]
        unset = np.isnan(scaled)
        if unset.any():  # steps stored since the last draw
            scaled[unset] = self.max_priority**self.priority_exponent
            self.scaled_priorities[rows] = scaled
        cumulative = np.cumsum(scaled.ravel())
        picks = np.searchsorted(cumulative, self.rng.random(batch_size) * cumulative[-1], side="right")
        picks = np.minimum(picks, cumulative.size - 1)  # a draw of exactly the total
        self._draw_probability = scaled.ravel()[picks] / cumulative[-1]
        self._draw_population = cumulative.size
        train_start, env = np.divmod(picks, self.n_envs)
        return env, train_start

    def update_priorities(self, starts: tuple[np.ndarray, np.ndarray], priorities: np.ndarray) -> None:
        """Set the priorities of training starts ``(physical step, env)`` (those of a sample's ``starts``)."""
        assert self.scaled_priorities is not None
        priorities = np.maximum(np.asarray(priorities, dtype=np.float64), 1e-6)
        self.scaled_priorities[starts] = priorities**self.priority_exponent
        self.max_priority = float(priorities.max())  # latest batch's, so an outlier fades

    def _no_episode_start(self) -> RuntimeError:
        """The error for sampling whole episodes from a buffer that holds no episode's first step."""
        if self.full:  # every start overwritten
            return RuntimeError(
                f"the replay buffer keeps {self.buffer_size} steps per env, too few to hold an episode's start; "
                "raise buffer_size"
            )
        return RuntimeError("the replay buffer holds no episode start yet; raise learning_starts")

    def _episode_spans(self, count: int, oldest: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every stored episode whose first step is still stored: its env, logical start and stored length."""
        steps = np.roll(self.episode_step[:count], -oldest, axis=0)
        ends = np.roll(self.episode_end[:count], -oldest, axis=0)
        ends[-1] = True  # close unfinished episodes
        envs, starts, lengths = [], [], []
        for env in range(self.n_envs):
            first = np.flatnonzero(steps[:, env] == 0)
            last = np.flatnonzero(ends[:, env])
            last = last[np.searchsorted(last, first)]  # each episode's end
            envs.append(np.full(len(first), env))
            starts.append(first)
            lengths.append(last - first + 1)
        if not sum(len(x) for x in starts):
            raise self._no_episode_start()
        return np.concatenate(envs), np.concatenate(starts), np.concatenate(lengths)

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> SequenceSamples:  # type: ignore[override]
        raise NotImplementedError("SequenceReplayBuffer samples windows, not single steps: use sample()")

    def sample(  # type: ignore[override]
        self, batch_size: int, env: VecNormalize | None = None, extent: Extent | None = None
    ) -> SequenceSamples:
        """``batch_size`` windows, drawn as ``_window_starts`` does (the class docstring says where they open).

        :param env: the ``VecNormalize`` that collected the steps, if any: the stored original observations and
            rewards come out normalized by its current statistics, as SB3's ``ReplayBuffer`` does.
        :param extent: read only these steps (``extent()``'s), not those stored since; None: all stored now.
        """
        count, oldest = self._stored(extent)
        if count <= 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        assert self.hidden is not None and self.cell is not None
        env_idx, first, train_start = self._window_starts(batch_size, count, oldest)
        offsets = np.arange(self.window)
        logical = first[:, None] + offsets[None, :]  # (batch, window)
        physical = (oldest + logical) % self.buffer_size
        envs = env_idx[:, None]
        stored = logical < count
        episode_end = self.episode_end[physical, envs] & stored
        # Valid until an earlier step ends the episode
        ended_before = np.cumsum(episode_end, axis=1) - episode_end
        valid = stored & (ended_before == 0)
        trained = (logical >= train_start[:, None]) & (logical < train_start[:, None] + self.seq_len)
        weights = starts = None
        if self.scaled_priorities is not None:
            weights = (self._draw_population * self._draw_probability) ** -self.importance_exponent
            weights = tensor_of(weights / weights.max(), self.device)
            starts = ((oldest + train_start) % self.buffer_size, env_idx)

        # Transposed indices gather time first, for the LSTM
        steps, step_envs = physical.T, env_idx[None, :]
        first_obs = self.observations[physical[:, 0], env_idx][None]
        observations = self._normalize_obs(np.concatenate([first_obs, self.next_observations[steps, step_envs]]), env)
        state = (self.hidden[physical[:, 0], env_idx], self.cell[physical[:, 0], env_idx])  # (batch, layers, hidden)

        def tensor(x: np.ndarray) -> th.Tensor:
            return th.as_tensor(x, device=self.device)

        def batch_second(x: np.ndarray) -> th.Tensor:
            # (batch, X, ...) -> (X, batch, ...)
            return tensor(np.ascontiguousarray(np.swapaxes(x, 0, 1)))

        return SequenceSamples(
            observations=tensor(observations),
            actions=tensor(self.actions[steps, step_envs]),
            rewards=tensor(self._normalize_reward(self.rewards[steps, step_envs], env).astype(np.float32, copy=False)),
            terminated=tensor(self.terminated[steps, step_envs].astype(np.float32)),
            episode_end=batch_second(episode_end),
            valid=batch_second(valid),
            loss_mask=batch_second((valid & trained).astype(np.float32)),
            state=(batch_second(state[0]), batch_second(state[1])),
            action_counts=tensor(self.action_counts[steps, step_envs]),
            auxiliary_targets=None
            if self.auxiliary_targets is None
            else tensor(self.auxiliary_targets[steps, step_envs]),
            weights=weights,
            starts=starts,
        )
