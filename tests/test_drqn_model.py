"""The shipped models (``models/drqn-{visits,odometry,paper-network}.zip``; ``drqn-paper.zip``, the issue's
deliverable, is a link to the visits one; one per variant, ``models/drqn-{static,ripening,multifruit,rows}.zip``)
load and still play as recorded."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from gh_harvest import HarvestConfig
from gh_harvest.drqn import DRQN
from gh_harvest.env_ids import model_env
from gh_harvest.evaluation import evaluate

MODELS = Path(__file__).resolve().parents[1] / "models"
EPISODES = 50  # the first held-out episodes of the recorded 1,000
VARIANT_MODELS = {"static": "GreenhouseHarvest-Static-v0", "ripening": "GreenhouseHarvest-Ripening-v0",
                  "multifruit": "GreenhouseHarvest-MultiFruit-v0", "rows": "GreenhouseHarvest-Rows-v0"}  # fmt: skip


@pytest.mark.parametrize(
    "name",
    ["drqn-paper", "drqn-odometry", "drqn-paper-network", *(f"drqn-{variant}" for variant in VARIANT_MODELS)],
)
def test_shipped_model_loads_and_reproduces_its_recorded_episodes(name):
    record = json.loads((MODELS / f"{name}.json").read_text())
    for key in ("seed", "command", "git_commit", "metrics", "drqn_kwargs"):
        assert key in record
    model = DRQN.load(MODELS / f"{name}.zip", device="cpu")
    result = evaluate(model, EPISODES, env_kwargs=record["env"])
    recorded_returns = np.array(record["per_episode"]["returns"][:EPISODES])
    recorded_successes = np.array(record["per_episode"]["successes"][:EPISODES])
    # Greedy actions on fixed layouts: the same episodes (all 50 on the machine that trained them), up to
    # another CPU's float rounding flipping a rare near-tie.
    differ = np.flatnonzero(~np.isclose(np.array(result.returns), recorded_returns))
    assert len(differ) <= 2, f"episodes {differ.tolist()} of the first {EPISODES} no longer replay as recorded"
    assert abs(result.success_rate - recorded_successes.mean()) <= 2 / EPISODES


@pytest.mark.parametrize(("variant", "env_id"), VARIANT_MODELS.items())
def test_a_variant_s_model_was_trained_by_the_variant_s_own_command_on_its_greenhouse(variant, env_id):
    record = json.loads((MODELS / f"drqn-{variant}.json").read_text())
    assert record["env_id"] == env_id and record["env"] == {**record["env"], **gym.spec(env_id).kwargs}
    assert record["train_command"].startswith(f"gh-harvest train --env-id {env_id} --seed {record['seed']} ")
    assert "--set" not in record["train_command"] and "--preset" not in record["train_command"]
    # Played from the zip alone (no run directory beside it), on its own greenhouse.
    played_id, played = model_env(MODELS / f"drqn-{variant}.zip")
    assert played_id == env_id
    assert HarvestConfig.from_kwargs(**played) == HarvestConfig.from_kwargs(**record["env"])
    # The figures the record reports are the replayed episodes'.
    assert record["metrics"]["success_rate"] == pytest.approx(np.mean(record["per_episode"]["successes"]))
    assert record["figures"]["success"] == record["metrics"]["success_rate"]


def test_the_paper_protocol_s_deliverable_is_the_visits_model_that_meets_its_goals():
    # models/drqn-paper.zip is what the DRQN issue asks to ship: the model meeting the paper-protocol goals.
    for suffix in (".zip", ".json"):
        assert (MODELS / f"drqn-paper{suffix}").resolve() == (MODELS / f"drqn-visits{suffix}").resolve()
    record = json.loads((MODELS / "drqn-paper.json").read_text())
    assert record["episodes"] == 20_000 and all(record["goals_met"].values()), record["goals_met"]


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


def test_odometry_probe_runs_on_the_shipped_model(monkeypatch):
    monkeypatch.syspath_prepend(str(MODELS.parent / "benchmarks"))
    from probe_odometry import probe

    result = probe(str(MODELS / "drqn-odometry.zip"), episodes=40)
    assert result["steps"] >= 40
    # The odometry model's state holds the displacement (R^2 about 0.8 on 300 episodes, 0.95 on these 40); a
    # probe whose states and offsets were misaligned would explain nothing on the other half of the episodes.
    assert 0.5 < result["r2_row"] < 1.0 and 0.5 < result["r2_col"] < 1.0
    assert result["median_error_row"] < 1.0 and result["median_error_col"] < 1.0  # cells


def test_failure_modes_count_the_same_failures_as_evaluate(monkeypatch):
    monkeypatch.syspath_prepend(str(MODELS.parent / "benchmarks"))
    from failure_modes import failure_modes

    path = MODELS / "drqn-paper-network.zip"  # the paper's network alone: 37 % success, so failures to count
    result = failure_modes(str(path), episodes=30)
    played = evaluate(DRQN.load(path, device="cpu"), 30)
    assert result["failures"] == round(30 * (1 - played.success_rate)) > 0


class AlwaysUp:
    """An agent that drives up forever: it never comes back, so every episode fails, stuck on one cell."""

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return np.zeros(len(observation), dtype=np.int64), state


def test_failure_modes_of_an_agent_whose_failures_are_known(monkeypatch):
    monkeypatch.syspath_prepend(str(MODELS.parent / "benchmarks"))
    from failure_modes import count_failures

    from gh_harvest.evaluation import episode_layouts
    from gh_harvest.seeds import EVAL_SEED_START

    result = count_failures(AlwaysUp(), {}, episodes=60)
    assert result["failures"] == 60 and result["cycling (<= 10 cells in the last 50 steps)"] == 60
    assert result["distinct_cells_in_last_50_steps_mean"] == 1.0  # pressed against a wall or an obstacle
    # Its load is the fruit in the base's column up to the first obstacle or the edge, at most the capacity.
    loads = []
    for layout in episode_layouts(60, EVAL_SEED_START):
        row, col = layout.base
        blocked = np.flatnonzero(layout.obstacles[:row, col])
        top = blocked[-1] + 1 if len(blocked) else 0
        loads.append(min(int(layout.fruit[top:row, col].sum()), 2))
    expected = {str(load): loads.count(load) for load in sorted(set(loads))}
    assert result["failures_by_final_load"] == expected and len(expected) > 1


def test_a_zip_without_a_greenhouse_record_plays_the_default_one(tmp_path):
    # drqn-visits.zip was saved before zips recorded their greenhouse; a file that is no zip is refused on loading.
    assert model_env(MODELS / "drqn-visits.zip") == ("GreenhouseHarvest-v0", {})
    (tmp_path / "model.zip").write_text("not a zip")
    assert model_env(tmp_path / "model.zip") == ("GreenhouseHarvest-v0", {})
