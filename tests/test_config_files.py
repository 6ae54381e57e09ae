"""Config files and settings a user can get wrong: each is one line on stderr, exit 2, and nothing written or lost.

Non-string keys, sections that are not mappings, files that are not UTF-8, algorithm settings out of range,
non-finite numbers, an out-of-range seed and preset names that are paths. The CLI runs in-process (as in
test_cli.py) and stops at validation or at building the model: no test here trains.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest
import yaml
from cli_helpers import assert_one_line_error, run_cli

from gh_harvest import HarvestEnv
from gh_harvest.config import ConfigError, HarvestConfig
from gh_harvest.drqn import DRQN
from gh_harvest.errors import UserError
from gh_harvest.run_config import PRESETS_DIR, load_preset, resolve
from gh_harvest.vec_env import HarvestVecEnv

MODELS = Path(__file__).parent.parent / "models"
# Short enough that a check which let the run start would end quickly instead of training the paper's length.
SHORT = ["--episodes", "2", "--n-envs", "2", "--eval-episodes", "1", "--no-progress"]


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    """A fresh working directory, as the fuzz ran from (a default runs/ or tune output would land here)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def model_with_config(root: Path, config_bytes: bytes) -> Path:
    """A shipped model copied into a run directory whose ``config.yaml`` holds ``config_bytes``."""
    run = root / "m"
    run.mkdir()
    shutil.copy(MODELS / "drqn-visits.zip", run / "model.zip")
    (run / "config.yaml").write_bytes(config_bytes)
    return run / "model.zip"


# --- 1. keys that are not names --------------------------------------------------------------------------------

NON_STRING_KEYS = {
    "a number at the top": ("1: 2\n", "the key 1 is a number"),
    "a number beside a setting": ("foo: 1\n2: 3\n", "the key 2 is a number"),
    "a number in env": ("env: {1: 2}\n", "the key 1 in env is a number"),
    "a number in policy_kwargs": ("drqn: {policy_kwargs: {1: 2}}\n", "the key 1 in drqn.policy_kwargs is a number"),
    "a number in drqn": ("drqn: {1: 1}\n", "the key 1 in drqn is a number"),
    "YAML's on": ("on: 1\n", "quote a name that YAML reads as true/false"),
    "null in a section": ("drqn: {~: 1}\n", "the key None in drqn is null"),
    "a date": ("2026-01-01: 1\n", "the key 2026-01-01 is a date"),
}


@pytest.mark.parametrize("case", list(NON_STRING_KEYS))
@pytest.mark.parametrize("command", ["train", "tune"])
def test_a_key_that_is_not_a_name_is_a_one_line_error(capsys, workdir, case, command):
    text, expected = NON_STRING_KEYS[case]
    (workdir / "k.yaml").write_text(text)
    args = SHORT[:2] if command == "train" else []
    assert_one_line_error(run_cli(capsys, command, "--config", "k.yaml", *args), "k.yaml", expected)
    assert list(workdir.iterdir()) == [workdir / "k.yaml"]  # no run directory, no tune output


def test_evaluate_names_a_key_that_is_not_a_name_in_the_models_config(capsys, workdir):
    model = model_with_config(workdir, b"env: {1: 2}\n")
    result = run_cli(capsys, "evaluate", "--model", model, "--episodes", "2", "--no-progress")
    assert_one_line_error(result, "config.yaml", "the key 1 in env is a number")


# --- 2. sections that are not mappings -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("drqn: [1]\n", "drqn must be a mapping of constructor arguments, not a list"),
        ("env: [1, 2]\n", "env must be a mapping of HarvestConfig settings, not a list"),
        ("env: hello\n", "env must be a mapping of HarvestConfig settings, not a string"),
        ("recurrent-ppo: 5\n", "recurrent-ppo must be a mapping of constructor arguments, not a number"),
    ],
)
def test_a_section_that_is_not_a_mapping_is_a_one_line_error(capsys, workdir, text, expected):
    (workdir / "d.yaml").write_text(text)
    assert_one_line_error(run_cli(capsys, "train", "--config", "d.yaml", *SHORT), expected)


