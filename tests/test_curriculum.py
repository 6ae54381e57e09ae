"""A run's curriculum: its stages train on their own greenhouses first, and the run starts from their weights."""

from __future__ import annotations

import json

import pytest
import torch as th
from cli_helpers import assert_one_line_error, run_cli

from gh_harvest import training
from gh_harvest.algorithms import build_algorithm, load_model, run_wrapping
from gh_harvest.curriculum import train_curriculum
from gh_harvest.errors import UserError
from gh_harvest.make import make_vec_env
from gh_harvest.run_config import resolve, stage_config
from tuning.base import load_base_config

SMALL = {"height": 5, "width": 5, "min_fruits": 2, "max_fruits": 4, "min_obstacles": 1, "max_obstacles": 3,
         "max_steps": 30}  # fmt: skip
TINY = {"learning_starts": 50, "batch_size": 4, "seq_len": 8, "burn_in": 4,
        "policy_kwargs": {"net_arch": [8], "lstm_hidden_size": 8}}  # fmt: skip


def tiny_config(curriculum: list) -> dict:
    settings = {"env": SMALL, "drqn": TINY, "curriculum": curriculum, "n_envs": 2, "episodes": 10}
    return resolve("paper", settings=settings)


def test_each_stage_trains_its_episodes_on_its_own_greenhouse_from_the_last_stage_s_weights():
    frozen = {"learning_starts": 100_000}  # no gradient step: a stage ends with the weights it started from
    config = tiny_config([{"episodes": 6, "env": {"max_steps": 10}, "drqn": frozen}, {"episodes": 4, "drqn": frozen}])
    started = []
    weights, timesteps = train_curriculum(config, seed=0, on_stage=lambda k, n: started.append((k, n)))
    assert started == [(1, 2), (2, 2)]
    # Stage 1's episodes end within 10 steps; stage 2's within the run's 30.
    assert 6 * 10 // 2 <= timesteps <= (6 + 2) * 10 + (4 + 2) * 30
    stage_1 = stage_config(config, config["curriculum"][0])
    first = build_algorithm(stage_1, make_vec_env(2, seed=0, env_kwargs=stage_1["env"], **run_wrapping(config)), 0)
    # Stage 2's model (seeded 1) took stage 1's (seeded 0) weights.
    for name, value in first.policy.state_dict().items():
        assert th.equal(value, weights[name]), name


def test_a_run_trains_from_its_curriculum_s_weights(capsys, tmp_path, monkeypatch):
    stage_weights = {}

    def curriculum(config, seed):
        found, steps = train_curriculum(config, seed)
        stage_weights.update({name: value.clone() for name, value in found.items()})
        return found, steps

    monkeypatch.setattr(training, "train_curriculum", curriculum)
    run = tmp_path / "run"
    code, _, err = run_cli(capsys, "train", "--preset", "paper", "--run-dir", run, "--episodes", "6", "--n-envs", "2",
                           "--eval-episodes", "2", "--no-progress", "--set", "env.max_steps=20",
                           "--set", "drqn.learning_starts=100000",  # the run itself learns nothing
                           "--set", "curriculum=[{episodes: 8, env: {max_steps: 10}, drqn: {learning_starts: 20}}]",
                           "--set", "drqn.policy_kwargs={net_arch: [8], lstm_hidden_size: 8}")  # fmt: skip
    assert code == 0, err
    assert json.loads((run / "training.json").read_text())["curriculum_timesteps"] >= 8  # its 8 episodes
    saved = load_model(run / "model.zip").policy.state_dict()
    assert stage_weights and all(th.equal(saved[name], value) for name, value in stage_weights.items())


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("curriculum=5", "curriculum must be a list of stages"),
        ("curriculum=[{env: {width: 5}}]", "curriculum stage 1 must be a mapping of episodes"),
        ("curriculum=[{episodes: 0}]", "curriculum stage 1: episodes must be a whole number >= 1"),
        ("curriculum=[{episodes: 5, env: {width: 1}}]", "curriculum stage 1: width"),
        ("curriculum=[{episodes: 5, drqn: {gama: 0.9}}]", "unknown drqn setting(s) gama"),
        ("curriculum=[{episodes: 5, dqn: {gamma: 0.9}}]", "mapping of episodes, env and drqn settings"),
        ("curriculum=[{episodes: 5, env: {view_radius: 2}}]", "may not set view_radius"),
        ("curriculum=[{episodes: 5, env: {pick_action: true}}]", "may not set pick_action"),
        ("curriculum=[{episodes: 5, drqn: {policy_kwargs: {net_arch: [8]}}}]", "may not set policy_kwargs"),
    ],
)
def test_a_bad_curriculum_is_refused_in_one_line(capsys, tmp_path, setting, message):
    # Before anything trains: the run would take over weights of another network.
    result = run_cli(capsys, "train", "--preset", "paper", "--run-dir", tmp_path / "run", "--episodes", "4",
                     "--no-progress", "--set", setting)  # fmt: skip
    assert_one_line_error(result, message)
    assert not (tmp_path / "run").exists()


def test_a_stage_keeps_a_fixed_greenhouse_s_map_and_size(capsys, tmp_path):
    result = run_cli(capsys, "train", "--env-id", "GreenhouseHarvest-Static-v0", "--run-dir", tmp_path / "run",
                     "--no-progress", "--set", "curriculum=[{episodes: 5, env: {width: 8}}]")  # fmt: skip
    assert_one_line_error(result, "curriculum stage 1 may not set width")


def test_tune_refuses_a_base_config_with_a_curriculum():
    with pytest.raises(UserError, match="does not train a curriculum"):
        load_base_config(None, ["env_id=GreenhouseHarvest-Rows-v0"])
