"""Fuzzing the command line (hypothesis): random YAML configs, ``--set`` pairs, map texts and damaged model zips and
checkpoints, fed to ``train``, ``evaluate`` and ``tune`` in-process. Each must end in success or in exit 2 with one
line on stderr: never a traceback, never another exit status, never a hang.

The budget is fixed and small (``derandomize``: the same examples on every run, so the suite stays fast and a
failure repeats); ``GH_HARVEST_FUZZ=N`` runs N times as many examples, drawn afresh, for a deeper search. Every
failure found is kept as a regular test (``test_refusals.py``). ``GH_HARVEST_FUZZ_LOG=FILE`` appends each command's
exit status and last line to FILE: how many examples trained, and which checks refused the others.

The values are drawn from pools that mix the valid (small, so a run that passes its checks trains in seconds) with
the wrong kinds and the absurd (sizes of 10**12 and 2**63, NaN, infinities): values that are valid but only slow (a
training budget of 10**12 episodes) are left out, since running them is no error.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import random
import shutil
import signal
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tuning_helpers import write_tiny_config

from gh_harvest import run_config
from gh_harvest.cli import main
from gh_harvest.config import HarvestConfig
from gh_harvest.drqn import DRQN
from gh_harvest.vec_env import HarvestVecEnv

SCALE = int(os.environ.get("GH_HARVEST_FUZZ", "0"))
LOG = os.environ.get("GH_HARVEST_FUZZ_LOG")  # a file to append each command's exit status and last line to
EXAMPLE_SECONDS = 120  # an example that runs longer is a hang: it fails with the example that caused it


def budget(examples: int) -> settings:
    """``examples`` fixed examples, or ``GH_HARVEST_FUZZ`` times as many random ones."""
    return settings(
        max_examples=examples * max(SCALE, 1),
        derandomize=not SCALE,
        database=None,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# --- values ----------------------------------------------------------------------------------------------------------

SMALL = st.sampled_from([-1, 0, 1, 2, 3])
ABSURD = st.sampled_from([10**12, 2**63, -(2**63), 1e308, float("inf"), float("-inf"), float("nan")])
FRACTIONS = st.sampled_from([0.0, 0.5, 1.0, -0.5, 1.5, 1e-3, -0.0])
WORDS = st.sampled_from(
    ["", " ", "x", "30", "1e-3", "0x10", "lin_0.001", "lin_0.001_0.002_3", "lin_-1", "cpu", "cuda", "cuda:7", "auto",
     "drqn", "dqn", "recurrent-ppo", "GreenhouseHarvest-v0", "GreenhouseHarvest-Rows-v0", "greenhouse-10x10", "rows",
     "random", "LstmQPolicy", "GruQPolicy", "MlpPolicy", "step", "episode", "linear", "exponential", "../x", "ü",
     "a\x00b", "B.F\n.F.\n...", "nan", "~"]
)  # fmt: skip
SCALARS = st.one_of(SMALL, FRACTIONS, WORDS, st.booleans(), st.none())


def values(absurd: bool) -> st.SearchStrategy:
    """A setting's value: mostly a scalar (an absurd size, with ``absurd``), now and then a short list or mapping."""
    scalar = st.one_of(SCALARS, ABSURD) if absurd else SCALARS
    containers = st.lists(scalar, max_size=3) | st.dictionaries(WORDS, scalar, max_size=2)
    return st.one_of(scalar, scalar, scalar, containers)


