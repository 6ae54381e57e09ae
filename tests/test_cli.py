"""The ``gh-harvest`` command line on tiny runs: run directories, resume, evaluation, and one-line errors."""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from cli_helpers import run_cli
from PIL import Image
from stable_baselines3.common.save_util import load_from_pkl

from gh_harvest.algorithms import load_model
from gh_harvest.drqn import DRQN
from gh_harvest.evaluation import evaluate
from gh_harvest.machine import machine_line
from gh_harvest.run_dir import LOCK_FILE
from gh_harvest.seeds import VALIDATION_SEED_START
from gh_harvest.training import train as run_training
from gh_harvest.vec_env import HarvestVecEnv

TINY = ["--episodes", "8", "--n-envs", "2", "--eval-episodes", "3", "--checkpoint-every", "4", "--no-progress"]
FAST_PPO = {
    "recurrent-ppo": {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "policy_kwargs": {"lstm_hidden_size": 16}}
}


def episode_rows(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "episodes.csv", newline="") as file:
        return list(csv.DictReader(file))


def test_train_writes_a_complete_rerunnable_run_dir(capsys, tmp_path):
    run = tmp_path / "dqn"
    code, out, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)
    assert code == 0, err
    for name in ("model.zip", "config.yaml", "command.txt", "episodes.csv", "curves.png", "evaluation.json",
                 "evaluation.md", "checkpoints/progress.json", "checkpoints/replay_buffer.pkl"):  # fmt: skip
        assert (run / name).is_file(), name
    assert any((run / "tb").rglob("events.out.tfevents.*"))
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["algo"] == "dqn" and config["episodes"] == 8 and config["seed"] == 0
    assert config["env"]["capacity"] == 2 and config["env"]["max_steps"] == 200
    machine, command = (run / "command.txt").read_text().splitlines()
    assert "train --algo dqn" in command
    assert machine == f"# on {machine_line()}"  # the CPU and library versions, which decide the arithmetic
    assert [row["episode"] for row in episode_rows(run)] == [str(k) for k in range(1, 9)]
    evaluation = json.loads((run / "evaluation.json").read_text())
    assert set(evaluation["agents"]) == {"dqn", "frontier", "oracle"}
    assert evaluation["agents"]["oracle"]["episodes"] == 3
    assert "| oracle |" in (run / "evaluation.md").read_text() and "oracle" in out

    # The written config repeats the run exactly: same seed, same episodes.
    again = tmp_path / "again"
    code, _, err = run_cli(capsys, "train", "--config", run / "config.yaml", "--run-dir", again, "--no-progress")
    assert code == 0, err
    assert episode_rows(again) == episode_rows(run)


def test_a_linear_learning_rate_schedule_decays_over_the_runs_episodes(capsys, tmp_path):
    config = tmp_path / "lin.yaml"
    config.write_text("drqn:\n  learning_rate: lin_0.002\n  learning_starts: 100\n  batch_size: 8\n")
    run = tmp_path / "run"
    code, _, err = run_cli(capsys, "train", "--config", config, "--run-dir", run, *TINY)
    assert code == 0, err
    assert yaml.safe_load((run / "config.yaml").read_text())["drqn"]["learning_rate"] == "lin_0.002"
    model = load_model(run / "model.zip")
    assert model.lr_schedule(1.0) == pytest.approx(0.002) and model.lr_schedule(0.25) == pytest.approx(0.0005)
    # The last gradient step ran at the schedule's value for the episodes done by then (8 of 8: nearly 0).
    assert model.policy.optimizer.param_groups[0]["lr"] < 0.002 * 2 / 8


def test_nothing_is_overwritten_without_force(capsys, tmp_path):
    run = tmp_path / "run"
    assert run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)[0] == 0
    before = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
    code, _, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, "--seed", "5", *TINY)
    assert code == 2 and "--force" in err and len(err.strip().splitlines()) == 1
    assert {path: path.read_bytes() for path in run.rglob("*") if path.is_file()} == before
    code, _, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, "--seed", "5", "--force", *TINY)
    assert code == 0, err
    assert yaml.safe_load((run / "config.yaml").read_text())["seed"] == 5


@pytest.mark.parametrize("algo", ["drqn", "dqn"])
def test_resume_after_ctrl_c_keeps_counters_and_replay_data(capsys, tmp_path, algo):
    from gh_harvest import run_config

    run = tmp_path / algo
    config = run_config.resolve(
        "paper", None, {"algo": algo, "episodes": 12, "n_envs": 2, "eval_episodes": 3, "checkpoint_every": 3}
    )

    pressed = []

    def stop_midway(status):  # progress is reported at every checkpoint: Ctrl-C right after the second
        if status["episodes"] >= 6 and not pressed:
            pressed.append(status["episodes"])
            raise KeyboardInterrupt

    stopped = run_training(config, run, "test", on_progress=stop_midway)
    assert stopped.interrupted and not (run / "model.zip").exists()
    progress = json.loads((run / "checkpoints" / "progress.json").read_text())
    assert progress["episodes"] == stopped.episodes >= 6
    first_part = load_from_pkl(run / "checkpoints" / "replay_buffer.pkl")
    assert first_part.pos > 0

    # Written before the optional settings existed: the run resumes with them off, and its config now says so.
    saved = yaml.safe_load((run / "config.yaml").read_text())
    older = {key: value for key, value in saved.items() if key not in run_config.OPTIONAL_RUN_KEYS}
    (run / "config.yaml").write_text(yaml.safe_dump(older))
    code, _, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 0, err
    assert yaml.safe_load((run / "config.yaml").read_text()) == saved
    rows = episode_rows(run)
    assert [row["episode"] for row in rows] == [str(k) for k in range(1, 13)]
    timesteps = [int(row["timesteps"]) for row in rows]
    assert timesteps == sorted(timesteps) and timesteps[-1] > progress["timesteps"]
    if algo != "recurrent-ppo":  # epsilon carries on down its schedule over the run's 12 episodes, not anew
        epsilons = [float(row["epsilon"]) for row in rows]
        assert epsilons == sorted(epsilons, reverse=True) and epsilons[-1] < epsilons[0]
    model = load_model(run / "model.zip")
    assert model._episode_num == 12 and model.num_timesteps > progress["timesteps"]
    # The replay data of the first part was carried on: the final buffer starts with it.
    final = load_from_pkl(run / "checkpoints" / "replay_buffer.pkl")
    assert final.pos > first_part.pos
    assert (final.observations[: first_part.pos] == first_part.observations[: first_part.pos]).all()
    *_, machine, command = (run / "command.txt").read_text().splitlines()
    assert command.endswith(f"--resume {run} --no-progress") and machine == f"# on {machine_line()}"
    seed = 0 + 2 + progress["episodes"]  # the continuation's: past the run's 2 envs' seeds, one per checkpoint
    assert (
        f"# continued from the checkpoint at {progress['episodes']} episodes, seeded {seed}"
        in (run / "command.txt").read_text()
    )

    # A finished run can be extended; its config.yaml then says the new length.
    code, _, err = run_cli(capsys, "train", "--resume", run, "--episodes", "14", "--no-progress")
    assert code == 0, err
    assert len(episode_rows(run)) == 14 and yaml.safe_load((run / "config.yaml").read_text())["episodes"] == 14

    # Resuming a finished run changes nothing; flags that would change its settings are refused.
    before = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
    for flags in (
        [],
        ["--episodes", "10"],
        ["--episodes", "20", "--preset", "visits"],
        ["--episodes", "20", "--force"],
    ):
        code, _, err = run_cli(capsys, "train", "--resume", run, "--no-progress", *flags)
        assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "N > 14 to extend it" in run_cli(capsys, "train", "--resume", run, "--no-progress", "--episodes", "10")[2]
    assert {path: path.read_bytes() for path in run.rglob("*") if path.is_file()} == before


