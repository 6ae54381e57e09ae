"""The shipped ``models/drqn-paper.zip`` loads with the current code and still plays as its record says."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gh_harvest import DRQN
from gh_harvest.evaluation import evaluate

MODELS = Path(__file__).resolve().parents[1] / "models"
EPISODES = 50  # the first held-out episodes of the recorded 1,000


def test_shipped_model_loads_and_reproduces_its_recorded_episodes():
    record = json.loads((MODELS / "drqn-paper.json").read_text())
    for key in ("seed", "command", "git_commit", "metrics", "drqn_kwargs"):
        assert key in record
    model = DRQN.load(MODELS / "drqn-paper.zip", device="cpu")
    result = evaluate(model, EPISODES, env_kwargs=record["env"])
    recorded_returns = np.array(record["per_episode"]["returns"][:EPISODES])
    recorded_successes = np.array(record["per_episode"]["successes"][:EPISODES])
    # Greedy actions on fixed layouts: the same episodes, up to float rounding flipping a rare near-tie.
    same = np.isclose(np.array(result.returns), recorded_returns)
    assert same.mean() >= 0.9, f"only {same.sum()} of {EPISODES} episodes replay as recorded"
    assert abs(result.success_rate - recorded_successes.mean()) <= 0.06
