"""KeepBestOnValidation: it keeps the best-validating weights and leaves the training itself unchanged."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import torch as th

from gh_harvest import HarvestConfig
from gh_harvest.callbacks import KeepBestOnValidation, training_env_kwargs
from gh_harvest.drqn import DRQN
from gh_harvest.evaluation import evaluate
from gh_harvest.seeds import VALIDATION_SEED_START
from gh_harvest.vec_env import HarvestVecEnv

SMALL = {
    "height": 5,
    "width": 5,
    "min_fruits": 2,
    "max_fruits": 4,
    "min_obstacles": 1,
    "max_obstacles": 3,
    "max_steps": 30,
}


def tiny_drqn() -> DRQN:
    return DRQN("LstmQPolicy", HarvestVecEnv(4, seed=0, **SMALL), learning_starts=100, batch_size=4, seq_len=8,
                burn_in=4, train_freq=4, policy_kwargs={"net_arch": [16], "lstm_hidden_size": 16}, seed=0)  # fmt: skip


def test_the_best_validation_weights_are_restored_and_training_is_unchanged(monkeypatch):
    plain = tiny_drqn()
    plain.learn(3000, total_episodes=60)
    played = []

    def second_best(*args, **kwargs):
        # Left to itself this run's last validation scores best, and its kept weights would be its last ones.
        # Every validation but the second is marked down by more than a 30-step SMALL episode can score or lose:
        # the second snapshot is kept, and it must be the one restored.
        result = evaluate(*args, **kwargs)
        played.append(result.mean_return)
        return dataclasses.replace(result, mean_return=result.mean_return - (0 if len(played) == 2 else 1e6))

    monkeypatch.setattr("gh_harvest.callbacks.evaluate", second_best)
    model = tiny_drqn()
    keep = KeepBestOnValidation(every=15, n_episodes=10, env_kwargs=SMALL)
    model.learn(3000, total_episodes=60, callback=keep)

    # Validation draws nothing from the training's random streams: the last weights are the plain run's.
    for name, weight in plain.policy.state_dict().items():
        assert th.equal(weight, keep.final_weights[name]), name
    assert len(keep.history) >= 4 and keep.history[-1]["training_episodes"] >= 60
    checked_at = [point["training_episodes"] for point in keep.history]
    assert checked_at == sorted(set(checked_at)), "each snapshot is validated once"
    scores = [point["mean_return"] for point in keep.history]
    assert keep.best_score == max(scores) == played[1] and keep.best_episodes == checked_at[1] < checked_at[-1]
    assert not all(th.equal(weight, keep.final_weights[name]) for name, weight in keep.best_weights.items())
    for name, weight in model.policy.state_dict().items():
        assert th.equal(weight, keep.best_weights[name]), name
    again = evaluate(model, 10, seed=VALIDATION_SEED_START, env_kwargs=SMALL)
    assert again.mean_return == pytest.approx(keep.best_score)
    with keep.last_weights():
        for name, weight in model.policy.state_dict().items():
            assert th.equal(weight, keep.final_weights[name]), name
    for name, weight in model.policy.state_dict().items():
        assert th.equal(weight, keep.best_weights[name]), name


def test_bad_intervals_are_refused():
    with pytest.raises(ValueError, match="positive"):
        KeepBestOnValidation(every=0)


class ScriptedValidation:
    """An ``EvaluationResult`` stand-in with a given mean return and collisions per episode."""

    def __init__(self, mean_return: float, collisions: float):
        self.figures = {"episodes": 10, "mean_return": mean_return, "collisions_per_episode": collisions}

    def summary(self) -> dict[str, float]:
        return dict(self.figures)


@pytest.mark.parametrize(
    ("max_collisions", "script", "kept"),
    [
        (None, [(100, 0.0), (300, 0.2), (200, 0.05), (250, 0.1)], 2),  # the highest return
        (0.05, [(100, 0.0), (300, 0.2), (200, 0.05), (250, 0.1)], 3),  # the highest return within the limit
        (0.05, [(100, 0.3), (300, 0.2), (200, 0.1)], 2),  # none within it: the highest return
        (0.05, [(200, 0.0), (200, 0.0)], 1),  # the first of equals
    ],
)
def test_max_collisions_prefers_the_snapshots_within_it(monkeypatch, max_collisions, script, kept):
    results = iter(ScriptedValidation(*figures) for figures in script)
    monkeypatch.setattr("gh_harvest.callbacks.evaluate", lambda *args, **kwargs: next(results))
    keep = KeepBestOnValidation(every=1, max_collisions=max_collisions)
    keep.model = SimpleNamespace(policy=SimpleNamespace(state_dict=lambda: {"checked_at": th.tensor(keep.episodes)}))
    for episodes in range(1, len(script) + 1):
        keep.episodes = episodes
        keep.validate()
    assert keep.best_episodes == kept and keep.best_weights == {"checked_at": th.tensor(kept)}
    assert keep.best_score == script[kept - 1][0]


def test_a_negative_collision_limit_is_refused():
    with pytest.raises(ValueError, match="max_collisions"):
        KeepBestOnValidation(every=1, max_collisions=-0.1)


def scripted_keep(monkeypatch, every: int, scores, **kwargs) -> KeepBestOnValidation:
    """A callback whose validations score ``scores`` in turn, on a stand-in model that never trains."""
    results = iter(ScriptedValidation(score, 0.0) for score in scores)
    monkeypatch.setattr("gh_harvest.callbacks.evaluate", lambda *args, **kw: next(results))
    keep = KeepBestOnValidation(every=every, **kwargs)
    keep.model = SimpleNamespace(policy=SimpleNamespace(state_dict=lambda: {}, load_state_dict=lambda weights: None))
    return keep


def test_a_step_that_passes_several_checks_validates_once(monkeypatch):
    keep = scripted_keep(monkeypatch, 2, [1.0, 2.0, 3.0])
    for step in range(1, 4):  # 8 envs finishing together: 8 episodes a step, four checks' worth
        keep.locals, keep.num_timesteps = {"dones": np.ones(8, dtype=bool)}, step * 8
        keep._on_step()
    assert [check["training_episodes"] for check in keep.history] == [8, 16, 24]
    assert keep.next_check == 26


def test_a_resumed_run_counts_its_checks_from_the_runs_start(monkeypatch):
    keep = scripted_keep(monkeypatch, 5, [1.0, 2.0], start=10, episodes_done=12)
    assert keep.next_check == 15  # the next of 10, 15, 20, ... after the 12 episodes already trained
    keep.locals, keep.num_timesteps = {"dones": np.ones(3, dtype=bool)}, 30
    keep._on_step()
    assert [check["training_episodes"] for check in keep.history] == [15] and keep.best_episodes == 15


def test_weights_changed_since_the_last_check_are_validated_at_the_end(monkeypatch):
    keep = scripted_keep(monkeypatch, 2, [1.0, 2.0])
    keep.locals, keep.num_timesteps = {"dones": np.ones(2, dtype=bool)}, 10
    keep._on_step()
    keep.locals, keep.num_timesteps = {"dones": np.zeros(2, dtype=bool)}, 13  # stopped mid-episode, 3 steps on
    keep._on_step()
    keep._on_training_end()
    assert len(keep.history) == 2 and keep.best_score == 2.0


@pytest.mark.parametrize("metric", ["steps_per_success", "collisions_per_episode", "mean_retrun"])
def test_a_metric_that_cannot_rank_snapshots_is_refused(metric):
    # steps_per_success is None when nothing succeeds, and both are lower-is-better: maximising them is wrong.
    with pytest.raises(ValueError, match="higher is better"):
        KeepBestOnValidation(every=1, metric=metric)


def test_without_env_kwargs_validation_plays_the_training_envs_greenhouse(monkeypatch):
    # The 5x5 and the default 10x10 greenhouse give the same observation space: nothing else would tell.
    played = []

    def recording(*args, **kwargs):
        played.append(HarvestConfig.from_kwargs(**kwargs["env_kwargs"]))
        return evaluate(*args, **kwargs)

    monkeypatch.setattr("gh_harvest.callbacks.evaluate", recording)
    model = tiny_drqn()
    keep = KeepBestOnValidation(every=5, n_episodes=3)
    model.learn(2000, total_episodes=10, callback=keep)
    assert len(played) >= 2 and set(played) == {HarvestConfig.from_kwargs(**SMALL)}
    # Given settings are kept as given, the default greenhouse's ({}) too.
    explicit = KeepBestOnValidation(every=5, env_kwargs={})
    explicit.init_callback(model)
    assert explicit.env_kwargs == {}


def test_the_settings_are_read_through_wrappers_and_from_a_dummy_vec_env_of_harvest_envs():
    from stable_baselines3.common.vec_env import DummyVecEnv, VecTransposeImage

    from gh_harvest import HarvestEnv
    from gh_harvest.make import make_vec_env

    small = HarvestConfig.from_kwargs(**SMALL).to_dict()
    assert training_env_kwargs(make_vec_env(2, seed=0, env_kwargs=SMALL, frame_stack=2)) == small
    wide = SMALL | {"view_radius": 2}  # a 5x5x3 window, which SB3 transposes (a 3x3x3 one reads as channels first)
    transposed = VecTransposeImage(HarvestVecEnv(2, seed=0, **wide))
    assert training_env_kwargs(transposed) == HarvestConfig.from_kwargs(**wide).to_dict()
    assert training_env_kwargs(DummyVecEnv([lambda: HarvestEnv(**SMALL)])) == small
    assert training_env_kwargs(None) is None


def test_a_restored_choice_counts_from_the_checkpoint_and_checks_after_the_last_check_made(monkeypatch):
    keep = scripted_keep(monkeypatch, 3, [1.0, 2.0])
    keep.locals, keep.num_timesteps = {"dones": np.ones(4, dtype=bool)}, 4  # 4 envs end together: checked at 4
    keep._on_step()
    # A checkpoint written inside that step, at 2 episodes, holds this choice; the run resumes from there.
    resumed = scripted_keep(monkeypatch, 3, [5.0], episodes_done=2)
    resumed.load_state_dict(keep.state_dict())
    assert resumed.episodes == 2 and resumed.next_check == 6 and resumed.best_episodes == 4
    # A check that never finished (Ctrl-C during the one due at 6): made as soon as the resumed training starts.
    stopped = scripted_keep(monkeypatch, 3, [5.0], episodes_done=6)
    stopped.load_state_dict(keep.state_dict())
    stopped.model = SimpleNamespace(num_timesteps=40, policy=keep.model.policy)
    stopped._on_training_start()
    assert [check["training_episodes"] for check in stopped.history] == [4, 6] and stopped.next_check == 9
