"""What SB3 and gymnasium users bring with them holds here: SB3's rollout tags for the baselines, gym.make's
``max_episode_steps``, ``SubprocVecEnv`` on the id the README gives, validation in TensorBoard, help texts."""

from __future__ import annotations

import json
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from cli_helpers import run_cli
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from gh_harvest.config import ConfigError
from tuning.study import trial_sampler_seed

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--episodes", "8", "--n-envs", "2", "--eval-episodes", "2", "--checkpoint-every", "4", "--no-progress"]
FAST_PPO = {"recurrent-ppo": {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "policy_kwargs": {"lstm_hidden_size": 8}}}
NEVER_ENDS = "BFF."  # action 0 (up) walks off the field on every step: the episode runs to its limit


def scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """Every TensorBoard scalar of a run directory, by tag: (step, value) in order."""
    found: dict[str, list[tuple[int, float]]] = {}
    for events in sorted((run_dir / "tb").rglob("events.out.tfevents.*")):
        accumulator = EventAccumulator(str(events))
        accumulator.Reload()
        for tag in accumulator.Tags()["scalars"]:
            found.setdefault(tag, []).extend((event.step, event.value) for event in accumulator.Scalars(tag))
    return found


@pytest.mark.parametrize("algo", ["dqn", "recurrent-ppo"])
def test_the_sb3_baselines_log_sb3s_episode_return_and_length(capsys, tmp_path, algo):
    config = tmp_path / "fast.yaml"
    config.write_text(yaml.safe_dump(FAST_PPO))
    run = tmp_path / algo
    code, _, err = run_cli(capsys, "train", "--algo", algo, "--config", config, "--run-dir", run, *TINY)
    assert code == 0, err
    logged = scalars(run)
    assert {"rollout/ep_rew_mean", "rollout/ep_len_mean"} <= logged.keys()
    lengths = [value for _, value in logged["rollout/ep_len_mean"]]
    assert all(1 <= value <= 200 for value in lengths)  # VecMonitor's lengths of 200-step greenhouses


def play_up(env: gym.Env) -> tuple[int, bool]:
    """Steps until the episode of ``NEVER_ENDS`` ends, and whether it was truncated."""
    env.reset(seed=0, options={"layout": NEVER_ENDS})
    for step in range(1, 10_000):
        _, _, terminated, truncated, _ = env.step(0)
        if terminated or truncated:
            return step, truncated
    raise AssertionError("the episode never ended")


@pytest.mark.parametrize(
    ("kwargs", "limit"),
    [({}, 200), ({"max_steps": 300}, 300), ({"max_episode_steps": 50}, 50), ({"max_episode_steps": 200}, 200)],
)
def test_gym_make_says_where_episodes_end_in_env_spec(kwargs, limit):
    env = gym.make("GreenhouseHarvest-v0", **kwargs)
    assert env.spec.max_episode_steps == limit
    assert play_up(env) == (limit, True)
    again = gym.make(env.spec)  # a spec recreates the same env, wrappers included
    assert again.spec.max_episode_steps == limit and play_up(again) == (limit, True)


def test_a_variants_own_limit_is_in_its_spec():
    assert gym.make("GreenhouseHarvest-Rows-v0").spec.max_episode_steps == 800


def test_a_max_episode_steps_the_greenhouse_would_never_reach_is_refused_in_one_line():
    with pytest.raises(ConfigError, match=r"max_episode_steps=500 .* max_steps=200; pass max_steps=500 instead"):
        gym.make("GreenhouseHarvest-v0", max_episode_steps=500)
    with pytest.raises(ConfigError, match="max_episode_steps"):  # gymnasium's vector env takes no TimeLimit either
        gym.make_vec("GreenhouseHarvest-v0", num_envs=2, max_episode_steps=500)


def readme_subprocess_id() -> str:
    """The env id the README's ``SubprocVecEnv`` example passes to SB3's ``make_vec_env``."""
    for line in (ROOT / "README.md").read_text().splitlines():
        found = re.search(r"make_vec_env\(\"([^\"]+)\".*vec_env_cls=SubprocVecEnv", line)
        if found:
            return found.group(1)
    raise AssertionError("the README shows no make_vec_env(..., vec_env_cls=SubprocVecEnv) example")


@pytest.mark.parametrize("start_method", ["spawn", "forkserver"])
def test_subproc_vec_env_works_with_the_id_the_readme_gives(start_method):
    # Fresh processes (spawn, forkserver: SB3's default on Linux) import only what the id names.
    venv = make_vec_env(readme_subprocess_id(), n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": start_method})  # fmt: skip
    try:
        obs = venv.reset()
        assert obs.shape == (2, 3, 3, 3)
        obs, rewards, dones, infos = venv.step(np.array([0, 1]))
        assert rewards.shape == (2,) and all("load" in info for info in infos)
    finally:
        venv.close()


def test_validation_checks_reach_tensorboard_as_they_reach_validation_json(capsys, tmp_path):
    settings = {"validate_every": 2, "validate_from": 2, "validation_episodes": 2,
                "drqn": {"learning_starts": 50, "batch_size": 4}}  # fmt: skip
    config = tmp_path / "validated.yaml"
    config.write_text(yaml.safe_dump(settings))
    run = tmp_path / "run"
    code, _, err = run_cli(capsys, "train", "--config", config, "--run-dir", run, *TINY)
    assert code == 0, err
    checks = json.loads((run / "validation.json").read_text())["checks"]
    logged = scalars(run)
    assert [value for _, value in logged["validation/training_episodes"]] == [c["training_episodes"] for c in checks]
    for key in ("mean_return", "success_rate", "collisions_per_episode", "fruits_per_100_steps"):
        assert [value for _, value in logged[f"validation/{key}"]] == pytest.approx([c[key] for c in checks])


def test_tune_help_says_how_trials_are_seeded_as_the_code_seeds_them(capsys):
    code, out, _ = run_cli(capsys, "tune", "--help")
    assert code == 0
    text = " ".join(re.sub(r"[│╭╮╰╯─]", " ", out).split())
    assert "trial n's sampler is seeded n + seed * 0x9E3779B9 mod 2^32" in text and "seed + n" not in text
    for seed, n in ((0, 0), (0, 7), (1, 3), (2**32 - 1, 2**40)):
        assert trial_sampler_seed(seed, n) == (n + seed * 0x9E3779B9) % 2**32
