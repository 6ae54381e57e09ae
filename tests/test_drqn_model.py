"""The shipped models (``models/drqn-{paper,odometry,visits}.zip``) load and still play as recorded."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gh_harvest import DRQN
from gh_harvest.evaluation import evaluate

MODELS = Path(__file__).resolve().parents[1] / "models"
EPISODES = 50  # the first held-out episodes of the recorded 1,000


@pytest.mark.parametrize("name", ["drqn-paper", "drqn-odometry", "drqn-visits"])
def test_shipped_model_loads_and_reproduces_its_recorded_episodes(name):
    record = json.loads((MODELS / f"{name}.json").read_text())
    for key in ("seed", "command", "git_commit", "metrics", "drqn_kwargs"):
        assert key in record
    model = DRQN.load(MODELS / f"{name}.zip", device="cpu")
    result = evaluate(model, EPISODES, env_kwargs=record["env"])
    recorded_returns = np.array(record["per_episode"]["returns"][:EPISODES])
    recorded_successes = np.array(record["per_episode"]["successes"][:EPISODES])
    # Greedy actions on fixed layouts: the same episodes, up to float rounding flipping a rare near-tie.
    same = np.isclose(np.array(result.returns), recorded_returns)
    assert same.mean() >= 0.9, f"only {same.sum()} of {EPISODES} episodes replay as recorded"
    assert abs(result.success_rate - recorded_successes.mean()) <= 0.06


def test_the_visits_preset_holds_the_settings_the_shipped_visits_model_was_trained_with():
    from gh_harvest.run_config import load_preset

    record, preset = json.loads((MODELS / "drqn-visits.json").read_text()), load_preset("visits")
    assert "--preset visits" in record["command"] and "--set" not in record["command"]
    kwargs = dict(preset["drqn"])
    assert kwargs.pop("policy") == record["policy"] and kwargs == record["drqn_kwargs"]
    for key in ("episodes", "n_envs", "previous_action_reward", "visit_targets"):
        assert preset[key] == record[key], key
    selection = record["selection"]
    assert selection["kept"].startswith("best validation") and selection["max_collisions"] == 0.05
    assert {check["episodes"] for check in selection["validation"]} == {preset["validation_episodes"]}


def test_odometry_probe_runs_on_the_shipped_model():
    import sys

    sys.path.insert(0, str(MODELS.parent / "benchmarks"))
    from probe_odometry import probe

    result = probe(str(MODELS / "drqn-odometry.zip"), episodes=40)
    assert result["steps"] >= 40
    # The odometry model's state holds the displacement (R^2 about 0.8 on 300 episodes, 0.95 on these 40); a
    # probe whose states and offsets were misaligned would explain nothing on the other half of the episodes.
    assert 0.5 < result["r2_row"] < 1.0 and 0.5 < result["r2_col"] < 1.0
    assert result["median_error_row"] < 1.0 and result["median_error_col"] < 1.0  # cells


def test_failure_modes_count_the_same_failures_as_evaluate():
    import sys

    sys.path.insert(0, str(MODELS.parent / "benchmarks"))
    from failure_modes import failure_modes

    path = MODELS / "drqn-paper.zip"
    result = failure_modes(str(path), episodes=30)
    played = evaluate(DRQN.load(path, device="cpu"), 30)
    assert result["failures"] == round(30 * (1 - played.success_rate)) > 0
    assert sum(result["failures_by_final_load"].values()) == result["failures"]
    cycling = next(value for key, value in result.items() if key.startswith("cycling"))
    assert 0 <= cycling <= result["failures"]
    assert 1 <= result["distinct_cells_in_last_50_steps_mean"] <= 50
