"""DRQN: the SB3 algorithm API, the recurrent state in collection, targets, exploration, logging, and memory."""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.save_util import save_to_pkl
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from gh_harvest import HarvestEnv
from gh_harvest.drqn import DRQN
from gh_harvest.drqn.buffers import SequenceSamples
from gh_harvest.drqn.drqn import greedy_accuracy, next_state_values
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.visits import VecVisitTargets
from gh_harvest.wrappers import VecPreviousActionReward

TINY = {"net_arch": [16], "lstm_hidden_size": 16}


class CueEnv(gym.Env):
    """A memory task: a cue bit shown at the first step must be reported at the last, after blank steps.

    The last step's observation is the same whatever the cue, so a memoryless policy scores 0 on average
    (+1 right, -1 wrong); only a policy that remembers the cue scores 1.
    """

    observation_space = spaces.Box(0.0, 1.0, (3,), np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self, delay: int = 3):
        self.delay = delay

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cue, self.t = int(self.np_random.integers(2)), 0
        return np.array([1.0, self.cue, 0.0], np.float32), {}

    def step(self, action):
        self.t += 1
        if self.t <= self.delay:
            query = self.t == self.delay
            return np.array([0.0, 0.0, float(query)], np.float32), 0.0, False, False, {}
        reward = 1.0 if int(action) == self.cue else -1.0
        return np.zeros(3, np.float32), reward, True, False, {"is_success": reward > 0}


def small_drqn(env, **kwargs) -> DRQN:
    settings = dict(learning_starts=100, batch_size=8, seq_len=8, burn_in=4, train_freq=4, policy_kwargs=TINY, seed=0)
    return DRQN("LstmQPolicy", env, **(settings | kwargs))


def test_cue_env_defeats_memoryless_policies():
    env = CueEnv()
    last = set()
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        for _ in range(env.delay):
            obs, *_ = env.step(0)
        last.add((tuple(obs), env.cue))
    assert {cue for _, cue in last} == {0, 1} and len({obs for obs, _ in last}) == 1


@pytest.mark.parametrize("policy", ["LstmQPolicy", "GruQPolicy"])
def test_drqn_learns_to_remember_a_cue(policy):
    env = DummyVecEnv([CueEnv for _ in range(4)])
    model = DRQN(policy, env, learning_rate=3e-3, learning_starts=200, batch_size=32, seq_len=4,
                 episode_windows=True, train_freq=1, target_update_interval=200, exploration_fraction=0.6,
                 policy_kwargs=TINY, seed=0)  # fmt: skip
    model.learn(6000)
    mean_reward, _ = evaluate_policy(model, DummyVecEnv([CueEnv]), n_eval_episodes=100, deterministic=True)
    assert mean_reward >= 0.9, f"a memoryless policy averages 0; DRQN got {mean_reward}"


def test_predict_api_and_state_shapes():
    model = small_drqn(HarvestVecEnv(3, seed=0))
    venv = HarvestVecEnv(3, seed=5)
    obs = venv.reset()
    actions, state = model.predict(obs, deterministic=True)
    assert actions.shape == (3,) and len(state) == 2
    assert all(s.shape == (1, 3, 16) for s in state)
    again, next_state = model.predict(obs, state=state, episode_start=np.zeros(3, bool), deterministic=True)
    assert not np.allclose(next_state[0], state[0]), "the state advances"
    # episode_start zeroes the state: same as starting from no state at all.
    fresh, fresh_state = model.predict(obs, state=state, episode_start=np.ones(3, bool), deterministic=True)
    np.testing.assert_array_equal(fresh, actions)
    np.testing.assert_allclose(fresh_state[0], state[0], atol=1e-6)
    # A single unbatched observation gives a single action.
    single, single_state = model.predict(HarvestEnv().reset(seed=1)[0], deterministic=True)
    assert np.shape(single) == () and single_state[0].shape == (1, 1, 16)