@pytest.mark.parametrize("algo", ["drqn", "dqn"])
def test_a_run_trains_exactly_its_episodes_with_many_envs(capsys, tmp_path, algo):
    # 16 envs, 5 episodes: the budget ends while most envs are still inside long first episodes.
    run = tmp_path / algo
    code, _, err = run_cli(capsys, "train", "--algo", algo, "--episodes", "5", "--eval-episodes", "2",
                           "--run-dir", run, "--no-progress")  # fmt: skip
    assert code == 0, err
    assert "trained 5 episodes" in err
    assert [row["episode"] for row in episode_rows(run)] == ["1", "2", "3", "4", "5"]
    assert json.loads((run / "checkpoints" / "progress.json").read_text())["episodes"] == 5


def test_an_empty_directory_is_trained_into_even_the_working_one(capsys, tmp_path, monkeypatch):
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.chdir(empty)
    code, _, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", ".", *TINY)
    assert code == 0, err
    assert Path.cwd() == empty and (empty / "model.zip").is_file()  # trained into, not deleted and made again


def test_force_replaces_a_run_and_nothing_else(capsys, tmp_path, monkeypatch):
    other = tmp_path / "photos"
    other.mkdir()
    (other / "keep.jpg").write_text("mine")
    code, _, err = run_cli(capsys, "train", "--run-dir", other, "--force", *TINY)
    assert code == 2 and "no run" in err and (other / "keep.jpg").read_text() == "mine"

    run = tmp_path / "run"
    assert run_cli(capsys, "train", "--run-dir", run, *TINY)[0] == 0
    before = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
    # A config that cannot be built leaves the run it would have replaced as it was.
    (tmp_path / "bad.yaml").write_text("drqn:\n  seq_len: -5\n")
    code, _, err = run_cli(capsys, "train", "--config", tmp_path / "bad.yaml", "--run-dir", run, "--force", *TINY)
    assert code == 2 and "cannot build drqn" in err and len(err.strip().splitlines()) == 1, err
    # Nor does --force delete the working directory (or one above it).
    monkeypatch.chdir(run)
    code, _, err = run_cli(capsys, "train", "--run-dir", ".", "--force", *TINY)
    assert code == 2 and "working directory" in err
    assert {path: path.read_bytes() for path in run.rglob("*") if path.is_file()} == before


def test_recurrent_ppo_trains_and_evaluate_detects_each_algorithm(capsys, tmp_path):
    (tmp_path / "fast.yaml").write_text(yaml.safe_dump(FAST_PPO))
    run = tmp_path / "ppo"
    code, _, err = run_cli(
        capsys, "train", "--algo", "recurrent-ppo", "--config", tmp_path / "fast.yaml", "--run-dir", run, *TINY
    )
    assert code == 0, err
    code, out, err = run_cli(capsys, "evaluate", "--model", run / "model.zip", "--episodes", "3", "--no-progress")
    assert code == 0, err
    assert "recurrent-ppo" in out and "frontier" in out and "oracle" in out


@pytest.mark.parametrize("preset", ["odometry", "visits"])
def test_the_odometry_and_visits_presets_train_and_evaluate_through_their_wrapper(
    capsys, tmp_path, monkeypatch, preset
):
    import dataclasses

    import gh_harvest.callbacks

    played = []  # the validations' own figures, in order
    real = gh_harvest.callbacks.evaluate

    def scripted(*args, **kwargs):
        # Falling returns, and collisions in the first validation only: the limit of 0 passes over the first
        # (the best return) for the second, and the last one is never kept, whatever these tiny runs play.
        played.append(real(*args, **kwargs))
        first = len(played) == 1
        return dataclasses.replace(played[-1], mean_return=-len(played), collisions_per_episode=float(first))

    monkeypatch.setattr(gh_harvest.callbacks, "evaluate", scripted)
    small = {
        "drqn": {"learning_starts": 100, "batch_size": 4, "policy_kwargs": {"net_arch": [8], "lstm_hidden_size": 8}},
        **{"validate_every": 3, "validate_from": 0, "validation_episodes": 2, "validation_max_collisions": 0.0},
    }
    (tmp_path / "small.yaml").write_text(yaml.safe_dump(small))
    run = tmp_path / preset
    args = ["--preset", preset, "--config", tmp_path / "small.yaml", "--run-dir", run, *TINY]
    code, _, err = run_cli(capsys, "train", *args)
    assert code == 0, err
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["previous_action_reward"] is True and config["visit_targets"] is (preset == "visits")
    validation = json.loads((run / "validation.json").read_text())
    checks = validation["checks"]
    assert len(checks) == len(played) >= 3 and validation["max_collisions"] == 0
    assert validation["kept_episodes"] == checks[1]["training_episodes"] < checks[-1]["training_episodes"]
    kept = DRQN.load(run / "model.zip", device="cpu")
    progress = json.loads((run / "checkpoints" / "progress.json").read_text())
    last = DRQN.load(run / "checkpoints" / progress["model"], device="cpu")
    assert progress["episodes"] == checks[-1]["training_episodes"]
    # Each replays its own validation: model.zip the kept snapshot's, the checkpoint the last weights'.
    assert evaluate(kept, 2, seed=VALIDATION_SEED_START).mean_return == played[1].mean_return
    assert evaluate(last, 2, seed=VALIDATION_SEED_START).mean_return == played[-1].mean_return
    kept_weights, last_weights = kept.policy.state_dict(), last.policy.state_dict()
    assert not all(np.array_equal(kept_weights[name], last_weights[name]) for name in kept_weights)
    code, out, err = run_cli(capsys, "evaluate", "--model", run / "model.zip", "--episodes", "3", "--no-progress",
                             "--gif", tmp_path / "episode.gif")  # fmt: skip
    assert code == 0, err
    assert "drqn" in out and (tmp_path / "episode.gif").is_file()