def test_evaluate_refuses_a_models_config_whose_env_is_not_a_mapping(capsys, workdir):
    model = model_with_config(workdir, b"env: [1, 2]\n")
    result = run_cli(capsys, "evaluate", "--model", model, "--episodes", "2", "--no-progress")
    assert_one_line_error(result, "config.yaml: env must be a mapping", "not a list")


# --- 3. files that are not UTF-8 -------------------------------------------------------------------------------

NOT_UTF8 = b"\xff\xfe\x00"


@pytest.mark.parametrize("command", [["train", "--config"], ["tune", "--config"], ["tune", "--space"]])
def test_a_file_that_is_not_utf8_is_a_one_line_error(capsys, workdir, command):
    (workdir / "u.yaml").write_bytes(NOT_UTF8)
    args = SHORT[:2] if command[0] == "train" else []
    assert_one_line_error(run_cli(capsys, *command, "u.yaml", *args), "u.yaml is not UTF-8 text")
    assert list(workdir.iterdir()) == [workdir / "u.yaml"]


def test_evaluate_says_the_models_config_is_not_utf8(capsys, workdir):
    model = model_with_config(workdir, NOT_UTF8)
    result = run_cli(capsys, "evaluate", "--model", model, "--episodes", "2", "--no-progress")
    assert_one_line_error(result, "config.yaml is not UTF-8 text")


def test_a_utf8_file_with_a_byte_order_mark_still_reads(tmp_path):
    (tmp_path / "bom.yaml").write_bytes(b"\xef\xbb\xbfepisodes: 3\n")  # as Windows editors save UTF-8
    assert resolve("paper", tmp_path / "bom.yaml")["episodes"] == 3


# --- 4. DRQN's settings out of range ---------------------------------------------------------------------------

BAD_DRQN_SETTINGS = [
    ("batch_size", 0),
    ("batch_size", -5),
    ("train_freq", 0),
    ("train_freq", -1),
    ("train_freq", (0, "episode")),
    ("n_torch_threads", 0),
    ("n_torch_threads", 1.0),  # found by tests/test_fuzz.py: torch's RuntimeError from the Python API
    ("gamma", 5.0),
    ("gamma", math.nan),
    ("tau", 2.0),
    ("tau", 0.0),
    ("exploration_initial_eps", 5.0),
    ("exploration_final_eps", -0.1),
    ("learning_starts", -10),
    ("gradient_steps", -2),
    ("buffer_size", 0),
    ("target_update_interval", 0),
    ("reward_scale", math.inf),
    ("reward_scale", 0.0),
    ("max_grad_norm", 0.0),
    ("learning_rate", math.inf),
    ("learning_rate", -1e-3),
    ("action_count_loss", math.inf),
    ("stats_window_size", 0),
]


@pytest.mark.parametrize(("name", "value"), BAD_DRQN_SETTINGS)
def test_drqn_refuses_settings_out_of_range_when_built(name, value):
    with pytest.raises(ValueError, match=f"^{name} must be .*, got "):
        DRQN("LstmQPolicy", HarvestEnv(), **{name: value})


def test_drqn_takes_the_edges_of_its_ranges():
    model = DRQN(
        "LstmQPolicy", HarvestEnv(), gamma=1.0, tau=1.0, learning_starts=0, exploration_initial_eps=1.0,
        exploration_final_eps=0.0, gradient_steps=0, max_grad_norm=math.inf, n_torch_threads=None,
        train_freq=(1, "episode"), buffer_size=1000,
    )  # fmt: skip
    assert model.gamma == 1.0 and model.max_grad_norm == math.inf