# Settings whose size an absurd value makes absurd (refused, or it would allocate it); the others are budgets and
# switches, for which an absurd value is only slow.
SIZES = {
    "run": ["n_envs", "frame_stack", "seed"],
    "env": ["height", "width", "min_fruits", "max_fruits", "min_obstacles", "max_obstacles", "capacity",
            "max_steps", "view_radius", "fruits_per_plant", "ripeness_levels", "regrow_steps", "reward_goal",
            "reward_fruit", "reward_collision", "reward_move", "ripen_prob"],
    "drqn": ["buffer_size", "batch_size", "seq_len", "burn_in", "n_steps", "learning_rate", "gamma", "tau",
             "reward_scale", "max_grad_norm", "exploration_initial_eps", "exploration_final_eps",
             "exploration_fraction", "auxiliary_targets", "n_torch_threads"],
    "policy": ["lstm_hidden_size", "n_lstm_layers", "net_arch", "q_net_arch", "lstm_only_inputs"],
    "dqn": ["buffer_size", "batch_size", "learning_rate", "gamma", "exploration_fraction"],
    "recurrent-ppo": ["n_steps", "batch_size", "learning_rate", "gae_lambda"],
}  # fmt: skip
BUDGETS = {
    "run": ["algo", "device", "env_id", "previous_action_reward", "visit_targets", "home_targets", "validate_every",
            "validate_from", "validation_episodes", "validation_max_collisions", "checkpoint_every"],
    "env": ["layout", "layout_kind", "persistent", "staggered", "pick_action"],
    "drqn": ["learning_starts", "train_freq", "gradient_steps", "target_update_interval", "exploration_decay",
             "episode_windows", "double_q", "action_count_loss", "auxiliary_loss", "policy", "replay_buffer_kwargs"],
    "policy": ["action_count_head", "optimizer_kwargs"],
    "dqn": ["learning_starts", "train_freq", "target_update_interval", "policy"],
    "recurrent-ppo": ["n_epochs", "policy"],
}  # fmt: skip
SECTION_PATHS = {"run": (), "env": ("env",), "drqn": ("drqn",), "policy": ("drqn", "policy_kwargs"),
                 "dqn": ("dqn",), "recurrent-ppo": ("recurrent-ppo",)}  # fmt: skip


# Values of the kind the paper preset's value has (a small integer for an integer...): a config of a few of them
# passes its checks often, and trains on settings no test chose.
PAPER = run_config.resolve("paper")
PLAUSIBLE_BY_KIND = {
    bool: st.booleans(),
    int: st.sampled_from([0, 1, 2, 3, 4, 8]),
    float: st.sampled_from([0.0, 0.01, 0.1, 0.5, 0.9, 1.0, 2.0]),
    str: WORDS,
    list: st.lists(st.sampled_from([1, 2, 4, 8]), max_size=2),
}


def plausible_value(path: tuple[str, ...]) -> st.SearchStrategy:
    """A value of the kind of the paper preset's value at ``path`` (any small value where it has none)."""
    value: Any = PAPER
    for key in path:
        value = value.get(key) if isinstance(value, dict) else None
    return PLAUSIBLE_BY_KIND.get(type(value), st.one_of(SMALL, FRACTIONS, st.booleans(), st.none()))


@st.composite
def settings_changes(draw, max_changes: int = 4, plausible: bool = False) -> list[tuple[tuple[str, ...], Any]]:
    """A few (path, value) changes: a known setting with a pooled value, or now and then an unknown name; with
    ``plausible``, values of the kind the paper preset has there (``plausible_value``), so that the run often trains."""
    changes = []
    for _ in range(draw(st.integers(1, max_changes))):
        section = draw(st.sampled_from(list(SECTION_PATHS)))
        absurd = not plausible and draw(st.booleans())
        names = SIZES[section] if absurd else BUDGETS[section] + SIZES[section]
        name = draw(st.sampled_from([*names * 4, "bogus_setting"]))  # an unknown name now and then
        path = (*SECTION_PATHS[section], name)
        changes.append((path, draw(plausible_value(path) if plausible else values(absurd))))
    return changes


def apply(config: dict[str, Any], changes: list[tuple[tuple[str, ...], Any]]) -> dict[str, Any]:
    for path, value in changes:
        node = config
        for key in path[:-1]:
            if not isinstance(node.get(key), dict):
                node[key] = {}
            node = node[key]
        node[path[-1]] = value
    return config


# A run that passes its checks trains one or two episodes of a tiny network in a second or so.
TINY_BASE = {
    "episodes": 1, "n_envs": 1, "eval_episodes": 1, "checkpoint_every": 1,
    "env": {"max_steps": 30},
    "drqn": {"learning_starts": 10, "batch_size": 2, "seq_len": 4, "burn_in": 1, "buffer_size": 500,
             "train_freq": 8, "policy_kwargs": {"lstm_hidden_size": 4, "net_arch": [4]}},
    "dqn": {"learning_starts": 10, "batch_size": 2, "buffer_size": 500, "policy_kwargs": {"net_arch": [4]}},
    "recurrent-ppo": {"n_steps": 8, "batch_size": 8, "n_epochs": 1, "policy_kwargs": {"lstm_hidden_size": 4}},
}  # fmt: skip


# --- running a command ------------------------------------------------------------------------------------------------


