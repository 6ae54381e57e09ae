"""Input that used to end in a traceback or a wrong result (issue 26), refused in one line before any work starts.

Damaged model zips, sizes the machine cannot hold, layer sizes that build no network or a constant one, numbers
Python reads other than they were written, a map or an episode too large to play, a map file recorded by a path
that means another file elsewhere, and a resumed run whose config.yaml was edited. The CLI runs in-process.
"""

from __future__ import annotations

import json
import shutil
import time
import zipfile
from pathlib import Path

import pytest
import yaml
from cli_helpers import assert_one_line_error, run_cli
from tuning_helpers import write_tiny_config

from gh_harvest import HarvestEnv, run_config
from gh_harvest.config import HarvestConfig
from gh_harvest.drqn import DRQN
from gh_harvest.errors import UserError
from gh_harvest.schedules import learning_rate
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.yaml_files import to_yaml
from tuning.cli import tune

MODELS = Path(__file__).parent.parent / "models"
SHORT = ["--episodes", "2", "--n-envs", "2", "--eval-episodes", "1", "--no-progress"]
TINY = ["--episodes", "4", "--n-envs", "2", "--eval-episodes", "1", "--checkpoint-every", "2", "--no-progress"]
SMALL_DRQN = ["--set", "drqn.learning_starts=50", "--set", "drqn.batch_size=4", "--set", "drqn.buffer_size=2000"]