def test_collection_stores_the_state_that_acted_even_on_random_steps():
    model = small_drqn(HarvestVecEnv(2, seed=0), learning_starts=10_000)  # every step random
    model.learn(300)
    buffer = model.replay_buffer
    for env in range(2):
        starts = np.flatnonzero(buffer.episode_step[:150, env] == 0)
        first, last = starts[0], starts[1] if len(starts) > 1 else 150
        obs = th.as_tensor(buffer.observations[first:last, env][:, None])
        zero = th.zeros(1, 1, 16)
        with th.no_grad():
            # Run the network over the episode from the zero state: the state before step k is the stored one.
            _, (h, c) = model.q_net(obs[:1], (zero, zero))
            for k in range(1, last - first):
                np.testing.assert_allclose(buffer.hidden[first + k, env], h[:, 0].numpy(), atol=1e-5)
                np.testing.assert_allclose(buffer.cell[first + k, env], c[:, 0].numpy(), atol=1e-5)
                _, (h, c) = model.q_net(obs[k : k + 1], (h, c))
        assert (buffer.hidden[first, env] == 0).all()


def test_n_step_targets_bootstrap_on_truncation_not_on_termination():
    model = small_drqn(HarvestVecEnv(1, seed=0), gamma=0.5, n_steps=2, reward_scale=1.0)  # unscaled arithmetic
    # One window of 4 steps: steps 0-1 end a truncated episode... encoded as two windows (batch 2).
    rewards = th.tensor([[1.0, 1.0], [2.0, 2.0], [4.0, 4.0], [8.0, 8.0]])
    episode_end = th.tensor([[False, False], [True, True], [False, False], [False, False]])
    terminated = th.tensor([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])  # window 0 truncated, window 1 not
    valid = th.tensor([[True, True], [True, True], [False, False], [False, False]])
    data = SequenceSamples(None, None, rewards, terminated, episode_end, valid, valid.float(), None, None)  # type: ignore[arg-type]
    next_values = th.tensor([[10.0, 10.0], [20.0, 20.0], [99.0, 99.0], [99.0, 99.0]])
    targets = model.n_step_targets(data, next_values)
    # Step 0: r0 + g r1 + g^2 V(after step 1) when truncated; no bootstrap when terminated.
    assert targets[0, 0].item() == pytest.approx(1 + 0.5 * 2 + 0.25 * 20)
    assert targets[0, 1].item() == pytest.approx(1 + 0.5 * 2)
    # Step 1 ends the episode: one reward, then bootstrap (truncated) or not.
    assert targets[1, 0].item() == pytest.approx(2 + 0.5 * 20)
    assert targets[1, 1].item() == pytest.approx(2)
    model.n_steps = 1
    targets = model.n_step_targets(data, next_values)
    assert targets[0, 0].item() == pytest.approx(1 + 0.5 * 10)


def test_save_load_gives_identical_deterministic_actions(tmp_path):
    model = small_drqn(HarvestVecEnv(2, seed=0))
    model.learn(600)
    model.save(tmp_path / "model.zip")
    loaded = DRQN.load(tmp_path / "model.zip")
    venv = HarvestVecEnv(4, seed=123)
    obs = venv.reset()
    state_a = state_b = None
    starts = np.ones(4, bool)
    for _ in range(50):
        a, state_a = model.predict(obs, state_a, starts, deterministic=True)
        b, state_b = loaded.predict(obs, state_b, starts, deterministic=True)
        np.testing.assert_array_equal(a, b)
        obs, _, starts, _ = venv.step(a)


def test_epsilon_decays_by_episodes_and_learning_stops_at_total_episodes():
    model = small_drqn(HarvestVecEnv(4, seed=0), exploration_fraction=0.5)
    assert model.epsilon(0.0) == pytest.approx(0.99) and model.epsilon(0.5) == pytest.approx(0.495)
    assert model.epsilon(1.0) == 0.0
    model.exploration_decay = "exponential"
    values = [model.epsilon(p) for p in np.linspace(0, 1, 11)]
    assert values[0] == pytest.approx(0.99) and values[-1] == 0.0 and all(np.diff(values) < 0)
    assert values[5] < 0.495, "exponential decays faster early"
    model.exploration_decay = "linear"
    model.learn(10**7, total_episodes=6)
    assert 6 <= model._episode_num < 6 + 4
    assert model.exploration_rate == 0.0, "half of 6 episodes done: epsilon reached its final value"