class Hang(BaseException):
    """An example ran past ``EXAMPLE_SECONDS``: not caught by the code under test, which catches Exceptions."""


@contextlib.contextmanager
def time_limit(seconds: int) -> Iterator[None]:
    def expire(signum: int, frame: Any) -> None:
        raise Hang(f"the command ran for more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def assert_success_or_one_line(capsys, *args: object) -> int:
    """Run ``gh-harvest ARGS`` in-process: it must exit 0, or 2 with one line on stderr and no traceback."""
    capsys.readouterr()
    with time_limit(EXAMPLE_SECONDS), pytest.raises(SystemExit) as exit_info:
        main([str(arg) for arg in args])
    out, err = capsys.readouterr()
    code = exit_info.value.code
    assert code in (0, 2), f"exit {code}: {err}"
    assert "Traceback" not in out + err, err
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("gh-harvest: error: "), err
    if LOG:  # what the examples came to: how many trained, which checks refused them
        with open(LOG, "a", encoding="utf-8") as log:
            log.write(f"{args[0]}\t{code}\t{err.strip().splitlines()[-1][:100] if err.strip() else ''}\n")
    return code


@pytest.fixture
def fresh(tmp_path, monkeypatch) -> Iterator[Any]:
    """``fresh()``: an empty directory per example, in a working directory of the test's own."""
    monkeypatch.chdir(tmp_path)
    counter = itertools.count()

    def make() -> Path:
        path = tmp_path / f"example-{next(counter)}"
        path.mkdir()
        return path

    return make


# --- train and tune: configs and --set pairs --------------------------------------------------------------------------


@budget(40)
@given(changes=settings_changes())
def test_train_on_a_random_config_file_succeeds_or_refuses_in_one_line(capsys, fresh, changes):
    folder = fresh()
    config = folder / "config.yaml"
    config.write_text(yaml.safe_dump(apply(json.loads(json.dumps(TINY_BASE)), changes), allow_unicode=True))
    assert_success_or_one_line(capsys, "train", "--config", config, "--run-dir", folder / "run", "--no-progress")


@budget(30)
@given(changes=settings_changes(max_changes=2, plausible=True))
def test_train_on_a_plausible_config_file_succeeds_or_refuses_in_one_line(capsys, fresh, changes):
    folder = fresh()
    config = folder / "config.yaml"
    config.write_text(yaml.safe_dump(apply(json.loads(json.dumps(TINY_BASE)), changes), allow_unicode=True))
    assert_success_or_one_line(capsys, "train", "--config", config, "--run-dir", folder / "run", "--no-progress")


YAML_TEXTS = st.one_of(
    st.sampled_from(["[", "{a: 1", "!!python/object:os.system x", "*alias", "? x", "1_000", ".inf", "0o17", "- a",
                     "'quoted'", '"\\x00"', "2026-12-21", "yes", "[-5]", "{pi: [0]}", "lin_0.001_0.002_3"]),
    values(absurd=True).map(lambda value: yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...")),
    st.text(max_size=12),
)  # fmt: skip
KNOWN_KEYS = st.sampled_from([".".join((*SECTION_PATHS[s], n)) for s in SECTION_PATHS for n in SIZES[s] + BUDGETS[s]])
MALFORMED_KEYS = st.sampled_from(["", ".", "drqn.", ".drqn", "env..x", "drqn.policy_kwargs.net_arch.0", "episodes.x",
                                  "1", "null"])  # fmt: skip
KEYS = st.one_of(KNOWN_KEYS, KNOWN_KEYS, KNOWN_KEYS, MALFORMED_KEYS)


@budget(60)
@given(pairs=st.lists(st.tuples(KEYS, YAML_TEXTS), min_size=1, max_size=3), raw=st.sampled_from([False] * 5 + [True]))
def test_train_with_random_set_pairs_succeeds_or_refuses_in_one_line(capsys, fresh, pairs, raw):
    folder = fresh()
    base = folder / "tiny.yaml"
    base.write_text(yaml.safe_dump(TINY_BASE))
    sets = [arg for key, text in pairs for arg in ("--set", text if raw else f"{key}={text}")]
    assert_success_or_one_line(capsys, "train", "--config", base, *sets, "--run-dir", folder / "run", "--no-progress")


TUNE_OPTIONS = st.lists(
    st.tuples(
        st.sampled_from(["--timeout", "--seed", "--n-jobs", "--max-trials", "--sampler", "--pruner", "--study-name"]),
        st.sampled_from(["nan", "inf", "-inf", "1e309", "-1", "0", "0.5", "3", "abc", "", " ", "tpe", "none"]),
    ),
    max_size=2,
)


@budget(12)
@given(pairs=st.lists(st.tuples(KEYS, YAML_TEXTS), max_size=2), options=TUNE_OPTIONS)
def test_tune_with_random_set_pairs_and_options_succeeds_or_refuses_in_one_line(capsys, fresh, pairs, options):
    folder = fresh()
    base = write_tiny_config(folder)  # sizes inside tuning/space.yaml's ranges, as trial 0 needs
    sets = [arg for key, text in pairs for arg in ("--set", f"{key}={text}")]
    extra = [arg for option in options for arg in option]
    assert_success_or_one_line(capsys, "tune", "--config", base, "--out", folder / "out", "--n-trials", "1",
                               "--episodes", "2", "--eval-episodes", "1", "--n-evals", "1", *sets, *extra)  # fmt: skip


# --- evaluate: map texts ----------------------------------------------------------------------------------------------

MAP_TEXTS = st.one_of(
    st.text(alphabet="BFf.#239 \n", max_size=60),
    st.lists(st.text(alphabet="BFf.#", min_size=1, max_size=6), min_size=1, max_size=6).map("\n".join),
    st.text(max_size=30),  # anything: tabs, \r, NUL, other scripts
    st.sampled_from(["B" + "." * 300, "\n".join(["B" + "." * 9] + ["." * 10] * 300), "B\x00F", "BF\r\nFF"]),
)


@budget(60)
@given(text=MAP_TEXTS, baseline=st.sampled_from(["random", "frontier", "oracle"]), compare=st.booleans())
def test_evaluate_on_a_random_map_succeeds_or_refuses_in_one_line(capsys, fresh, text, baseline, compare):
    layout = fresh() / "map.txt"
    layout.write_text(text, encoding="utf-8", errors="surrogatepass")
    flags = ["--compare" if compare else "--no-compare"]
    assert_success_or_one_line(capsys, "evaluate", "--baseline", baseline, "--layout", layout, "--episodes", "1",
                               "--no-progress", *flags)  # fmt: skip


@budget(30)
@given(text=MAP_TEXTS)
def test_train_on_a_random_map_succeeds_or_refuses_in_one_line(capsys, fresh, text):
    folder = fresh()
    config = folder / "config.yaml"
    config.write_text(yaml.safe_dump(TINY_BASE | {"env": {"max_steps": 30, "layout": text}}, allow_unicode=True))
    assert_success_or_one_line(capsys, "train", "--config", config, "--run-dir", folder / "run", "--no-progress")


# --- evaluate and resume: damaged zips ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A run directory of a tiny DRQN (config.yaml, model.zip, a checkpoint at 1 episode), trained once."""
    folder = tmp_path_factory.mktemp("tiny-run")
    config = folder / "config.yaml"
    config.write_text(yaml.safe_dump(TINY_BASE | {"episodes": 1}))
    with pytest.raises(SystemExit) as done:
        main(["train", "--config", str(config), "--run-dir", str(folder / "run"), "--no-progress"])
    assert done.value.code == 0
    return folder / "run"


DATA_KEYS = ["seq_len", "burn_in", "buffer_size", "n_envs", "policy_class", "observation_space", "action_space",
             "policy_kwargs", "_episode_num", "num_timesteps", "learning_rate", "lr_schedule", "n_steps", "gamma",
             "train_freq", "replay_buffer_kwargs", "_n_calls", "exploration_rate", "ep_info_buffer", "_total_episodes",
             "_last_obs", "bogus"]  # fmt: skip


@st.composite
def damage(draw) -> tuple[str, Any]:
    """One way a zip is damaged: cut short, bytes flipped, a member replaced or gone, its data record edited."""
    kind = draw(st.sampled_from(["truncate", "flip", "member", "drop", "data", "data-text"]))
    if kind in ("truncate", "flip"):
        return kind, (draw(st.floats(0, 1)), draw(st.integers(1, 8)), draw(st.integers(0, 2**32)))
    if kind in ("member", "drop"):
        member = draw(st.sampled_from(["data", "policy.pth", "policy.optimizer.pth", "pytorch_variables.pth",
                                       "_stable_baselines3_version", "system_info.txt"]))  # fmt: skip
        return kind, (member, draw(st.binary(max_size=64)))
    if kind == "data":
        keys = st.sampled_from(DATA_KEYS)
        return kind, draw(st.lists(st.tuples(keys, values(absurd=True)), min_size=1, max_size=3))
    return kind, draw(st.sampled_from(["", "[]", "null", "{", "1", '{"seq_len": 4}']))


def damaged(source: Path, target: Path, how: tuple[str, Any]) -> None:
    kind, detail = how
    raw = source.read_bytes()
    if kind == "truncate":
        target.write_bytes(raw[: int(len(raw) * detail[0])])
        return
    if kind == "flip":
        where, count, seed = detail
        rng = random.Random(seed)
        data = bytearray(raw)
        for _ in range(count):
            data[min(int(where * len(data)) + rng.randrange(64), len(data) - 1)] ^= 1 << rng.randrange(8)
        target.write_bytes(bytes(data))
        return
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as new:
        for item in old.infolist():
            content = old.read(item.filename)
            if kind == "drop" and item.filename == detail[0]:
                continue
            if kind == "member" and item.filename == detail[0]:
                content = detail[1]
            if item.filename == "data" and kind == "data":
                record = json.loads(content)
                for key, value in detail:
                    record[key] = value
                content = json.dumps(record).encode()  # NaN and infinities as JSON's extensions, as SB3 writes them
            if item.filename == "data" and kind == "data-text":
                content = detail.encode()
            new.writestr(item, content)


@budget(50)
@given(how=damage(), with_config=st.booleans())
def test_evaluate_a_damaged_model_zip_succeeds_or_refuses_in_one_line(capsys, fresh, tiny_run, how, with_config):
    folder = fresh()
    damaged(tiny_run / "model.zip", folder / "model.zip", how)
    if with_config:
        shutil.copy(tiny_run / "config.yaml", folder / "config.yaml")
    assert_success_or_one_line(capsys, "evaluate", "--model", folder / "model.zip", "--episodes", "1", "--no-compare",
                               "--no-progress")  # fmt: skip


@budget(15)
@given(how=damage(), part=st.sampled_from(["model", "replay_buffer.pkl", "progress.json", "trained_config.yaml"]))
def test_resume_from_a_damaged_checkpoint_succeeds_or_refuses_in_one_line(capsys, fresh, tiny_run, how, part):
    run = fresh() / "run"
    shutil.copytree(tiny_run, run)
    checkpoints = run / "checkpoints"
    target = checkpoints / (
        json.loads((checkpoints / "progress.json").read_text())["model"] if part == "model" else part
    )
    if part == "model":
        damaged(tiny_run / "checkpoints" / target.name, target, how)
    else:  # not a zip: its bytes cut short or flipped, or replaced
        kind, detail = how
        raw = target.read_bytes()
        cut = int(len(raw) * detail[0]) if kind in ("truncate", "flip") else 0
        target.write_bytes(raw[:cut] + (detail[1] if kind in ("member", "drop") else b""))
    assert_success_or_one_line(capsys, "train", "--resume", run, "--episodes", "2", "--no-progress")


# --- the Python API ---------------------------------------------------------------------------------------------------


@budget(40)
@given(changes=settings_changes(max_changes=3))
def test_the_env_and_drqn_refuse_bad_settings_with_clear_exceptions(changes):
    """Built from the Python API, a bad setting is a ``ValueError`` or ``TypeError`` (ConfigError is a ValueError),
    or one of SB3's own assertions on its arguments, with a message: never an ``AttributeError``, an ``IndexError``
    or a numpy/torch internal error."""
    config = apply({"env": {"max_steps": 30}, "drqn": dict(TINY_BASE["drqn"])}, changes)
    env, drqn = config.get("env"), config.get("drqn")
    try:
        with time_limit(EXAMPLE_SECONDS):
            if isinstance(env, dict):
                HarvestConfig.from_kwargs(**env)
            if isinstance(drqn, dict):
                DRQN(drqn.pop("policy", "LstmQPolicy"), HarvestVecEnv(1, seed=0, max_steps=30), **drqn)
    except (ValueError, TypeError, AssertionError) as error:  # SB3: "The learning rate schedule must be a float..."
        assert str(error).strip(), f"{type(error).__name__} without a message"
    except MemoryError as error:  # numpy's "Unable to allocate 2.46 TiB for an array ...": the API checks no memory
        assert "allocate" in str(error)