def rewrite_zip(source: Path, target: Path, member: str, text: str | bytes) -> Path:
    """``source`` copied to ``target`` with ``member`` replaced by ``text``."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for item in old.infolist():
            new.writestr(item, text if item.filename == member else old.read(item.filename))
    return target


def with_data(tmp_path: Path, **changes) -> Path:
    """The shipped paper model with ``changes`` in its ``data`` record."""
    data = json.loads(zipfile.ZipFile(MODELS / "drqn-paper.zip").read("data"))
    return rewrite_zip(MODELS / "drqn-paper.zip", tmp_path / "model.zip", "data", json.dumps(data | changes))


# --- 1. a model zip whose data holds settings of the wrong kind ---------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"seq_len": "forty", "burn_in": None}, "its setting seq_len must be an integer, got 'forty'"),
        ({"burn_in": None}, "its setting burn_in must be an integer, got None"),
        ({"episode_windows": "yes"}, "its setting episode_windows must be true or false, got 'yes'"),
        ({"buffer_size": 10**15}, "not enough memory for what its settings ask"),  # its buffer, allocated on load
        # Found by tests/test_fuzz.py: SB3 asserts its schedule is a callable; n_envs 0 divided by zero.
        ({"learning_rate": None}, "The learning rate schedule must be a float or a callable, not None"),
        ({"n_envs": 0}, "its setting n_envs must be an integer >= 1, got 0"),
        # The state SB3 and DRQN save beside their settings (each a TypeError or AttributeError in a resumed learn).
        ({"num_timesteps": []}, "its setting num_timesteps must be an integer >= 0, got []"),
        ({"_n_calls": "x"}, "its setting _n_calls must be an integer >= 0, got 'x'"),
        ({"exploration_rate": "x"}, "its setting exploration_rate must be a number >= 0, got 'x'"),
        ({"ep_info_buffer": 1}, "its setting ep_info_buffer must be an object SB3 serialised, got 1"),
    ],
)
def test_evaluate_refuses_a_model_whose_settings_are_of_the_wrong_kind(capsys, tmp_path, changes, expected):
    model = with_data(tmp_path, **changes)
    result = run_cli(capsys, "evaluate", "--model", model, "--episodes", "1", "--no-compare", "--no-progress")
    assert_one_line_error(result, f"cannot load drqn model {model}", expected)


@pytest.mark.parametrize(
    ("member", "content"),
    # b"M", found by tests/test_fuzz.py, was a struct.error in torch's unpickler; the others were refused already.
    [("policy.pth", b"M"), ("policy.pth", b""), ("data", b"[]"), ("data", b'{"seq_len": 4}')],
)
def test_evaluate_refuses_a_model_zip_with_a_damaged_member_in_one_line(capsys, tmp_path, member, content):
    model = rewrite_zip(MODELS / "drqn-paper.zip", tmp_path / "model.zip", member, content)
    result = run_cli(capsys, "evaluate", "--model", model, "--episodes", "1", "--no-compare", "--no-progress")
    assert_one_line_error(result, str(model))


# --- 2. sizes the machine cannot hold -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("setting", "part", "remedy"),
    [
        ("drqn.buffer_size=100000000000", "replay buffer", "lower drqn.buffer_size"),  # 2.46 TiB: numpy's traceback
        ("drqn.policy_kwargs.lstm_hidden_size=99999999", "networks", "lower drqn.policy_kwargs"),  # torch's
        ("drqn.batch_size=100000000", "training batch", "lower drqn.batch_size"),  # at the first sample, 34 s in
        ("dqn.buffer_size=100000000000", "replay buffer", "lower dqn.buffer_size"),
        ("recurrent-ppo.n_steps=10000000000", "rollout buffer", "lower recurrent-ppo.n_steps"),
        # numpy's "array is too big" ValueError, and frame stacks a message that named --n-envs.
        (f"n_envs={2**63 - 1}", "greenhouses", "lower n_envs"),
        (f"dqn.frame_stack={2**63 - 1}", "frame stack", "lower frame_stack"),
        ("dqn.frame_stack=1000000000000", "frame stack", "lower frame_stack"),
    ],
)
def test_a_size_the_machine_cannot_hold_is_refused_before_the_run_starts(capsys, tmp_path, setting, part, remedy):
    run = tmp_path / "run"
    algo = setting.split(".")[0] if "." in setting else "drqn"
    setting = setting.removeprefix("dqn.") if "frame_stack" in setting else setting  # a run setting of dqn runs
    started = time.perf_counter()
    flags = ["--episodes", "2", "--eval-episodes", "1", "--no-progress"]  # the preset's n_envs, or the setting's
    result = run_cli(capsys, "train", "--algo", algo, "--set", setting, "--run-dir", run, *flags)
    assert_one_line_error(result, f"this {algo} run needs about", part, "is available", remedy)
    assert not run.exists() and time.perf_counter() - started < 30


# --- 3, 4. layer sizes that build no network, or one whose Q-values are its bias -----------------------------------


@pytest.mark.parametrize(
    ("setting", "expected"),
    [
        ("drqn.policy_kwargs.net_arch=[-5]", "net_arch must list positive layer sizes, got [-5]"),  # torch's error
        ("drqn.policy_kwargs.q_net_arch=[0]", "q_net_arch must list positive layer sizes, got [0]"),  # trained, exit 0
        ("drqn.policy_kwargs.net_arch=[16, 0]", "net_arch must list positive layer sizes, got [16, 0]"),
        ("drqn.policy_kwargs.lstm_hidden_size=0", "lstm_hidden_size must be a positive integer, got 0"),
        ("drqn.policy_kwargs.n_lstm_layers=0", "n_lstm_layers must be a positive integer, got 0"),
        ("dqn.policy_kwargs.net_arch=[0]", "policy_kwargs.net_arch must list positive layer sizes, got [0]"),
        ("dqn.policy_kwargs.net_arch=[-5]", "policy_kwargs.net_arch must list positive layer sizes, got [-5]"),
        ("recurrent-ppo.policy_kwargs.net_arch={pi: [0], vf: [8]}", "net_arch.pi must list positive layer sizes"),
        ("recurrent-ppo.policy_kwargs.lstm_hidden_size=0", "lstm_hidden_size must be a positive integer, got 0"),
    ],
)
def test_a_layer_size_that_is_not_positive_is_refused(capsys, tmp_path, setting, expected):
    algo = setting.split(".")[0]
    result = run_cli(capsys, "train", "--algo", algo, "--set", setting, "--run-dir", tmp_path / "run", *SHORT)
    assert_one_line_error(result, f"cannot build {algo} from the config's {algo} section", expected)
    assert not (tmp_path / "run").exists()


def test_drqn_refuses_a_zero_width_q_head_from_the_python_api():
    with pytest.raises(ValueError, match=r"q_net_arch must list positive layer sizes, got \[0\]"):
        DRQN("LstmQPolicy", HarvestVecEnv(2, seed=0), policy_kwargs={"q_net_arch": [0]})


# --- 5, 6. numbers Python reads other than they were written -------------------------------------------------------


@pytest.mark.parametrize("schedule", ["lin_0.001_0.002_3", "lin_1_000_000", "lin_-0.001", "lin_0", "lin_nan"])
def test_a_learning_rate_schedule_is_read_strictly(schedule):
    # float("0.002_3") is 0.0023: lin_0.001_0.002_3 ran from 0.001 to 0.0023 without a word.
    with pytest.raises(UserError, match=r"learning_rate must be .* lin_<start>_<end> \(start > 0, end >= 0"):
        run_config.resolve("paper", settings={"drqn": {"learning_rate": schedule}})


def test_lin_schedules_as_written_still_read():
    for schedule, (start, end) in {"lin_0.001": (0.001, 0.0), "lin_1.0e-3_2e-4": (0.001, 0.0002)}.items():
        rate = learning_rate(schedule)
        assert (rate(1.0), rate(0.0)) == pytest.approx((start, end))


@pytest.mark.parametrize("timeout", [float("nan"), float("inf")])
def test_tune_refuses_a_timeout_that_is_no_number_of_seconds(tmp_path, timeout):
    # --timeout -1 was refused and --timeout nan ran.
    with pytest.raises(UserError, match=r"--timeout must be a positive number of seconds \(leave it out for no limit"):
        tune(out=tmp_path / "out", config=write_tiny_config(tmp_path), timeout=timeout)
    assert not (tmp_path / "out").exists()


def test_tune_refuses_a_nan_timeout_from_the_command_line(capsys, tmp_path):
    result = run_cli(
        capsys, "tune", "--out", tmp_path / "out", "--config", write_tiny_config(tmp_path), "--timeout", "nan"
    )
    assert_one_line_error(result, "--timeout must be a positive number of seconds (leave it out for no limit), got nan")


# --- 7. a map file recorded by its path ------------------------------------------------------------------------------

MAP = "B.F.\n.#..\nF..F\n"
OTHER_MAP = "B...\n....\n...F\nF...\n"


def test_a_map_file_is_recorded_as_its_map_so_the_run_repeats_from_anywhere(tmp_path, monkeypatch):
    here, elsewhere = tmp_path / "here", tmp_path / "elsewhere"
    for folder, text in ((here, MAP), (elsewhere, OTHER_MAP)):
        folder.mkdir()
        (folder / "map.txt").write_text(text)  # the same name, another map
    monkeypatch.chdir(here)
    config = run_config.resolve("paper", settings={"env": {"layout": "map.txt"}})
    recorded = yaml.safe_load(to_yaml(config))
    assert recorded["env"]["layout"] == MAP.strip()  # the map itself, as a block of rows in config.yaml
    assert "layout: |" in to_yaml(config)
    monkeypatch.chdir(elsewhere)  # evaluated or rerun from here, the recorded config plays the first map
    assert HarvestConfig.from_kwargs(**recorded["env"]).layout == MAP.strip()
    assert run_config.resolve("paper", settings={"env": recorded["env"]})["env"]["layout"] == MAP.strip()


def test_a_named_layout_and_a_map_text_are_recorded_as_given(tmp_path):
    for layout in ("greenhouse-10x10", MAP):
        assert run_config.resolve("paper", settings={"env": {"layout": layout}})["env"]["layout"] == layout


# --- 8. a map or an episode too large to play ------------------------------------------------------------------


def test_a_map_larger_than_256_cells_a_side_is_refused_before_it_is_read_into_a_grid(capsys, tmp_path):
    big = tmp_path / "big.txt"
    big.write_text("BFF" + "." * 2997 + "\n" + ("." * 3000 + "\n") * 2999)  # 3000x3000: 2.9 GB for the planners
    started = time.perf_counter()
    result = run_cli(capsys, "evaluate", "--baseline", "frontier", "--layout", big, "--episodes", "1", "--no-progress")
    assert_one_line_error(result, "the map is 3000x3000 cells; a greenhouse has at most 256 cells a side")
    assert time.perf_counter() - started < 30
    with pytest.raises(ValueError, match="at most 256 cells a side"):
        HarvestEnv().reset(seed=0, options={"layout": "BFF" + "." * 297})


def test_a_regrowth_longer_than_the_worlds_counter_is_refused(capsys, tmp_path):
    # An OverflowError from numpy's int32 countdown.
    result = run_cli(capsys, "train", "--set", f"env.regrow_steps={2**63 - 1}", "--run-dir", tmp_path / "run", *SHORT)
    assert_one_line_error(result, "regrow_steps must be between 0 and 2147483646")


def test_an_episode_longer_than_a_million_steps_is_refused(capsys, tmp_path):
    result = run_cli(capsys, "train", "--set", "env.max_steps=1000000000000", "--run-dir", tmp_path / "run", *SHORT)
    assert_one_line_error(result, "max_steps must be between 1 and 1000000, got 1000000000000")
    assert HarvestConfig(max_steps=1_000_000).max_steps == 1_000_000


# --- 9. a resumed run whose config.yaml no longer matches its checkpoints --------------------------------------


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    """A tiny DRQN run that trained its 4 episodes: ``--resume --episodes 6`` extends it from its checkpoint."""
    from gh_harvest.cli import main

    run = tmp_path_factory.mktemp("trained") / "run"
    with pytest.raises(SystemExit) as done:
        main(["train", "--run-dir", str(run), *TINY, *SMALL_DRQN])
    assert done.value.code == 0
    return run


def copy_run(run: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    return copy


def test_resume_refuses_a_config_yaml_edited_since_the_checkpoint_naming_the_keys(capsys, tmp_path, trained_run):
    run = copy_run(trained_run, tmp_path)
    config = yaml.safe_load((run / "config.yaml").read_text())
    config["env"]["reward_goal"] = 99999.0
    config["drqn"]["policy_kwargs"]["lstm_hidden_size"] = 32
    (run / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    before = {path: path.read_bytes() for path in run.rglob("*") if path.is_file() and path.name != "config.yaml"}
    result = run_cli(capsys, "train", "--resume", run, "--episodes", "6", "--no-progress")
    assert_one_line_error(
        result,
        "no longer matches the one its checkpoints were trained with",
        "drqn.policy_kwargs.lstm_hidden_size (trained 64, now 32)",
        "env.reward_goal (trained 1000.0, now 99999.0)",
        "gh-harvest train --config",
    )
    assert {path: path.read_bytes() for path in before} == before  # nothing of the run was touched


def test_resume_refuses_a_checkpoint_whose_state_is_of_the_wrong_kind(capsys, tmp_path, trained_run):
    # Found by tests/test_fuzz.py: "num_timesteps": [] loaded, then failed in SB3's learn with a TypeError.
    run = copy_run(trained_run, tmp_path)
    model = run / "checkpoints" / json.loads((run / "checkpoints" / "progress.json").read_text())["model"]
    data = json.loads(zipfile.ZipFile(model).read("data"))
    rewrite_zip(trained_run / "checkpoints" / model.name, model, "data", json.dumps(data | {"num_timesteps": []}))
    result = run_cli(capsys, "train", "--resume", run, "--episodes", "6", "--no-progress")
    assert_one_line_error(result, f"cannot load drqn model {model}: its setting num_timesteps must be an integer")


def test_resume_takes_what_it_may_change_in_config_yaml_or_as_flags(capsys, tmp_path, trained_run):
    run = copy_run(trained_run, tmp_path)
    config = yaml.safe_load((run / "config.yaml").read_text())
    config |= {"episodes": 6, "eval_episodes": 2, "checkpoint_every": 3, "device": "cpu"}  # all a resume may change
    (run / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    code, _, err = run_cli(capsys, "train", "--resume", run, "--checkpoint-every", "1", "--no-progress")
    assert code == 0, err
    assert json.loads((run / "checkpoints" / "progress.json").read_text())["episodes"] == 6