def test_home_targets_train_a_wider_auxiliary_head_and_are_recorded(capsys, tmp_path):
    small = {"home_targets": True, "drqn": {"learning_starts": 100, "batch_size": 4}}
    (tmp_path / "home.yaml").write_text(yaml.safe_dump(small))
    run = tmp_path / "home"
    code, _, err = run_cli(capsys, "train", "--preset", "visits", "--config", tmp_path / "home.yaml", "--run-dir", run,
                           *TINY)  # fmt: skip
    assert code == 0, err
    assert yaml.safe_load((run / "config.yaml").read_text())["home_targets"] is True
    assert DRQN.load(run / "model.zip", device="cpu").q_net.auxiliary_head.out_features == 9


def test_evaluate_a_planner_with_json_and_gif(capsys, tmp_path):
    code, out, err = run_cli(capsys, "evaluate", "--baseline", "frontier", "--episodes", "5", "--no-progress",
                             "--json", tmp_path / "f.json", "--gif", tmp_path / "e.gif")  # fmt: skip
    assert code == 0, err
    record = json.loads((tmp_path / "f.json").read_text())
    assert record["agents"]["frontier"]["success_rate"] == 1.0
    assert record["agents"]["oracle"]["mean_return"] >= record["agents"]["frontier"]["mean_return"]
    with Image.open(tmp_path / "e.gif") as gif:
        assert gif.n_frames > 5