def test_drqn_keeps_sb3s_meaning_of_gradient_steps_minus_one():
    """-1: after each collection, as many gradient steps as env steps collected (SB3's OffPolicyAlgorithm)."""
    model = DRQN("LstmQPolicy", HarvestVecEnv(2, seed=0), learning_starts=16, batch_size=4, seq_len=8, burn_in=4,
                 train_freq=4, gradient_steps=-1, policy_kwargs={"net_arch": [16], "lstm_hidden_size": 16},
                 seed=0)  # fmt: skip
    model.learn(64)
    # Collections of 4 steps x 2 envs end at 8, 16, ..., 64 env steps; those past learning_starts=16 train 8 each.
    assert model._n_updates == 6 * 8


@pytest.mark.parametrize(
    "setting",
    ["batch_size: 0", "batch_size: -5", "train_freq: 0", "train_freq: -1", "n_torch_threads: 0", "gamma: 5",
     "tau: 2", "exploration_initial_eps: 5", "learning_starts: -10", "gradient_steps: -2"],
)  # fmt: skip
def test_train_refuses_drqn_settings_out_of_range_before_writing_a_run_dir(capsys, workdir, setting):
    (workdir / "b.yaml").write_text(f"drqn: {{learning_starts: 50, {setting}}}\n")
    name = setting.partition(":")[0]
    result = run_cli(capsys, "train", "--config", "b.yaml", "--run-dir", "rd", *SHORT)
    assert_one_line_error(result, "cannot build drqn from the config's drqn section", f"{name} must be")
    assert not (workdir / "rd").exists()


def test_a_run_that_force_would_replace_is_left_as_it_was_when_the_settings_are_out_of_range(capsys, workdir):
    run = workdir / "rd"
    run.mkdir()
    files = {"config.yaml": b"algo: drqn\n", "model.zip": b"the old run's model", "episodes.csv": b"episode\n1\n"}
    for name, data in files.items():
        (run / name).write_bytes(data)
    (workdir / "b.yaml").write_text("drqn: {learning_starts: 50, batch_size: 0}\n")
    result = run_cli(capsys, "train", "--config", "b.yaml", "--run-dir", run, "--force", *SHORT)
    assert_one_line_error(result, "batch_size must be a positive number")
    assert {path.name: path.read_bytes() for path in run.iterdir()} == files


# --- 5. non-finite numbers -------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan])
def test_rewards_must_be_finite(value):
    with pytest.raises(ConfigError, match="reward_goal must be a number, not infinite or NaN"):
        HarvestConfig(reward_goal=value)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("env: {reward_goal: .inf}\n", "reward_goal must be a number, not infinite or NaN"),
        ("validation_max_collisions: .nan\n", "validation_max_collisions must be a finite number"),
        ("validation_max_collisions: .inf\n", "validation_max_collisions must be a finite number"),
        ("drqn: {learning_rate: .inf}\n", "learning_rate must be a finite number"),
        ("drqn: {learning_rate: .nan}\n", "learning_rate must be a finite number"),
        ("drqn: {learning_rate: lin_inf}\n", "learning_rate must be a finite number"),
        ("drqn: {learning_rate: lin_0.001_nan}\n", "learning_rate must be a finite number"),
    ],
)
def test_train_refuses_non_finite_numbers(capsys, workdir, text, expected):
    (workdir / "n.yaml").write_text(text)
    assert_one_line_error(run_cli(capsys, "train", "--config", "n.yaml", "--run-dir", "rd", *SHORT), expected)
    assert not (workdir / "rd").exists()


# --- 6. the seed's range ---------------------------------------------------------------------------------------


def test_a_seed_above_32_bits_is_refused_as_a_seed(capsys, workdir):
    result = run_cli(capsys, "train", "--seed", str(2**32), *SHORT)
    assert_one_line_error(result, "seed must be between 0 and 4294967295, got 4294967296")
    assert "drqn section" not in result[2]
    assert resolve("paper", overrides={"seed": 2**32 - 1})["seed"] == 2**32 - 1  # the largest seed is taken


# --- 7. preset names -------------------------------------------------------------------------------------------

PRESET_NAMES = "fast, frontier-goal, multifruit, odometry, paper, ripening, rows, visits"


