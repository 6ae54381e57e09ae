"""A run that stops itself at its validation goal: the callback's stop, the config's checks, the run's records."""

from __future__ import annotations

import json

import pytest
from cli_helpers import run_cli

from gh_harvest import HarvestConfig, callbacks
from gh_harvest.callbacks import KeepBestOnValidation
from gh_harvest.drqn import DRQN
from gh_harvest.evaluation import evaluate
from gh_harvest.planners import FrontierPlanner
from gh_harvest.seeds import VALIDATION_SEED_START
from gh_harvest.validation_goal import meets_goal, return_vs_frontier
from gh_harvest.vec_env import HarvestVecEnv

SMALL = {"height": 5, "width": 5, "min_fruits": 2, "max_fruits": 4, "min_obstacles": 1, "max_obstacles": 3,
         "max_steps": 30}  # fmt: skip
TINY_RUN = ["--preset", "paper", "--episodes", "40", "--n-envs", "2", "--eval-episodes", "3", "--no-progress",
            "--set", "validate_every=10", "--set", "validation_episodes=5"]  # fmt: skip
EASY = ["--set", "validation_goal.collisions_per_episode=1000"]  # met by any snapshot


def tiny_drqn() -> DRQN:
    return DRQN("LstmQPolicy", HarvestVecEnv(4, seed=0, **SMALL), learning_starts=100, batch_size=4, seq_len=8,
                burn_in=4, train_freq=4, policy_kwargs={"net_arch": [16], "lstm_hidden_size": 16}, seed=0)  # fmt: skip


@pytest.mark.parametrize(
    ("goal", "met"),
    [
        ({"success_rate": 0.9}, True),
        ({"success_rate": 0.95}, False),
        ({"collisions_per_episode": 0.05}, True),
        ({"collisions_per_episode": 0.01}, False),
        ({"success_rate": 0.9, "mean_return": 900.0}, False),
        ({"steps_per_success": 30.0}, False),
    ],
)
def test_a_goal_bounds_success_and_return_from_below_and_collisions_from_above(goal, met):
    summary = {"success_rate": 0.92, "mean_return": 800.0, "collisions_per_episode": 0.02, "steps_per_success": 31.0,
               "fruits_per_100_steps": 5.0}  # fmt: skip
    assert meets_goal(summary, goal) is met


def test_no_success_means_no_steps_per_success_goal_met():
    assert not meets_goal({"steps_per_success": None}, {"steps_per_success": 100.0})


def test_training_stops_at_the_first_check_that_meets_the_goal():
    model = tiny_drqn()
    keep = KeepBestOnValidation(every=10, n_episodes=5, stop_at={"collisions_per_episode": 1000.0})
    model.learn(10_000, total_episodes=200, callback=keep)
    assert keep.goal_met_at is not None and 10 <= keep.goal_met_at < 14
    assert model._episode_num < 200
    assert len(keep.history) == 1


def test_a_goal_never_met_trains_to_the_end():
    model = tiny_drqn()
    keep = KeepBestOnValidation(every=10, n_episodes=5, stop_at={"success_rate": 1.01})
    model.learn(10_000, total_episodes=40, callback=keep)
    assert keep.goal_met_at is None and model._episode_num >= 40


def test_an_unknown_goal_figure_is_refused():
    with pytest.raises(ValueError, match="not validation figures"):
        KeepBestOnValidation(every=10, stop_at={"succes_rate": 0.9})


def test_a_run_that_met_its_goal_is_finished_recorded_and_not_resumed(capsys, tmp_path):
    run = tmp_path / "run"
    code, out, err = run_cli(capsys, "train", "--run-dir", run, *TINY_RUN, *EASY)
    assert code == 0, err
    assert "stopped at its validation goal" in out + err
    training = json.loads((run / "training.json").read_text())
    assert training["goal_met_at_episodes"] == training["episodes"] < 40
    assert training["seconds"] > 0 and "torch" in training["machine"]
    assert (run / "evaluation.json").is_file() and (run / "model.zip").is_file()
    code, _, err = run_cli(capsys, "train", "--resume", run)
    assert code == 2 and "stopped at its validation_goal" in err and len(err.strip().splitlines()) == 1


def test_a_run_without_a_goal_records_its_training_too(capsys, tmp_path):
    run = tmp_path / "run"
    assert run_cli(capsys, "train", "--run-dir", run, *TINY_RUN)[0] == 0
    training = json.loads((run / "training.json").read_text())
    assert training["episodes"] >= 40 and training["goal_met_at_episodes"] is None


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("validation_goal=5", "mapping of figures"),
        ("validation_goal.sucess_rate=0.9", "unknown figure 'sucess_rate'"),
        ("validation_goal.success_rate=high", "must be a finite number"),
        ("validation_goal.success_rate=.nan", "must be a finite number"),
    ],
)
def test_a_bad_goal_is_refused_in_one_line(capsys, tmp_path, setting, message):
    code, _, err = run_cli(capsys, "train", "--run-dir", tmp_path / "run", *TINY_RUN, "--set", setting)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_a_goal_needs_validation(capsys, tmp_path):
    code, _, err = run_cli(capsys, "train", "--run-dir", tmp_path / "run", "--preset", "paper", "--episodes", "4",
                           "--no-progress", "--set", "validation_goal.success_rate=0.5")  # fmt: skip
    assert code == 2 and "set validate_every" in err


def test_a_goal_relative_to_the_frontier_planner_plays_it_once_on_the_validation_layouts():
    model = tiny_drqn()
    keep = KeepBestOnValidation(every=10, n_episodes=5, env_kwargs=SMALL, stop_at={"return_vs_frontier": -1e9})
    model.learn(10_000, total_episodes=60, callback=keep)
    planner = evaluate(FrontierPlanner(HarvestConfig(**SMALL)), 5, seed=VALIDATION_SEED_START, env_kwargs=SMALL)
    assert keep.frontier_return == pytest.approx(planner.summary()["mean_return"])
    check = keep.history[0]
    assert check["return_vs_frontier"] == pytest.approx(check["mean_return"] / keep.frontier_return)
    assert keep.goal_met_at == check["training_episodes"]


def test_the_frontier_planner_plays_the_validation_layouts_once_per_run_and_a_checkpoint_keeps_its_figure(monkeypatch):
    played = []
    monkeypatch.setattr(callbacks, "FrontierPlanner", lambda config: played.append(config) or FrontierPlanner(config))
    model = tiny_drqn()
    keep = KeepBestOnValidation(every=10, n_episodes=5, env_kwargs=SMALL, stop_at={"return_vs_frontier": 1e9})
    model.learn(10_000, total_episodes=40, callback=keep)
    assert len(keep.history) >= 3 and len(played) == 1 and keep.goal_met_at is None
    resumed = KeepBestOnValidation(every=10, n_episodes=5, env_kwargs=SMALL, stop_at={"return_vs_frontier": 1e9})
    resumed.load_state_dict(keep.state_dict())
    assert resumed.frontier_mean_return() == keep.frontier_return and len(played) == 1


def test_return_vs_frontier_is_undefined_for_a_planner_without_a_positive_return():
    assert return_vs_frontier(500.0, 1000.0) == 0.5
    assert return_vs_frontier(500.0, -20.0) is None
    assert not meets_goal({"return_vs_frontier": None}, {"return_vs_frontier": 0.9})