def test_evaluate_on_a_users_map(capsys, tmp_path):
    (tmp_path / "map.txt").write_text("B.F.F\n.....\n")
    args = ["--layout", tmp_path / "map.txt", "--episodes", "2", "--no-compare", "--json", tmp_path / "o.json"]
    code, out, err = run_cli(capsys, "evaluate", "--baseline", "oracle", "--no-progress", *args)
    assert code == 0, err
    assert json.loads((tmp_path / "o.json").read_text())["agents"]["oracle"]["mean_return"] == 1420.0


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Bad inputs of every kind."""
    root = tmp_path_factory.mktemp("bad")
    (root / "junk.zip").write_text("not a zip")
    with zipfile.ZipFile(root / "foreign.zip", "w") as archive:
        archive.writestr("hello.txt", "hi")
    (root / "unknown_char.txt").write_text("B.F\n.X.\n")
    (root / "no_base.txt").write_text("F.F\n...\n")
    (root / "bad_value.yaml").write_text("env:\n  capacity: 0\n")
    (root / "bad_key.yaml").write_text("dqn:\n  learning_rte: 0.1\n")
    (root / "bad_top.yaml").write_text("epsiodes: 5\n")
    (root / "bad_syntax.yaml").write_text("env: [1\n")
    (root / "bad_schedule.yaml").write_text("drqn:\n  learning_rate: linear_0.001\n")
    (root / "aux_without_targets.yaml").write_text("drqn:\n  auxiliary_loss: 1.0\n")
    (root / "targets_for_dqn.yaml").write_text("algo: dqn\nvisit_targets: true\n")
    (root / "negative_collision_limit.yaml").write_text("validation_max_collisions: -1\n")
    (root / "home_without_visits.yaml").write_text("home_targets: true\n")
    (root / "text_batch_size.yaml").write_text("drqn:\n  batch_size: abc\n")
    (root / "text_tau.yaml").write_text("drqn:\n  tau: 1e-3\n")
    (root / "episodic_train_freq.yaml").write_text("dqn:\n  train_freq: [1, episode]\n")
    (root / "ppo_batch_of_one.yaml").write_text("algo: recurrent-ppo\nrecurrent-ppo:\n  batch_size: 1\n")
    (root / "ppo_no_steps.yaml").write_text("algo: recurrent-ppo\nrecurrent-ppo:\n  n_steps: 0\n")
    (root / "dqn_discount_5.yaml").write_text("algo: dqn\ndqn:\n  gamma: 5\n")
    (root / "dqn_no_exploration_time.yaml").write_text("algo: dqn\ndqn:\n  exploration_fraction: 0.0\n")
    (root / "ppo_lone_step.yaml").write_text("algo: recurrent-ppo\nrecurrent-ppo:\n  n_steps: 3\n  batch_size: 2\n")
    for name, value in (("short", "[4]"), ("long", "[4, step, 1]"), ("hourly", "[4, hour]")):
        (root / f"train_freq_{name}.yaml").write_text(f"drqn:\n  train_freq: {value}\n")
    return root


PAPER = ["train", "--preset", "paper"]  # the settings these files are wrong against
BAD_INPUTS = {
    "zero episodes": (["evaluate", "--baseline", "frontier", "--episodes", "0"], "positive"),
    "negative episodes": (["evaluate", "--baseline", "frontier", "--episodes", "-2"], "positive"),
    "train zero episodes": (["train", "--episodes", "0"], "positive"),
    "unknown baseline": (["evaluate", "--baseline", "greedy"], "frontier"),
    "neither model nor baseline": (["evaluate"], "exactly one"),
    "missing model": (["evaluate", "--model", "{root}/none.zip"], "no model file"),
    "corrupt model": (["evaluate", "--model", "{root}/junk.zip"], "not a Stable-Baselines3 model"),
    "foreign zip": (["evaluate", "--model", "{root}/foreign.zip"], "not a Stable-Baselines3 model"),
    "map with unknown character": (["evaluate", "--baseline", "oracle", "--layout", "{root}/unknown_char.txt"], "X"),
    "map without base": (["evaluate", "--baseline", "oracle", "--layout", "{root}/no_base.txt"], "base"),
    "missing map": (["evaluate", "--baseline", "oracle", "--layout", "{root}/none.txt"], "cannot read"),
    "bad config value": (["train", "--config", "{root}/bad_value.yaml"], "capacity"),
    "unknown algorithm key": (["train", "--config", "{root}/bad_key.yaml"], "valid dqn settings: batch_size"),
    "unknown top-level key": (["train", "--config", "{root}/bad_top.yaml"], "valid top-level settings"),
    "bad learning-rate schedule": (["train", "--config", "{root}/bad_schedule.yaml"], "lin_<start>"),
    "auxiliary loss without targets": ([*PAPER, "--config", "{root}/aux_without_targets.yaml"], "visit_targets: true"),
    "visit targets for dqn": (["train", "--config", "{root}/targets_for_dqn.yaml"], "algo drqn only"),
    "negative collision limit": (["train", "--config", "{root}/negative_collision_limit.yaml"], ">= 0 or null"),
    "home targets without visit targets": ([*PAPER, "--config", "{root}/home_without_visits.yaml"], "visit_targets"),
    "bad yaml": (["train", "--config", "{root}/bad_syntax.yaml"], "not valid YAML"),
    "missing config": (["train", "--config", "{root}/none.yaml"], "cannot read"),
    "unknown algorithm": (["train", "--algo", "ppo"], "drqn, recurrent-ppo, dqn"),
    "unknown env id": (["train", "--env-id", "Nope-v0"], "GreenhouseHarvest-v0"),
    "resume nothing": (["train", "--resume", "{root}"], "not a run directory"),
    "negative seed": (["train", "--seed", "-1"], "seed must be 0 or more"),
    "unknown device": (["train", "--device", "foo"], "torch device"),
    "a GPU this machine lacks": (["train", "--device", "cuda:99"], "not available"),
    "a device kind gh-harvest does not run on": (["train", "--device", "meta"], "cpu, cuda, cuda:N or mps"),
    "evaluate on an unknown device": (["evaluate", "--baseline", "frontier", "--device", "foo"], "torch device"),
    "text for an integer": (["train", "--config", "{root}/text_batch_size.yaml"], "drqn.batch_size must be an integer"),
    "number YAML reads as text": (["train", "--config", "{root}/text_tau.yaml"], "1e-3 as text: write 0.001"),
    "run directory under a file": (["train", "--run-dir", "{root}/junk.zip/run", "--episodes", "1"], "cannot create"),
    "tune output under a file": (["tune", "--out", "{root}/junk.zip/study"], "cannot create --out"),
    "run directory name too long": (["train", "--run-dir", "{root}/" + "a" * 300, "--episodes", "1"], "too long"),
    "model name too long": (["evaluate", "--model", "{root}/" + "m" * 300 + ".zip"], "too long"),
    "JSON name too long": (["evaluate", "--baseline", "random", "--json", "{root}/" + "j" * 300], "too long"),
    "episodic training on several envs": (
        ["train", "--algo", "dqn", "--config", "{root}/episodic_train_freq.yaml", "--n-envs", "2"],
        "train_freq counts episodes, which needs n_envs 1",
    ),
    # SB3 trains these to NaN, fails inside learn, or trains with them silently: refused when the model is built.
    "RecurrentPPO batch of one": (["train", "--config", "{root}/ppo_batch_of_one.yaml"], "batch_size must be 2 or"),
    "RecurrentPPO without steps": (["train", "--config", "{root}/ppo_no_steps.yaml"], "n_steps must be a positive"),
    "DQN discount above 1": (["train", "--config", "{root}/dqn_discount_5.yaml"], "gamma must be a discount factor"),
    "DQN epsilon falling over no time": (
        ["train", "--config", "{root}/dqn_no_exploration_time.yaml"],
        "exploration_fraction must be in (0, 1]",
    ),
    "RecurrentPPO minibatch of one step": (
        ["train", "--config", "{root}/ppo_lone_step.yaml", "--n-envs", "1"],
        "leaves a last minibatch of one step",
    ),
    "train_freq list too short": ([*PAPER, "--config", "{root}/train_freq_short.yaml"], "[N, step] / [N, episode]"),
    "train_freq list too long": ([*PAPER, "--config", "{root}/train_freq_long.yaml"], "[N, step] / [N, episode]"),
    "train_freq in hours": ([*PAPER, "--config", "{root}/train_freq_hourly.yaml"], "counts step or episode"),
    "unknown option": (["evaluate", "--bogus"], "--bogus"),
    "bad option value": (["train", "--n-envs", "many"], "--n-envs"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_is_one_line_and_exit_2(capsys, files, case):
    args, expected = BAD_INPUTS[case]
    code, out, err = run_cli(capsys, *[arg.format(root=files) for arg in args])
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert expected in err and "Traceback" not in err + out


def test_more_greenhouses_than_memory_holds_is_a_one_line_error(capsys, tmp_path, monkeypatch):
    import gh_harvest.training

    # Estimated before they are built (an allocation could be granted lazily, overcommitted, and fill the memory).
    code, _, err = run_cli(capsys, "train", "--n-envs", "100000000000", "--run-dir", tmp_path / "run", *TINY[:2])
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "this drqn run needs about" in err and "(greenhouses " in err and err.strip().endswith("lower n_envs")
    assert not (tmp_path / "run").exists()

    def out_of_memory(n_envs, **kwargs):
        raise MemoryError(f"Unable to allocate arrays for {n_envs} greenhouses")  # numpy's, where the OS refuses

    monkeypatch.setattr(gh_harvest.training, "make_vec_env", out_of_memory)
    code, _, err = run_cli(capsys, "train", "--n-envs", "3", "--run-dir", tmp_path / "run", *TINY[:2])
    assert code == 2 and err.strip() == "gh-harvest: error: not enough memory for 3 greenhouses; lower --n-envs"
    assert not (tmp_path / "run").exists()


def test_a_second_training_into_a_live_run_directory_is_refused(capsys, tmp_path):
    import fcntl

    run = tmp_path / "run"
    assert run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)[0] == 0
    assert not (run / LOCK_FILE).exists(), "a finished training leaves only its run"
    with open(run / LOCK_FILE, "a") as held:  # as the live training holds it
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        before = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
        for flags in (["--run-dir", run, "--force", *TINY], ["--resume", run, "--episodes", "9"]):  # short if let in
            code, _, err = run_cli(capsys, "train", *flags, "--no-progress")
            assert code == 2 and err.strip() == f"gh-harvest: error: another gh-harvest train is running in {run}; " + (
                "wait for it to end or choose another --run-dir"
            )
        assert {path: path.read_bytes() for path in run.rglob("*") if path.is_file()} == before
    # Released (the training ended, however), the directory is a run again like any other.
    assert run_cli(capsys, "train", "--resume", run, "--episodes", "9", "--no-progress")[0] == 0
    assert not (run / LOCK_FILE).exists()
    # A start refused before anything was written leaves no directory behind.
    code, _, err = run_cli(capsys, "train", "--run-dir", tmp_path / "new", "--config", tmp_path / "none.yaml")
    assert code == 2 and not (tmp_path / "new").exists()
    code, _, err = run_cli(capsys, "train", "--run-dir", tmp_path / "new", "--seed", "4294967296", *TINY)
    assert code == 2 and not (tmp_path / "new").exists(), err


def test_a_users_lock_file_and_the_parents_of_a_refused_run_directory_are_left_alone(capsys, tmp_path, files):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / ".lock").write_text("my data")  # a name a user may have: the training's lock is named for gh-harvest
    code, _, err = run_cli(capsys, "train", "--run-dir", mine, *TINY)
    assert code == 2 and "holds files but no run" in err and (mine / ".lock").read_text() == "my data"
    # Refused once the run directory was created (the config cannot be built): nothing of it stays, parents neither.
    code, _, err = run_cli(
        capsys, "train", "--run-dir", tmp_path / "p1/p2/run", "--config", files / "dqn_discount_5.yaml"
    )
    assert code == 2 and "gamma" in err and not (tmp_path / "p1").exists()


def test_ctrl_c_while_a_run_writes_its_end_waits_for_its_files(capsys, tmp_path, monkeypatch):
    import os
    import signal

    import gh_harvest.training

    plot_curves = gh_harvest.training.plot_curves

    def pressed_while_plotting(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the curves are drawn
        plot_curves(*args, **kwargs)

    monkeypatch.setattr(gh_harvest.training, "plot_curves", pressed_while_plotting)
    run = tmp_path / "run"
    code, _, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)
    assert code == 130 and "stopped before the evaluation was written" in " ".join(err.split())
    assert (run / "curves.png").is_file() and (run / "model.zip").is_file() and not (run / "evaluation.json").exists()
    assert not (run / "model.partial.zip").exists()
    monkeypatch.undo()
    code, out, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 0 and "evaluated the model of" in " ".join(err.split()), err
    assert (run / "evaluation.json").is_file()


def test_ctrl_c_while_a_checkpoint_is_written_stops_the_run_after_it(capsys, tmp_path, monkeypatch):
    import os
    import signal

    import gh_harvest.training

    save_checkpoint = gh_harvest.training.save_checkpoint

    def pressed_while_saving(model, run_dir, episodes, *args):
        if episodes == 4:  # the run's first checkpoint, mid-training
            os.kill(os.getpid(), signal.SIGINT)
        return save_checkpoint(model, run_dir, episodes, *args)

    monkeypatch.setattr(gh_harvest.training, "save_checkpoint", pressed_while_saving)
    run = tmp_path / "run"
    code, _, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)
    assert code == 130 and "stopped after 4 episodes" in " ".join(err.split())
    assert json.loads((run / "checkpoints" / "progress.json").read_text())["episodes"] == 4


def test_ctrl_c_during_the_evaluation_of_an_extended_run_is_finished_by_resume(capsys, tmp_path, monkeypatch):
    import gh_harvest.training

    run = tmp_path / "run"
    assert run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)[0] == 0
    assert json.loads((run / "evaluation.json").read_text())["episodes"] == 3

    def pressed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gh_harvest.training, "evaluate_run", pressed)
    assert run_cli(capsys, "train", "--resume", run, "--episodes", "10", "--no-progress")[0] == 130
    assert not (run / "evaluation.json").exists(), "the 8-episode evaluation does not stand beside the 10-episode model"
    monkeypatch.undo()
    before = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
    code, _, err = run_cli(capsys, "train", "--resume", run, "--episodes", "3", "--no-progress")
    assert code == 2 and "has trained 10 episodes, more than --episodes 3" in err
    assert {path: path.read_bytes() for path in run.rglob("*") if path.is_file()} == before
    assert run_cli(capsys, "train", "--resume", run, "--no-progress")[0] == 0
    assert len(episode_rows(run)) == 10 and (run / "evaluation.json").is_file()


def test_a_ctrl_c_nothing_caught_says_so(capsys, monkeypatch):
    import gh_harvest.evaluation

    def pressed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gh_harvest.evaluation, "evaluate", pressed)
    code, _, err = run_cli(capsys, "evaluate", "--baseline", "random", "--episodes", "2")
    assert code == 130 and err.strip().endswith("gh-harvest: interrupted")


def test_ctrl_c_during_the_final_evaluation_is_finished_by_resume(capsys, tmp_path, monkeypatch):
    import gh_harvest.training

    run, evaluate_run = tmp_path / "run", gh_harvest.training.evaluate_run

    def pressed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gh_harvest.training, "evaluate_run", pressed)
    code, _, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)
    expected = f"stopped before the evaluation was written; finish it with: gh-harvest train --resume {run}"
    assert code == 130 and "".join(expected.split()) in "".join(err.split())  # however rich wraps the line
    assert (run / "model.zip").is_file() and not (run / "evaluation.json").exists()
    model = (run / "model.zip").read_bytes()
    monkeypatch.setattr(gh_harvest.training, "evaluate_run", evaluate_run)
    code, out, err = run_cli(capsys, "train", "--resume", run, "--eval-episodes", "2", "--no-progress")
    assert code == 0, err
    assert json.loads((run / "evaluation.json").read_text())["episodes"] == 2
    assert (run / "model.zip").read_bytes() == model and len(episode_rows(run)) == 8  # nothing was trained again
    assert yaml.safe_load((run / "config.yaml").read_text())["eval_episodes"] == 2
    assert (run / "command.txt").read_text().splitlines()[-1].endswith("--eval-episodes 2 --no-progress")
    # Evaluated, the run is finished: resuming it again is refused as before.
    assert "to extend it" in run_cli(capsys, "train", "--resume", run, "--no-progress")[2]


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda run: (run / "checkpoints" / "progress.json").write_text("{bad"), "checkpoint record .* is damaged"),
        (lambda run: (run / "checkpoints" / "progress.json").write_text("[]"), "checkpoint record .* is damaged"),
        (lambda run: (run / "checkpoints" / "replay_buffer.pkl").write_bytes(b"garbage"), "replay buffer .* damaged"),
        (lambda run: truncate(run / "checkpoints" / "replay_buffer.pkl", 1000), "replay buffer .* is damaged"),
        (lambda run: damage_member(run / "checkpoints" / "model_8.zip", "policy.pth"), "cannot load dqn model"),
    ],
)
def test_a_damaged_checkpoint_is_a_one_line_error_and_is_left_as_it_is(capsys, tmp_path, damage, message):
    import re

    run = tmp_path / "run"
    assert run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)[0] == 0
    damage(run)
    before = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
    code, out, err = run_cli(capsys, "train", "--resume", run, "--episodes", "10", "--no-progress")
    assert code == 2 and len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert {path: path.read_bytes() for path in run.rglob("*") if path.is_file()} == before


def truncate(path: Path, size: int) -> None:
    path.write_bytes(path.read_bytes()[:size])


def damage_member(path: Path, member: str) -> None:
    """Rewrite the zip at ``path`` with ``member`` replaced by garbage (a damaged torch file inside a sound zip)."""
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, b"garbage" if name == member else data)


def test_model_of_another_observation_space_is_refused(capsys, tmp_path):
    (tmp_path / "wide.yaml").write_text(yaml.safe_dump({"env": {"view_radius": 2}}))
    run = tmp_path / "wide"
    code, _, err = run_cli(
        capsys, "train", "--algo", "dqn", "--config", tmp_path / "wide.yaml", "--run-dir", run, *TINY
    )
    assert code == 0, err
    code, _, err = run_cli(capsys, "evaluate", "--model", run / "model.zip", "--env-id", "GreenhouseHarvest-v0")
    assert code == 2 and "shape" in err and len(err.strip().splitlines()) == 1


def test_curves_roll_over_the_last_episodes(tmp_path):
    from gh_harvest.curves import plot_curves, read_episodes, rolling

    values = np.array([1.0, 5.0, 3.0, -2.0])
    assert rolling(values, 2, np.max).tolist() == [1.0, 5.0, 5.0, 3.0]
    assert rolling(values, 3, np.min).tolist() == [1.0, 1.0, 1.0, -2.0]
    log = tmp_path / "episodes.csv"
    log.write_text("episode,return,accuracy\n1,10.0,\n2,-20.0,0.5\n")
    assert np.isnan(read_episodes(log)["accuracy"][0]) and read_episodes(log)["return"].tolist() == [10.0, -20.0]
    plot_curves(log, tmp_path / "curves.png", window=2)
    with Image.open(tmp_path / "curves.png") as picture:
        assert picture.size[0] > 500


def test_curves_of_a_first_episode_show_its_point_and_say_why_a_panel_is_empty():
    import matplotlib

    matplotlib.use("Agg")
    from gh_harvest.curves import draw_curves

    def drawn(data, logs_accuracy=True):
        axes = draw_curves(data, window=100, logs_accuracy=logs_accuracy).axes
        return [
            ([line.get_ydata().tolist() for line in axis.lines], [t.get_text() for t in axis.texts]) for axis in axes
        ]

    one = {"episode": np.array([1.0]), "return": np.array([-250.0]), "accuracy": np.array([np.nan])}
    accuracy, *returns = drawn(one)
    assert accuracy == ([], ["no value yet (no gradient step before)"])
    assert returns == [([[-250.0]], [])] * 3
    assert draw_curves(one).axes[1].lines[0].get_marker() == "."  # a lone point is drawn as a dot
    assert drawn(one, logs_accuracy=False)[0] == ([], ["not logged by this algorithm"])
    assert drawn({})[1:] == [([], ["no episode yet"])] * 3


@pytest.mark.parametrize(
    ("value", "start", "end"), [(0.001, 0.001, 0.001), ("lin_0.002", 0.002, 0.0), ("lin_0.001_0.0001", 0.001, 0.0001)]
)
def test_learning_rate_values_are_a_number_or_a_linear_schedule_to_zero_or_to_an_end(value, start, end):
    from gh_harvest.schedules import learning_rate

    rate = learning_rate(value)
    schedule = rate if callable(rate) else (lambda progress_remaining: rate)
    # SB3's progress_remaining runs from 1 (start of training) to 0 (end).
    assert schedule(1.0) == pytest.approx(start) and schedule(0.0) == pytest.approx(end)
    assert schedule(0.5) == pytest.approx((start + end) / 2)


@pytest.mark.parametrize("value", ["lin_", "lin_0.001_x", "cos_0.001", True, None])
def test_a_bad_learning_rate_value_is_a_user_error(value):
    from gh_harvest.errors import UserError
    from gh_harvest.schedules import learning_rate

    with pytest.raises(UserError, match="lin_<start>_<end>"):
        learning_rate(value)


def test_a_validated_runs_checkpoint_continues_from_its_last_weights(tmp_path, monkeypatch):
    import dataclasses

    import gh_harvest.callbacks
    from gh_harvest import run_config

    scores = iter(range(0, -100, -1))  # validation scores that only fall: the first snapshot is kept
    real = gh_harvest.callbacks.evaluate

    def falling(*args, **kwargs):
        return dataclasses.replace(real(*args, **kwargs), mean_return=next(scores))

    monkeypatch.setattr(gh_harvest.callbacks, "evaluate", falling)
    learning = {"learning_starts": 50, "batch_size": 4, "train_freq": 1}  # the weights change between checks
    flags = {"episodes": 8, "n_envs": 2, "eval_episodes": 2, "checkpoint_every": 100, "drqn": learning}
    plain = run_training(run_config.resolve("paper", None, flags), tmp_path / "plain", "test")
    validated = {**flags, "validate_every": 2, "validate_from": 2, "validation_episodes": 2}
    run_training(run_config.resolve("paper", None, validated), tmp_path / "validated", "test")
    assert json.loads((tmp_path / "validated" / "validation.json").read_text())["kept_episodes"] == 2

    def weights(path: Path) -> dict:
        return load_model(path).policy.state_dict()

    last = weights(tmp_path / "plain" / "model.zip")  # validation draws nothing from training: the same last weights
    checkpoint = weights(tmp_path / "validated" / "checkpoints" / f"model_{plain.episodes}.zip")
    kept = weights(tmp_path / "validated" / "model.zip")
    assert all(np.array_equal(last[name], checkpoint[name]) for name in last), "the checkpoint holds the last weights"
    assert not all(np.array_equal(last[name], kept[name]) for name in last), "model.zip holds the kept snapshot"


def falling_validation_scores(monkeypatch) -> None:
    """Validation scores that only fall, across every run of the test: the first snapshot validated is the best."""
    import dataclasses

    import gh_harvest.callbacks

    scores = iter(range(0, -1000, -1))
    real = gh_harvest.callbacks.evaluate

    def falling(*args, **kwargs):
        return dataclasses.replace(real(*args, **kwargs), mean_return=next(scores))

    monkeypatch.setattr(gh_harvest.callbacks, "evaluate", falling)


VALIDATED = {"episodes": 8, "n_envs": 2, "eval_episodes": 2, "checkpoint_every": 2, "validate_every": 2,
             "validate_from": 2, "validation_episodes": 2,
             "drqn": {"learning_starts": 50, "batch_size": 4}}  # fmt: skip


def test_a_resumed_validated_run_still_chooses_among_the_snapshots_before_its_stop(capsys, tmp_path, monkeypatch):
    from gh_harvest import run_config

    falling_validation_scores(monkeypatch)
    run = tmp_path / "run"

    def stop_after_the_third_check(status):
        if status["episodes"] >= 6:
            raise KeyboardInterrupt

    stopped = run_training(
        run_config.resolve("paper", None, VALIDATED), run, "test", on_progress=stop_after_the_third_check
    )
    assert stopped.interrupted and 6 <= stopped.episodes < 8
    code, _, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 0, err
    record = json.loads((run / "validation.json").read_text())
    checked = [check["training_episodes"] for check in record["checks"]]
    assert checked[:3] == [2, 4, 6] and checked[-1] >= 8, "the checks before the stop are in the run's record"
    assert record["kept_episodes"] == 2, "the best snapshot, validated before the stop, is the one kept"
    assert len(checked) == len(set(checked)), "no snapshot is validated twice"


@pytest.mark.parametrize("validated", [True, False], ids=["validated", "plain"])
def test_a_run_killed_after_its_last_checkpoint_is_finished_by_resume(capsys, tmp_path, monkeypatch, validated):
    from gh_harvest import run_config

    falling_validation_scores(monkeypatch)
    run = tmp_path / "run"
    flags = VALIDATED if validated else {**VALIDATED, "validate_every": 0}
    assert run_training(run_config.resolve("paper", None, flags), run, "test").evaluation is not None
    finished = {name: (run / name).read_bytes() for name in ("model.zip", "validation.json") if (run / name).exists()}
    # Killed right after its last checkpoint: none of the run's end files were written.
    for name in ("model.zip", "validation.json", "curves.png", "evaluation.json", "evaluation.md"):
        (run / name).unlink(missing_ok=True)
    code, out, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 0 and "from its last checkpoint" in " ".join(err.split()), err
    assert (run / "evaluation.json").is_file() and (run / "curves.png").is_file()
    kept, again = load_model(run / "model.zip"), load_model(_saved(tmp_path, finished["model.zip"]))
    assert kept._episode_num == again._episode_num == 8
    for name, weight in again.policy.state_dict().items():
        assert np.array_equal(weight, kept.policy.state_dict()[name]), f"model.zip holds the run's model ({name})"
    if validated:
        assert (run / "validation.json").read_bytes() == finished["validation.json"]
    assert len(episode_rows(run)) == 8, "nothing was trained again"


def _saved(folder: Path, data: bytes) -> Path:
    path = folder / "finished.zip"
    path.write_bytes(data)
    return path


def test_a_killed_run_whose_checkpoint_cannot_end_it_is_refused_saying_how_to_go_on(capsys, tmp_path, monkeypatch):
    from gh_harvest import run_config

    falling_validation_scores(monkeypatch)
    run = tmp_path / "run"
    assert run_training(run_config.resolve("paper", None, VALIDATED), run, "test").evaluation is not None
    (run / "model.zip").unlink()  # killed after its last checkpoint
    progress_file = run / "checkpoints" / "progress.json"
    progress = json.loads(progress_file.read_text())
    # A checkpoint from before the validation's choice was kept: the kept snapshot is not there to save.
    progress_file.write_text(json.dumps({key: value for key, value in progress.items() if key != "validation"}))
    before = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
    code, _, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 2 and "stopped before it saved its model.zip" in err and "N > 8" in err, err
    assert len(err.strip().splitlines()) == 1
    # Its checkpoint's model file is gone: said so, not the advice for a user's model path.
    (run / "checkpoints" / progress["model"]).unlink()
    progress_file.write_text(json.dumps(progress))
    code, _, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 2 and "the checkpoint's model" in err and "is missing" in err, err
    (run / "checkpoints" / progress["validation"]).write_bytes(b"not a torch file")
    code, _, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 2 and "validation record" in err and "is damaged" in err, err
    assert {path for path in run.rglob("*") if path.is_file()} <= before.keys(), "the refusals wrote nothing"


@pytest.mark.parametrize("progress", ["--progress", "--no-progress"])
def test_an_error_before_the_progress_bar_shows_is_its_one_line_alone(capsys, tmp_path, progress):
    afile = tmp_path / "afile"
    afile.touch()
    code, _, err = run_cli(capsys, "train", "--run-dir", afile, "--episodes", "2", progress)
    assert code == 2 and err == f"gh-harvest: error: {afile} exists and is not a directory; choose another --run-dir\n"


def test_a_message_is_one_line_that_quotes_its_path_as_it_is(capsys, tmp_path, monkeypatch):
    import os
    import signal

    import gh_harvest.training

    save_checkpoint = gh_harvest.training.save_checkpoint

    def pressed_while_saving(model, run_dir, episodes, *args):
        os.kill(os.getpid(), signal.SIGINT)
        return save_checkpoint(model, run_dir, episodes, *args)

    monkeypatch.setattr(gh_harvest.training, "save_checkpoint", pressed_while_saving)
    run = tmp_path / ("[bold]runs " + "x" * 90)  # longer than a terminal line, with what rich reads as markup
    code, _, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, *TINY)
    assert code == 130 and f"stopped after 4 episodes; continue with: gh-harvest train --resume {run}\n" in err, err


class Killed(BaseException):
    """A stand-in for SIGKILL: nothing in the run catches it, so it ends there, whatever it was doing."""


def validation_that_fails_at(monkeypatch, call: int, error: type[BaseException]) -> None:
    """The run's ``call``-th validation (1-based) raises ``error``; the others play as usual."""
    import gh_harvest.callbacks

    real, calls = gh_harvest.callbacks.evaluate, []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == call:
            raise error
        return real(*args, **kwargs)

    monkeypatch.setattr(gh_harvest.callbacks, "evaluate", failing)