def test_learning_rate_schedules_count_episodes_when_training_for_episodes():
    from stable_baselines3.common.utils import LinearSchedule

    # total_timesteps is only an upper bound here: counted in steps the rate would barely fall.
    model = small_drqn(HarvestVecEnv(4, seed=0), learning_rate=LinearSchedule(1e-3, 0.0, 1.0), learning_starts=50)
    rates = []
    model.learn(
        10**7,
        total_episodes=12,
        callback=lambda _locals, _globals: rates.append(model.policy.optimizer.param_groups[0]["lr"]) or True,
    )
    assert 12 <= model._episode_num < 12 + 4
    assert rates[0] == pytest.approx(1e-3, rel=0.05)
    assert model.policy.optimizer.param_groups[0]["lr"] < 1e-3 * 4 / 12, "the rate fell with the episodes done"
    assert all(np.diff(rates) <= 0)


def test_training_per_episode_is_for_a_single_env():
    # SB3 refuses it only once learn() starts; DRQN refuses it when built, before any run directory is written.
    with pytest.raises(ValueError, match="train_freq in episodes needs a single env"):
        small_drqn(HarvestVecEnv(2, seed=0), train_freq=(1, "episode"))
    model = small_drqn(HarvestEnv(max_steps=20), train_freq=(1, "episode"), learning_starts=20)
    model.learn(100)
    assert model._n_updates > 0


def test_logs_the_papers_figures(tmp_path):
    model = small_drqn(HarvestVecEnv(4, seed=0))
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(3000, log_interval=4)
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    for key in ("rollout/ep_rew_mean", "rollout/ep_rew_max", "rollout/ep_rew_min", "rollout/success_rate",
                "rollout/ep_collisions_mean", "rollout/exploration_rate", "train/loss", "train/accuracy"):  # fmt: skip
        assert key in rows[0]
    trained = [row for row in rows if row["train/accuracy"]]
    assert len(trained) >= 2, "rows after the first gradient steps"
    for row in trained:
        low, mean, high = (float(row[f"rollout/ep_rew_{k}"]) for k in ("min", "mean", "max"))
        assert low <= mean <= high and low < high
        assert 0.0 <= float(row["train/accuracy"]) <= 1.0 and float(row["train/loss"]) > 0
        assert 0.0 <= float(row["rollout/success_rate"]) <= 1.0 and float(row["rollout/ep_collisions_mean"]) >= 0
    epsilons = [float(row["rollout/exploration_rate"]) for row in rows]
    assert epsilons == sorted(epsilons, reverse=True) and epsilons[-1] < epsilons[0]


def first_episode_returns(model, env) -> list[float]:
    """Each env's first greedy episode, played on the Q-network with the LSTM state threaded by hand."""
    obs, q_net = env.reset(), model.policy.q_net
    state = tuple(th.zeros(1, env.num_envs, q_net.lstm.hidden_size) for _ in range(2))
    returns, done = np.zeros(env.num_envs), np.zeros(env.num_envs, dtype=bool)
    while not done.all():
        with th.no_grad():
            q_values, state = q_net.step(th.as_tensor(obs), state)
        obs, rewards, dones, _ = env.step(q_values.argmax(dim=1).numpy())
        returns += rewards * ~done
        done |= dones
    return returns.tolist()


