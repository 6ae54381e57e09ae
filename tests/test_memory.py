"""What a run will allocate, measured against the memory free: the estimates are the buffers' real sizes, sizes the
machine cannot hold are refused in one line before anything is allocated, and the presets pass."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_one_line_error, run_cli

import gh_harvest.algorithms
from gh_harvest import run_config
from gh_harvest.algorithms import build_algorithm, config_memory, run_wrapping
from gh_harvest.errors import UserError
from gh_harvest.make import make_vec_env
from gh_harvest.memory import available_memory, format_bytes

SHORT = ["--episodes", "2", "--n-envs", "2", "--eval-episodes", "1", "--no-progress"]
SMALL = {
    "drqn": {"buffer_size": 600, "batch_size": 4, "policy_kwargs": {"lstm_hidden_size": 8, "n_lstm_layers": 2}},
    "dqn": {"buffer_size": 600, "batch_size": 4},
    "recurrent-ppo": {"n_steps": 16, "batch_size": 8, "policy_kwargs": {"lstm_hidden_size": 8}},
}


def small_run(algo: str, **extra) -> tuple[dict, object]:
    overrides = {"algo": algo, "n_envs": 3, **extra}
    config = run_config.resolve("paper", overrides=overrides, settings={algo: SMALL[algo]})
    return config, make_vec_env(config["n_envs"], seed=0, env_kwargs=config["env"], **run_wrapping(config))


def per_step_arrays(buffer, steps: int) -> int:
    """Bytes of the buffer's arrays that hold a row per stored step (its first axis): what the estimate counts."""
    return sum(value.nbytes for value in vars(buffer).values() if isinstance(value, np.ndarray) and len(value) == steps)


@pytest.mark.parametrize(
    ("algo", "extra"),
    [("drqn", {}), ("drqn", {"visit_targets": True}), ("drqn", {"previous_action_reward": True}), ("dqn", {})],
)
def test_the_replay_estimate_is_what_the_replay_buffer_allocates(algo, extra):
    config, venv = small_run(algo, **extra)
    model = build_algorithm(config, venv, seed=0)
    model.learn(8)  # DRQN allocates its LSTM-state arrays at the first stored step
    buffer = model.replay_buffer
    assert config_memory(config, venv).parts["replay buffer"][0] == per_step_arrays(buffer, buffer.buffer_size)


def test_the_rollout_estimate_is_what_recurrent_ppos_buffer_allocates():
    config, venv = small_run("recurrent-ppo")
    buffer = build_algorithm(config, venv, seed=0).rollout_buffer
    assert config_memory(config, venv).parts["rollout buffer"][0] == per_step_arrays(buffer, buffer.buffer_size)


@pytest.mark.parametrize("algo", ["drqn", "dqn", "recurrent-ppo"])
def test_the_network_estimate_counts_the_weights_five_times(algo):
    config, venv = small_run(algo)
    model = build_algorithm(config, venv, seed=0)
    online = sum(p.numel() for name, p in model.policy.named_parameters() if "target" not in name)
    estimate = config_memory(config, venv).parts["networks"][0]
    # Online weights, gradients, Adam's two moments and the target copy (RecurrentPPO has none: a bound above).
    assert estimate == pytest.approx(5 * 4 * online, rel=0.05) or (algo == "recurrent-ppo" and estimate > 16 * online)


@pytest.mark.parametrize("preset", ["paper", "odometry", "visits"])
def test_the_presets_need_well_under_a_gigabyte(preset):
    config = run_config.resolve(preset)
    venv = make_vec_env(config["n_envs"], seed=0, env_kwargs=config["env"], **run_wrapping(config))
    memory = config_memory(config, venv)
    assert memory.total < 0.5e9, memory.parts  # the paper's 200,000-step buffer is about 120 MB
    memory.check(1e9)


@pytest.mark.parametrize(
    ("setting", "part", "remedy"),
    [
        ("drqn.buffer_size=100000000000", "replay buffer", "lower drqn.buffer_size"),  # 2.46 TiB, at numpy
        ("drqn.policy_kwargs.lstm_hidden_size=99999999", "networks", "lower drqn.policy_kwargs"),  # at torch
        ("drqn.batch_size=100000000", "training batch", "lower drqn.batch_size"),  # at the first sample, 34 s in
    ],
)
def test_a_size_the_machine_cannot_hold_is_refused_before_the_run_starts(capsys, tmp_path, setting, part, remedy):
    run = tmp_path / "run"
    result = run_cli(capsys, "train", "--set", setting, "--run-dir", run, *SHORT)
    assert_one_line_error(result, "this drqn run needs about", part, "is available", remedy)
    assert not run.exists()


def test_the_check_is_against_the_memory_free_now(capsys, tmp_path, monkeypatch):
    # A buffer of 1,000,000 steps (220 B each with this network) is refused with 100 MB free, and built with 10 GB.
    config, venv = small_run("drqn")
    config["drqn"] |= {"buffer_size": 1_000_000}
    monkeypatch.setattr(gh_harvest.algorithms, "available_memory", lambda: 100_000_000)
    refused = r"needs about 220 MB of memory \(.*replay buffer 220 MB.*\), but 100 MB is available; lower drqn.buffer"
    with pytest.raises(UserError, match=refused):
        build_algorithm(config, venv, seed=0)
    monkeypatch.setattr(gh_harvest.algorithms, "available_memory", lambda: 10_000_000_000)
    assert build_algorithm(config, venv, seed=0).buffer_size == 1_000_000


def test_other_algorithms_sizes_are_refused_too(capsys, tmp_path):
    for algo, setting in (
        ("dqn", "dqn.buffer_size=100000000000"),
        ("recurrent-ppo", "recurrent-ppo.n_steps=10000000000"),
    ):
        result = run_cli(capsys, "train", "--algo", algo, "--set", setting, "--run-dir", tmp_path / algo, *SHORT)
        assert_one_line_error(result, f"this {algo} run needs about", f"lower {setting.split('=')[0]}")


def test_available_memory_reads_this_machine():
    free = available_memory()
    total = Path("/proc/meminfo").read_text().split()[1] if Path("/proc/meminfo").is_file() else None
    assert free is not None and free > 0
    assert total is None or free <= int(total) * 1024


def test_an_absurd_number_of_layers_is_counted_not_looped_over():
    # The estimate itself must not hang on n_lstm_layers: 10**12 (the refusal follows it).
    config, venv = small_run("drqn")
    config["drqn"]["policy_kwargs"] |= {"n_lstm_layers": 10**12}
    assert config_memory(config, venv).parts["networks"][0] > 10**15


def test_sizes_read_as_people_write_them():
    assert [format_bytes(n) for n in (616, 123_400_000, 2.46e12, 8e17)] == ["616 B", "123 MB", "2.46 TB", "800 PB"]