ONE_ENV = {**VALIDATED, "n_envs": 1, "episodes": 7, "validate_every": 3, "validate_from": 3}


def test_a_check_stopped_by_ctrl_c_is_made_when_the_run_resumes(capsys, tmp_path, monkeypatch):
    from gh_harvest import run_config

    validation_that_fails_at(monkeypatch, 2, KeyboardInterrupt)  # Ctrl-C during the check at 6 episodes
    run = tmp_path / "run"
    assert run_training(run_config.resolve("paper", None, ONE_ENV), run, "test").interrupted
    monkeypatch.undo()
    assert run_cli(capsys, "train", "--resume", run, "--no-progress")[0] == 0
    record = json.loads((run / "validation.json").read_text())
    assert [check["training_episodes"] for check in record["checks"]] == [3, 6, 7]


def test_a_run_killed_during_its_final_check_is_ended_as_it_would_have_been(capsys, tmp_path, monkeypatch):
    from gh_harvest import run_config

    flags = {**ONE_ENV, "checkpoint_every": 7}  # checkpointed at its last episode, before the final check
    whole = tmp_path / "whole"
    assert run_training(run_config.resolve("paper", None, flags), whole, "test").evaluation is not None
    validation_that_fails_at(monkeypatch, 3, Killed)  # the checks at 3 and 6, then the final one at 7
    run = tmp_path / "run"
    with pytest.raises(Killed):
        run_training(run_config.resolve("paper", None, flags), run, "test")
    monkeypatch.undo()
    assert not (run / "model.zip").exists()
    assert run_cli(capsys, "train", "--resume", run, "--no-progress")[0] == 0
    record, expected = (json.loads((path / "validation.json").read_text()) for path in (run, whole))
    assert record["checks"] == expected["checks"] and record["kept_episodes"] == expected["kept_episodes"]
    kept, again = load_model(run / "model.zip").policy.state_dict(), load_model(whole / "model.zip").policy.state_dict()
    assert all(np.array_equal(kept[name], again[name]) for name in kept)