def test_callbacks_and_evaluate_policy_with_single_and_batched_envs(tmp_path):
    for n_envs, env in ((1, HarvestEnv()), (3, HarvestVecEnv(3, seed=0))):
        model = small_drqn(env)
        eval_callback = EvalCallback(
            HarvestVecEnv(2, seed=99), n_eval_episodes=2, eval_freq=100, log_path=str(tmp_path / f"eval{n_envs}")
        )
        checkpoints = CheckpointCallback(save_freq=200, save_path=str(tmp_path / f"ckpt{n_envs}"), name_prefix="drqn")
        model.learn(600, callback=[eval_callback, checkpoints])
        # Both count calls, i.e. batched steps: an evaluation every 100 and a checkpoint every 200 of them.
        assert eval_callback.evaluations_timesteps == [100 * n_envs * k for k in range(1, 600 // n_envs // 100 + 1)]
        saved = sorted(path.name for path in (tmp_path / f"ckpt{n_envs}").iterdir())
        assert saved == sorted(f"drqn_{200 * n_envs * k}_steps.zip" for k in range(1, 600 // n_envs // 200 + 1))
        # evaluate_policy carries the recurrent state: its mean is that of the episodes played by hand.
        mean, _ = evaluate_policy(model, HarvestVecEnv(2, seed=7), n_eval_episodes=2)
        assert mean == pytest.approx(np.mean(first_episode_returns(model, HarvestVecEnv(2, seed=7))))


def test_action_count_loss_teaches_the_lstm_to_count_its_actions(tmp_path):
    model = small_drqn(HarvestVecEnv(4, seed=0, max_steps=20), action_count_loss=1.0, learning_starts=800,
                       learning_rate=3e-3)  # fmt: skip
    assert model.policy.action_count_head and model.q_net.count_head is not None
    model.learn(800)
    data = model.replay_buffer.sample(256)  # one fixed batch, judged before and after training
    mask = data.loss_mask.unsqueeze(2)

    def count_error() -> float:
        with th.no_grad():
            features, _ = model.q_net.features(data.observations, data.state)
            predicted = model.q_net.count_head(features[:-1]) / 0.1
        return float(((predicted - data.action_counts).abs() * mask).sum() / mask.sum())  # mean absolute count error

    before = count_error()
    model.learn(8000, reset_num_timesteps=False)
    after = count_error()
    assert after < 0.5 * before, (before, after)
    model.save(tmp_path / "model.zip")
    assert DRQN.load(tmp_path / "model.zip").q_net.count_head is not None


def test_auxiliary_loss_teaches_the_lstm_where_the_robot_has_stood(tmp_path):
    # Where it has been follows from its moves, so it sees its previous action (and reward), as in the presets.
    env = VecPreviousActionReward(VecVisitTargets(HarvestVecEnv(4, seed=0, max_steps=20), (10, 10)))
    model = small_drqn(env, auxiliary_loss=1.0, auxiliary_targets=5, learning_starts=800, learning_rate=3e-3,
                       reward_scale=0.01, policy_kwargs={**TINY, "lstm_only_inputs": 5})  # fmt: skip
    model.learn(800)
    data = model.replay_buffer.sample(256)
    assert data.auxiliary_targets is not None and data.auxiliary_targets.shape == (*data.rewards.shape, 5)
    stood = float(data.auxiliary_targets[data.valid].mean())
    assert 0.05 < stood < 0.95, "both classes occur"

    def wrong_guesses() -> float:
        """Fraction of the trained steps' targets that the head's logits get on the wrong side of 0."""
        with th.no_grad():
            features, _ = model.q_net.features(data.observations, data.state)
            guess = model.q_net.auxiliary_head(features[:-1]) > 0
        wrong = (guess != (data.auxiliary_targets > 0.5)).float().mean(dim=2)
        return float((wrong * data.loss_mask).sum() / data.loss_mask.sum())

    before = wrong_guesses()
    model.learn(8000, reset_num_timesteps=False)
    after = wrong_guesses()
    # Better than at the start, and than the best constant guess (all 0 or all 1).
    assert after < 0.6 * before and after < 0.7 * min(stood, 1 - stood), (before, after, stood)
    assert model.logger.name_to_value["train/auxiliary_loss"] > 0
    model.save(tmp_path / "model.zip")
    assert DRQN.load(tmp_path / "model.zip").q_net.auxiliary_head is not None
    with pytest.raises(ValueError, match="auxiliary_target"):  # an env without the targets
        small_drqn(HarvestVecEnv(2, seed=0), auxiliary_loss=1.0, auxiliary_targets=5).learn(50)


def test_bad_settings_are_clear_errors():
    with pytest.raises(ValueError, match="exploration_decay"):
        DRQN("LstmQPolicy", HarvestEnv(), exploration_decay="cosine")
    with pytest.raises(ValueError, match="n_steps"):
        DRQN("LstmQPolicy", HarvestEnv(), n_steps=0)
    with pytest.raises(ValueError, match="count_head"):
        DRQN("LstmQPolicy", HarvestEnv(), action_count_loss=1.0, policy_kwargs={"action_count_head": False})
    with pytest.raises(ValueError, match="auxiliary_targets"):
        DRQN("LstmQPolicy", HarvestEnv(), auxiliary_loss=1.0)


def test_restarting_collection_never_joins_two_episodes(tmp_path):
    model = small_drqn(HarvestVecEnv(2, seed=0))
    model.learn(200)  # 100 steps per env: their first episodes are still running
    buffer = model.replay_buffer
    newest = buffer.pos - 1
    assert not buffer.episode_end[newest].any()
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    model.learn(200)  # SB3 resets the env: the running episodes end at their last stored step, as truncations
    assert buffer.episode_end[newest].all() and not buffer.terminated[newest].any()
    other = small_drqn(HarvestVecEnv(2, seed=1))
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    assert other.replay_buffer.size() == 100 and other.replay_buffer.episode_end[newest].all()
    other.learn(100, reset_num_timesteps=False)
    # A model that loads a buffer while its own episodes run restarts them too, so they continue none of the buffer's.
    model.load_replay_buffer(tmp_path / "buffer.pkl")
    model.learn(20, reset_num_timesteps=False)
    assert (model.replay_buffer.episode_step[newest + 1] == 0).all()
    save_to_pkl(tmp_path / "wrong.pkl", {"not": "a buffer"})
    with pytest.raises(TypeError, match="SequenceReplayBuffer"):
        other.load_replay_buffer(tmp_path / "wrong.pkl")


def test_replay_comes_out_normalized_as_the_network_acts_with_vec_normalize():
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("CartPole-v1") for _ in range(2)]), gamma=0.99)
    model = small_drqn(venv)
    model.learn(400)
    buffer = model.replay_buffer
    buffer.rng = np.random.default_rng(3)
    raw = buffer.sample(8)
    buffer.rng = np.random.default_rng(3)
    normalized = buffer.sample(8, env=venv)
    np.testing.assert_allclose(normalized.observations.numpy(), venv.normalize_obs(raw.observations.numpy()), rtol=1e-6)
    np.testing.assert_allclose(normalized.rewards.numpy(), venv.normalize_reward(raw.rewards.numpy()), rtol=1e-6)
    seen = []
    sample = buffer.sample
    buffer.sample = lambda batch_size, env=None, extent=None: seen.append(env) or sample(batch_size, env, extent)  # type: ignore[method-assign]
    model.train(1, 8)
    assert seen == [venv], "the learner samples through the VecNormalize that the acting network sees through"


def test_acting_leaves_the_callers_observations_alone():
    model = small_drqn(HarvestVecEnv(2, seed=0))
    obs = HarvestVecEnv(2, seed=1).reset().astype(np.float32)  # uint8 pixels given as floats share their memory
    before = obs.copy()
    model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(obs, before)


def test_load_sets_the_saved_torch_threads(tmp_path):
    small_drqn(HarvestVecEnv(1, seed=0), n_torch_threads=2).save(tmp_path / "two.zip")
    th.set_num_threads(1)
    try:
        DRQN.load(tmp_path / "two.zip")
        assert th.get_num_threads() == 2
        DRQN.load(tmp_path / "two.zip", n_torch_threads=None)  # None leaves the setting alone
        assert th.get_num_threads() == 2
    finally:
        th.set_num_threads(1)


def test_double_q_lets_the_online_network_pick_and_the_target_network_value():
    online = th.tensor([[1.0, 5.0, 2.0], [9.0, 0.0, 1.0]])
    target = th.tensor([[7.0, 3.0, 4.0], [2.0, 8.0, 6.0]])
    assert next_state_values(online, target, double_q=True).tolist() == [3.0, 2.0]  # target at online's argmax
    assert next_state_values(online, target, double_q=False).tolist() == [7.0, 8.0]  # target's own max


def test_accuracy_is_the_agreement_of_predicted_and_target_argmax_on_trained_steps():
    q = th.tensor([[[1.0, 2.0], [3.0, 0.0], [0.0, 1.0], [5.0, 4.0]]])  # (time 1, batch 4, actions 2): argmax 1 0 1 0
    actions = th.tensor([[0, 0, 1, 0]])
    targets = th.tensor([[1.5, 2.0, 0.5, 9.0]])
    # Target vectors: [1.5, 2] -> 1 (hit), [2, 0] -> 0 (hit), [0, 0.5] -> 1 (hit), [9, 4] -> 0 (hit) ...
    assert greedy_accuracy(q, actions, targets, th.ones(1, 4)) == 1.0
    # ... and a TD target that lifts the taken action over the greedy one is a miss: [3, 2] against argmax 1.
    targets[0, 0] = 3.0
    assert greedy_accuracy(q, actions, targets, th.ones(1, 4)) == 0.75
    assert greedy_accuracy(q, actions, targets, th.tensor([[0.0, 1.0, 1.0, 0.0]])) == 1.0  # masked steps do not count


def test_exploring_predict_advances_the_state_as_the_greedy_one_does():
    model = small_drqn(HarvestVecEnv(4, seed=0))
    model.exploration_rate = 1.0  # every action random
    obs = HarvestVecEnv(4, seed=9).reset()
    greedy, greedy_state = model.predict(obs, deterministic=True)
    np.random.seed(0)
    explored, explored_state = model.predict(obs, deterministic=False)
    np.testing.assert_array_equal(explored_state[0], greedy_state[0])
    np.testing.assert_array_equal(explored_state[1], greedy_state[1])
    draws = [explored] + [model.predict(obs, deterministic=False)[0] for _ in range(9)]
    assert any(not np.array_equal(draw, greedy) for draw in draws), "epsilon 1 explores"


def test_an_n_step_horizon_longer_than_the_window_stops_at_the_windows_end():
    model = small_drqn(HarvestVecEnv(1, seed=0), gamma=0.5, reward_scale=1.0)
    rewards = th.tensor([[1.0], [2.0], [4.0]])
    no = th.zeros(3, 1, dtype=th.bool)
    valid = th.ones(3, 1, dtype=th.bool)
    data = SequenceSamples(None, None, rewards, no.float(), no, valid, valid.float(), None, None)  # type: ignore[arg-type]
    next_values = th.tensor([[10.0], [20.0], [40.0]])
    model.n_steps = 3  # the window's length: every return runs to the window's last step, then bootstraps
    whole = model.n_step_targets(data, next_values)
    assert whole[0].item() == pytest.approx(1 + 0.5 * 2 + 0.25 * 4 + 0.125 * 40)
    for longer in (4, 7, 10**12):  # 10**12 hung the training: the loop stops past the window
        model.n_steps = longer
        assert th.equal(model.n_step_targets(data, next_values), whole), longer


@pytest.mark.parametrize("settings", [{"seq_len": 1, "burn_in": 0}, {"seq_len": 4, "burn_in": 0, "n_steps": 9}])
def test_drqn_trains_with_a_horizon_longer_than_its_windows(settings):
    model = small_drqn(HarvestVecEnv(2, seed=0), learning_starts=40, **settings)
    model.learn(120)
    assert model._n_updates > 0


def test_a_new_drqn_acts_greedily_until_it_learns_as_sb3s_dqn():
    model = small_drqn(HarvestVecEnv(2, seed=0), exploration_initial_eps=1.0, learning_starts=0)
    assert model.exploration_rate == 0.0
    obs = HarvestVecEnv(2, seed=3).reset()
    greedy, _ = model.predict(obs, deterministic=True)
    for _ in range(20):
        assert np.array_equal(model.predict(obs)[0], greedy), "predict before learn does not explore"
    model.learn(30, total_episodes=100)  # epsilon starts from exploration_initial_eps at a fresh learn
    assert 0.0 < model.exploration_rate <= 1.0
    model.exploration_rate = 0.0
    model.learn(30, total_episodes=100)  # a second fresh learn starts its schedule again
    assert model.exploration_rate > 0.9


class DictObservations(gym.Env):
    observation_space = spaces.Dict({"a": spaces.Box(0, 1, (2,))})
    action_space = spaces.Discrete(2)


def test_a_dict_observation_space_is_refused_clearly():
    with pytest.raises(ValueError, match="needs a Box observation space.*Dict"):
        DRQN("LstmQPolicy", DictObservations())


def test_loading_another_algorithms_zip_is_refused_clearly(tmp_path):
    from stable_baselines3 import DQN

    DQN("MlpPolicy", "CartPole-v1", learning_starts=0, buffer_size=100).save(tmp_path / "dqn.zip")
    with pytest.raises(ValueError, match="DQNPolicy is not a recurrent Q-policy"):
        DRQN.load(tmp_path / "dqn.zip")


def test_a_buffer_too_short_for_an_episode_says_so():
    env = HarvestVecEnv(3, seed=0, height=5, width=5, min_fruits=2, max_fruits=4, min_obstacles=1, max_obstacles=3,
                        max_steps=12)  # fmt: skip
    model = small_drqn(env, buffer_size=30, episode_windows=True, learning_starts=20)  # 10 steps per env
    with pytest.raises(RuntimeError, match="raise buffer_size"):
        model.learn(600)


def test_a_buffer_of_another_number_of_envs_is_refused_when_loaded(tmp_path):
    small_drqn(HarvestVecEnv(2, seed=0)).save_replay_buffer(tmp_path / "buffer.pkl")
    model = small_drqn(HarvestVecEnv(4, seed=0))
    with pytest.raises(ValueError, match="steps of 2 envs; this model collects from 4"):
        model.load_replay_buffer(tmp_path / "buffer.pkl")


def test_a_continued_learn_counts_its_episodes_on_from_the_first_as_sb3_counts_timesteps():
    from stable_baselines3.common.utils import LinearSchedule

    model = small_drqn(
        HarvestVecEnv(2, seed=0), exploration_fraction=1.0, learning_starts=20,
        learning_rate=LinearSchedule(1e-3, 0.0, 1.0),
    )  # fmt: skip
    epsilons = []
    record = lambda _locals, _globals: epsilons.append(model.exploration_rate) or True  # noqa: E731
    model.learn(10**6, total_episodes=4, callback=record)
    first = model._episode_num
    assert 4 <= first < 4 + 2 and model.exploration_rate == 0.0
    # The last step's finished episodes count in the progress: a schedule ends at its end, not an episode short.
    assert model._current_progress_remaining == 0.0
    epsilons.clear()
    model.learn(10**6, total_episodes=4, callback=record, reset_num_timesteps=False)
    assert first + 4 <= model._episode_num < first + 4 + 2, "four more episodes"
    # Over all episodes since the first learn: epsilon resumes near half-way (first of first + 4 done), not at 0.99
    # (set after each step, as SB3's DQN sets it: the callback sees the first learn's last rate on the first one).
    assert epsilons[1] == pytest.approx(0.99 * (1 - first / (first + 4)), abs=0.01)
    assert model.exploration_rate == 0.0 and model._current_progress_remaining == 0.0
    assert model.policy.optimizer.param_groups[0]["lr"] < 1e-3 / 4, "the rate's schedule also ran over both"


def test_the_progress_bar_counts_episodes_when_learning_for_episodes(monkeypatch):
    from gh_harvest.drqn.drqn import EpisodeProgressBar

    model = small_drqn(HarvestVecEnv(2, seed=0), learning_starts=20)
    bars, steps = [], []
    seen = lambda _locals, _globals: steps.append(1) or True  # noqa: E731  (a plain function callback still runs)
    close = EpisodeProgressBar._on_training_end
    monkeypatch.setattr(
        EpisodeProgressBar, "_on_training_end", lambda bar: (bars.append((bar.pbar.n, bar.pbar.total)), close(bar))
    )
    model.learn(10**6, total_episodes=3, progress_bar=True, callback=seen)
    assert bars == [(3, 3)] and steps, "full at the end, in episodes (in steps it showed 0 % of 10**6)"
