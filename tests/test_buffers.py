"""SequenceReplayBuffer: windows stay inside one episode and behind the write pointer; masks and states are right."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from gh_harvest.drqn.buffers import SequenceReplayBuffer

OBS_SPACE = spaces.Box(-1e9, 1e9, (3,), np.float32)  # each observation is (env, episode id, global time)
ACTION_SPACE = spaces.Discrete(4)
HIDDEN = 5


def fill(buffer: SequenceReplayBuffer, n_steps: int, episode_lengths: list[list[int]], seed: int = 0) -> None:
    """Write ``n_steps`` steps per env; env i's episodes have the lengths cycled from ``episode_lengths[i]``.

    Each stored state is (env, episode id, global time) spread over the hidden units, so a sampled window's state
    can be traced back to the step it came from. Every third episode is truncated, the others terminate.
    """
    n_envs = buffer.n_envs
    episode = np.zeros(n_envs, dtype=int)
    step = np.zeros(n_envs, dtype=int)
    length_index = np.zeros(n_envs, dtype=int)
    rng = np.random.default_rng(seed)
    for t in range(n_steps):
        envs = np.arange(n_envs)
        obs = np.stack([envs, episode, np.full(n_envs, t)], axis=1).astype(np.float32)
        length = np.array([episode_lengths[i][length_index[i] % len(episode_lengths[i])] for i in envs])
        done = step + 1 >= length
        next_obs = obs.copy()
        next_obs[:, 2] += 1
        next_obs[done, 2] = -(t + 1)  # the terminal observation, distinguishable from the next episode's first
        infos = [{"TimeLimit.truncated": bool(done[i] and episode[i] % 3 == 2)} for i in envs]
        state = np.broadcast_to(obs[None, :, :1], (1, n_envs, HIDDEN)).copy()
        state[0, :, 1:4] = obs
        buffer.add(obs, next_obs, rng.integers(0, 4, n_envs), np.full(n_envs, float(t)), done, infos,
                   state=(state, -state), episode_step=step.copy())  # fmt: skip
        step = np.where(done, 0, step + 1)
        length_index += done
        episode += done


def check_windows(buffer: SequenceReplayBuffer, newest_time: int, oldest_time: int, batch: int = 256) -> None:
    data = buffer.sample(batch)
    window = buffer.window
    obs = data.observations.numpy()  # (window + 1, batch, 3)
    valid = data.valid.numpy()
    assert obs.shape == (window + 1, batch, 3) and valid.shape == (window, batch)
    assert valid[0].all(), "a window's first step is always a stored step"
    for b in range(batch):
        n_valid = int(valid[:, b].sum())
        assert valid[:n_valid, b].all(), "valid steps are a prefix of the window"
        env, episode, time = obs[0, b]
        # Inside an episode each next observation is the following step's observation.
        assert (obs[1:n_valid, b, 1] == episode).all() and (obs[1:n_valid, b, 0] == env).all()
        assert (obs[1:n_valid, b, 2] == time + np.arange(1, n_valid)).all()
        assert time >= oldest_time and time + n_valid - 1 <= newest_time, "never across the write pointer"
        ends = data.episode_end.numpy()[:n_valid, b]
        assert not ends[:-1].any(), "an episode end can only be the last valid step"
        if n_valid < window and time + n_valid - 1 < newest_time:
            assert ends[-1], "a window stops early only at an episode end or at the newest step"
        if ends[-1]:
            assert obs[n_valid, b, 2] == -(time + n_valid), "the last step's next observation is the terminal one"
        # The stored state is the one written with the window's first step.
        h, c = data.state[0].numpy()[0, b], data.state[1].numpy()[0, b]
        assert (h[1:4] == obs[0, b]).all() and (c == -h).all()
        rewards = data.rewards.numpy()[:n_valid, b]
        assert (rewards == time + np.arange(n_valid)).all()


@pytest.mark.parametrize("n_envs", [1, 3])
def test_windows_stay_in_one_episode_before_the_buffer_wraps(n_envs):
    buffer = SequenceReplayBuffer(1000 * n_envs, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=n_envs, seq_len=8,
                                  burn_in=4)  # fmt: skip
    fill(buffer, 300, [[5, 17, 3, 40], [1, 9], [12]][:n_envs])
    check_windows(buffer, newest_time=299, oldest_time=0)


@pytest.mark.parametrize("n_envs", [1, 2])
def test_windows_never_cross_the_write_pointer_after_wrapping(n_envs):
    buffer = SequenceReplayBuffer(50 * n_envs, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=n_envs, seq_len=10,
                                  burn_in=5)  # fmt: skip
    fill(buffer, 137, [[200], [33, 7]][:n_envs])  # env 0: one long episode, so windows run into the pointer
    assert buffer.full and buffer.pos == 137 % 50
    check_windows(buffer, newest_time=136, oldest_time=137 - 50)


def test_loss_mask_covers_the_trained_steps_after_the_burn_in():
    buffer = SequenceReplayBuffer(400, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=1, seq_len=6, burn_in=3)
    fill(buffer, 400, [[50]])
    for _ in range(20):
        data = buffer.sample(64)
        mask, valid = data.loss_mask.numpy(), data.valid.numpy()
        obs = data.observations.numpy()
        assert not (mask.astype(bool) & ~valid).any(), "only valid steps are trained"
        assert (mask.sum(axis=0) >= 1).all(), "every window trains at least its training start"
        for b in range(64):
            first_step_in_episode = int(obs[0, b, 2]) % 50
            trained = np.flatnonzero(mask[:, b])
            # The burn-in is shortened only by the episode's start (where the zero state is exact).
            assert trained[0] == 3 or (trained[0] < 3 and first_step_in_episode == 0)
            assert len(trained) <= 6 and (np.diff(trained) == 1).all()


def test_termination_and_truncation_flags():
    buffer = SequenceReplayBuffer(200, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=1, seq_len=4, burn_in=0)
    fill(buffer, 40, [[4]])  # episodes 0..9; episodes 2, 5, 8 are truncated
    ends = np.flatnonzero(buffer.episode_end[:40, 0])
    assert list(ends) == [3, 7, 11, 15, 19, 23, 27, 31, 35, 39]
    truncated_ends = [11, 23, 35]
    assert not buffer.terminated[truncated_ends, 0].any()
    assert buffer.terminated[[e for e in ends if e not in truncated_ends], 0].all()


def test_episode_windows_open_at_episode_starts_from_the_zero_state():
    buffer = SequenceReplayBuffer(500, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=2, seq_len=30,
                                  episode_windows=True)  # fmt: skip
    fill(buffer, 250, [[7, 30, 2], [25]])
    data = buffer.sample(128)
    first_times = data.observations.numpy()[0, :, 2]
    starts = {(e, t) for e in range(2) for t in range(250) if buffer.episode_step[t, e] == 0}
    envs = data.observations.numpy()[0, :, 0]
    assert all((int(e), int(t)) in starts for e, t in zip(envs, first_times, strict=True))
    assert (data.loss_mask.numpy() == data.valid.numpy()).all(), "no burn-in: every valid step is trained"
    check_windows(buffer, newest_time=249, oldest_time=0)


@pytest.mark.parametrize("full", [False, True])
def test_balanced_sampling_trains_each_episode_equally_often(full):
    # Env 0 alternates 5- and 45-step episodes: by steps the long ones would get 9x the training starts.
    buffer = SequenceReplayBuffer(200 if full else 1000, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=1, seq_len=4,
                                  burn_in=2, balance_episodes=True)  # fmt: skip
    fill(buffer, 430, [[5, 45]])
    check_windows(buffer, newest_time=429, oldest_time=230 if full else 0)
    data = buffer.sample(20_000)
    mask = data.loss_mask.numpy()
    obs = data.observations.numpy()
    train_row = mask.argmax(axis=0)
    start_time = obs[0, np.arange(mask.shape[1]), 2] + train_row
    in_short = (start_time % 50) < 5
    assert in_short.mean() == pytest.approx(0.5, abs=0.03)
    # Within an episode the training start is uniform: the short episodes' 5 steps share their half evenly.
    counts = np.bincount((start_time[in_short] % 50).astype(int), minlength=5)
    assert counts.min() > 0.8 * counts.max()


def test_action_counts_are_the_earlier_actions_of_the_same_episode():
    buffer = SequenceReplayBuffer(600, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=2, seq_len=10, burn_in=3)
    fill(buffer, 300, [[5, 17, 3, 40], [1, 9]])
    for env in range(2):
        expected = np.zeros(4)
        for t in range(300):
            if buffer.episode_step[t, env] == 0:
                expected[:] = 0
            np.testing.assert_array_equal(buffer.action_counts[t, env], expected)
            expected[buffer.actions[t, env]] += 1
    data = buffer.sample(64)
    rows = data.action_counts.numpy()  # (window, batch, 4)
    valid = data.valid.numpy()
    actions = data.actions.numpy()
    for b in range(64):
        for j in range(1, int(valid[:, b].sum())):
            np.testing.assert_array_equal(rows[j, b] - rows[j - 1, b], np.eye(4)[actions[j - 1, b]])


def test_sampling_an_empty_buffer_is_a_clear_error():
    buffer = SequenceReplayBuffer(10, OBS_SPACE, ACTION_SPACE, device="cpu")
    with pytest.raises(RuntimeError, match="empty"):
        buffer.sample(4)
