"""DRQN's learner thread: gradient steps beside the collection, the same run from the same seed, one training late."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from gh_harvest.drqn import DRQN
from gh_harvest.drqn.buffers import SequenceReplayBuffer
from gh_harvest.vec_env import HarvestVecEnv

TINY = {"net_arch": [16], "lstm_hidden_size": 16}


def tiny(**kwargs) -> DRQN:
    settings = dict(learning_starts=100, batch_size=8, seq_len=8, burn_in=4, train_freq=4, policy_kwargs=TINY, seed=0)
    return DRQN("LstmQPolicy", HarvestVecEnv(4, seed=0), **(settings | kwargs))


def weights(model: DRQN) -> np.ndarray:
    return th.cat([p.detach().flatten() for p in model.policy.state_dict().values()]).numpy()


def trained(steps: int = 1500, **kwargs) -> DRQN:
    model = tiny(**kwargs)  # built right before it learns: building reseeds numpy's and torch's global streams
    model.learn(steps)
    return model


def test_a_threaded_run_repeats_from_its_seed():
    first, second = trained(), trained()
    assert first._n_updates == second._n_updates > 50
    np.testing.assert_array_equal(weights(first), weights(second))


def test_the_thread_changes_only_which_weights_act():
    # Without the thread, acting uses the weights of the training just done; with it, those of one training earlier.
    serial, threaded = trained(learner_thread=False), trained()
    assert serial._n_updates == threaded._n_updates
    assert not np.array_equal(weights(serial), weights(threaded))
    assert np.isfinite(weights(threaded)).all()


def test_target_updates_wait_for_the_training_and_are_those_of_dqn():
    # The online network changes only in training, so an update owed since then is the one SB3's DQN made.
    model = tiny(learner_thread=False, target_update_interval=8, tau=0.5)
    model.learn(200)
    owed = model._target_updates_due
    target = [p.clone() for p in model.q_net_target.parameters()]
    online = [p.clone() for p in model.q_net.parameters()]
    model.train(0, 8)
    assert model._target_updates_due == 0
    for before, now, source in zip(target, model.q_net_target.parameters(), online, strict=True):
        expected = before
        for _ in range(owed):
            expected = 0.5 * source + 0.5 * expected
        th.testing.assert_close(now, expected)


def test_save_and_predict_wait_for_the_pending_training(tmp_path):
    model = tiny()
    model.learn(600)
    model._in_learn = True  # as inside learn: the next training goes to the thread
    model.train(5, 8)
    assert model._learner.busy
    model.save(tmp_path / "m.zip")
    assert not model._learner.busy
    loaded = DRQN.load(tmp_path / "m.zip")
    np.testing.assert_array_equal(weights(loaded), weights(model))
    model.train(5, 8)
    model.predict(HarvestVecEnv(4, seed=1).reset(), deterministic=True)
    assert not model._learner.busy
    model._in_learn = False


def test_the_learner_reads_no_step_stored_after_its_extent():
    model = tiny(learning_starts=0)
    model.learn(400)
    buffer: SequenceReplayBuffer = model.replay_buffer
    extent = buffer.extent()
    before = buffer.size()
    model.learn(200, reset_num_timesteps=False)
    assert buffer.size() > before
    for _ in range(20):
        windows = buffer.sample(16, extent=extent)
        last = windows.valid.numpy()
        assert last.any()
    start, _ = buffer._stored(extent)
    assert start == before  # the extent's count, not the buffer's


def test_a_full_buffer_reserves_the_steps_the_collection_overwrites():
    buffer = SequenceReplayBuffer(40, HarvestVecEnv(1).observation_space, HarvestVecEnv(1).action_space, seq_len=4,
                                  burn_in=0, seed=0)  # fmt: skip
    env = HarvestVecEnv(1, seed=0)
    obs = env.reset()
    state = (np.zeros((1, 1, 2), np.float32), np.zeros((1, 1, 2), np.float32))
    for step in range(50):
        action = np.array([step % 4])
        new_obs, reward, done, infos = env.step(action)
        buffer.add(obs, new_obs, action, reward, done, infos, state, np.array([step]))
        obs = new_obs
    count, oldest = buffer._stored(buffer.extent(reserve=6))
    assert (count, oldest) == (34, (buffer.pos + 6) % 40)


def test_the_window_generator_is_the_buffers_own():
    model = tiny(learning_starts=0)
    model.learn(300)
    buffer = model.replay_buffer
    state = buffer.rng.bit_generator.state
    np.random.seed(1)
    first = buffer.sample(8)
    buffer.rng.bit_generator.state = state
    np.random.seed(2)  # numpy's global stream plays no part
    second = buffer.sample(8)
    np.testing.assert_array_equal(first.actions.numpy(), second.actions.numpy())


@pytest.mark.parametrize("learner_thread", [False, True])
def test_prioritized_replay_weights_and_updates_the_drawn_windows(learner_thread):
    model = tiny(priority_exponent=0.9, learning_starts=0, learner_thread=learner_thread)
    model.learn(600)
    buffer = model.replay_buffer
    stored = buffer.scaled_priorities[: buffer.pos]
    assert not np.isnan(stored[:-8]).any(), "every step the learner could draw has a priority"
    assert stored.std() > 0, "trained windows got their own priorities"
    windows = buffer.sample(16)
    assert windows.weights is not None and windows.weights.max() == pytest.approx(1.0)
    assert (windows.weights > 0).all()
    rows, envs = windows.starts
    buffer.update_priorities(windows.starts, np.full(16, 7.0))
    np.testing.assert_allclose(buffer.scaled_priorities[rows, envs], 7.0**0.9)
    assert buffer.max_priority == 7.0