@pytest.mark.parametrize("name", ["../presets/paper", f"{PRESETS_DIR}/paper", "paper.yaml", ""])
def test_a_preset_is_a_name_from_the_presets_folder(name):
    with pytest.raises(UserError, match=f"unknown preset .*; available presets: {PRESET_NAMES}"):
        load_preset(name)


def test_train_refuses_a_preset_given_as_a_path(capsys, workdir):
    # A file the old lookup would have read (and refused for its own setting, not as a preset).
    (workdir / "x.yaml").write_text("episodes: 0\n")
    result = run_cli(capsys, "train", "--preset", workdir / "x", *SHORT[2:])
    assert_one_line_error(result, "unknown preset", f"available presets: {PRESET_NAMES}")


# --- --set KEY=VALUE ---------------------------------------------------------------------------------------------

BAD_SETS = {
    "no value": (["bad"], "--set takes KEY=VALUE with a dotted KEY"),
    "an empty part of the key": (["drqn..gamma=0.9"], "--set takes KEY=VALUE with a dotted KEY"),
    "not YAML": (["drqn.net_arch=[1,"], "--set drqn.net_arch: '[1,' is not a YAML value"),
    "a value, then a key inside it": (["drqn=1", "drqn.gamma=0.9"], "an earlier --set gave drqn a value"),
    "an unknown setting": (["nosuch.key=1"], "unknown setting(s) nosuch"),
    "a number YAML reads as text": (["drqn.learning_rate=3e-4"], "YAML reads a number such as 3e-4 as text: write"),
    "a non-string key in a value": (["drqn.policy_kwargs={1: 2}"], "the key 1 in drqn.policy_kwargs is a number"),
    "no value after =": (["drqn.gamma="], "--set drqn.gamma= has no value"),
    "a policy that is no name": (["drqn.policy=[1]"], "drqn.policy must be a policy's name (e.g. LstmQPolicy)"),
}


@pytest.mark.parametrize("case", list(BAD_SETS))
def test_a_bad_set_is_one_line_and_writes_nothing(capsys, workdir, case):
    items, message = BAD_SETS[case]
    flags = [part for item in items for part in ("--set", item)]
    assert_one_line_error(run_cli(capsys, "train", *flags, *SHORT, "--run-dir", workdir / "run"), message)
    assert not (workdir / "run").exists()


def test_set_reaches_any_setting_over_the_config_file_under_the_flags(capsys, workdir):
    from gh_harvest.algorithms import load_model

    (workdir / "c.yaml").write_text("drqn:\n  gamma: 0.9\nseed: 5\n")
    sets = ["drqn.gamma=0.8", "drqn.policy=GruQPolicy", "drqn.policy_kwargs.lstm_hidden_size=8", "env.max_steps=30",
            "seed=6"]  # fmt: skip
    flags = [part for item in sets for part in ("--set", item)]
    run = workdir / "run"
    code, _, err = run_cli(capsys, "train", "--preset", "paper", "--config", "c.yaml", *flags, "--seed", "7", *SHORT,
                           "--run-dir", run)  # fmt: skip
    assert code == 0, err
    saved = resolve("paper", run / "config.yaml")  # what the run recorded, rerunnable with --config
    assert yaml.safe_load((run / "config.yaml").read_text()) == saved, "complete: nothing left to the preset"
    assert saved["drqn"]["gamma"] == 0.8 and saved["drqn"]["policy"] == "GruQPolicy"
    # A dotted key sets one entry: the preset's others stay.
    assert saved["drqn"]["policy_kwargs"] == {**load_preset("paper")["drqn"]["policy_kwargs"], "lstm_hidden_size": 8}
    assert saved["env"]["max_steps"] == 30 and saved["seed"] == 7, "a flag wins over --set, --set over --config"
    assert type(load_model(run / "model.zip").policy).__name__ == "GruQPolicy"
    assert "--set drqn.policy=GruQPolicy" in (run / "command.txt").read_text()
    code, _, err = run_cli(capsys, "train", "--resume", run, "--set", "drqn.gamma=0.5")
    assert code == 2 and "drop --set" in err