def test_a_validated_run_on_device_auto_resumes(capsys, tmp_path):
    from gh_harvest import run_config

    run = tmp_path / "run"

    def stop(status):
        if status["episodes"] >= 4:
            raise KeyboardInterrupt

    config = run_config.resolve("paper", None, {**VALIDATED, "device": "auto"})
    assert run_training(config, run, "test", on_progress=stop).interrupted
    code, _, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 0, err


@pytest.mark.parametrize("algo", ["drqn", "dqn", "recurrent-ppo"])
def test_a_resumed_run_plays_fresh_layouts_not_the_first_ones_again(tmp_path, algo):
    from gh_harvest import run_config
    from gh_harvest.algorithms import run_wrapping
    from gh_harvest.render import render_rgb
    from gh_harvest.training import _resume, continuation_seed

    flags = {"algo": algo, "episodes": 4, "n_envs": 2, "eval_episodes": 2, "checkpoint_every": 2, **FAST_PPO}
    config = run_config.resolve("paper", None, flags)
    run_training(config, tmp_path / "run", "test")
    config = {**config, "episodes": 6}
    model, progress = _resume(config, tmp_path / "run", run_wrapping(config))
    seed = continuation_seed(config, progress["episodes"])
    assert seed >= config["seed"] + config["n_envs"], "past the seeds the run's envs started with"
    draw = np.random.rand()  # the exploration draws continue from the continuation's seed, not the run's
    np.random.seed(seed)
    assert draw == np.random.rand()
    model.get_env().reset()
    played = model.get_env().unwrapped
    fresh = HarvestVecEnv(2, seed=seed)
    fresh.reset()
    first = HarvestVecEnv(2, seed=config["seed"])
    first.reset()
    for i in range(2):
        assert np.array_equal(render_rgb(played.world, i), render_rgb(fresh.world, i)), i
        assert not np.array_equal(render_rgb(played.world, i), render_rgb(first.world, i)), i
