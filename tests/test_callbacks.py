"""KeepBestOnValidation: it keeps the best-validating weights and leaves the training itself unchanged."""

from __future__ import annotations

import pytest
import torch as th

from gh_harvest import DRQN, HarvestVecEnv
from gh_harvest.callbacks import KeepBestOnValidation
from gh_harvest.evaluation import VALIDATION_SEED_START, evaluate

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


def test_the_best_validation_weights_are_restored_and_training_is_unchanged():
    plain = tiny_drqn()
    plain.learn(3000, total_episodes=60)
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
    assert keep.best_score == max(scores)
    for name, weight in model.policy.state_dict().items():
        assert th.equal(weight, keep.best_weights[name]), name
    again = evaluate(model, 10, seed=VALIDATION_SEED_START, env_kwargs=SMALL)
    assert again.mean_return == pytest.approx(keep.best_score)


def test_bad_intervals_are_refused():
    with pytest.raises(ValueError, match="positive"):
        KeepBestOnValidation(every=0)
