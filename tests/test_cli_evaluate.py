"""``gh-harvest evaluate``: models of another variant, output paths checked before anything runs, and records
that say which layouts were played and what produced them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import typer
import yaml
from test_cli import run_cli

import gh_harvest.evaluation
from gh_harvest import VARIANTS, HarvestConfig
from gh_harvest.cli import app
from gh_harvest.drqn import DRQN
from gh_harvest.errors import UserError
from gh_harvest.evaluation import evaluate
from gh_harvest.evaluation_report import write_evaluation
from gh_harvest.make import make_vec_env
from gh_harvest.planners import make_planner
from gh_harvest.seeds import EVAL_SEED_START

MULTI_FRUIT = "GreenhouseHarvest-MultiFruit-v0"
QUICK = ["--episodes", "5", "--no-progress", "--no-compare"]


def assert_one_line_error(code: int, out: str, err: str, *expected: str) -> None:
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("gh-harvest: error: ") and "Traceback" not in err + out
    for text in expected:
        assert text in err, (text, err)


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, Path]:
    """Tiny DRQN models (untrained: only their spaces matter) of GreenhouseHarvest-v0 (4 actions) and of the
    MultiFruit variant (5: a pick action), each alone in a directory (no run config: the env defaults to v0)."""
    root = tmp_path_factory.mktemp("models")
    paths = {}
    for name, env_kwargs in (("v0", {}), ("multi", VARIANTS[MULTI_FRUIT])):
        venv = make_vec_env(2, seed=0, env_kwargs=env_kwargs)
        model = DRQN("LstmQPolicy", venv, learning_starts=10**6, seq_len=8, burn_in=4, seed=0,
                     policy_kwargs={"net_arch": [16], "lstm_hidden_size": 16})  # fmt: skip
        (root / name).mkdir()
        paths[name] = root / name / "model.zip"
        model.save(paths[name])
        venv.close()
    return paths


@pytest.fixture
def no_evaluation(monkeypatch):
    """Fail the test if any episode is played: the input must be refused before the evaluation runs."""

    def refuse(*args, **kwargs):
        raise AssertionError("the evaluation ran before the bad input was refused")

    monkeypatch.setattr(gh_harvest.evaluation, "evaluate", refuse)


# --- 1. a model of another variant's action space -----------------------------------------------


def test_a_model_with_a_pick_action_is_refused_on_the_base_env(capsys, models):
    code, out, err = run_cli(capsys, "evaluate", "--model", models["multi"], "--env-id", "GreenhouseHarvest-v0",
                             *QUICK)  # fmt: skip
    assert_one_line_error(code, out, err, "Discrete(5)", "Discrete(4)", f"--env-id {MULTI_FRUIT}")


def test_a_base_env_model_is_refused_on_the_multi_fruit_variant(capsys, models):
    code, out, err = run_cli(capsys, "evaluate", "--model", models["v0"], "--env-id", MULTI_FRUIT, *QUICK)
    assert_one_line_error(code, out, err, "Discrete(4)", "Discrete(5)", "GreenhouseHarvest-v0")


def test_a_variant_s_model_plays_its_variant_without_env_id_or_run_config(capsys, models, tmp_path):
    record_path = tmp_path / "m.json"
    # No config.yaml beside it: the zip's inputs record the greenhouse it trained on.
    code, _, err = run_cli(capsys, "evaluate", "--model", models["multi"], "--json", record_path, *QUICK)
    assert code == 0, err
    assert json.loads(record_path.read_text())["env_id"] == MULTI_FRUIT


def test_a_model_on_its_own_variant_is_evaluated(capsys, models, tmp_path):
    record_path = tmp_path / "m.json"
    code, _, err = run_cli(capsys, "evaluate", "--model", models["multi"], "--env-id", MULTI_FRUIT,
                           "--json", record_path, *QUICK)  # fmt: skip
    assert code == 0, err
    record = json.loads(record_path.read_text())
    assert record["env_id"] == MULTI_FRUIT and record["model"] == str(models["multi"])
    assert "baseline" not in record and set(record["agents"]) == {"drqn"}


def test_the_library_evaluate_refuses_another_action_space_as_well(models):
    model = DRQN.load(models["multi"], device="cpu")
    with pytest.raises(UserError, match="action space"):
        evaluate(model, 2)


# --- 1b. the env id: one the registry has ------------------------------------------------------

ENV_IDS = "GreenhouseHarvest-MultiFruit-v0, GreenhouseHarvest-Ripening-v0, GreenhouseHarvest-Rows-v0, "


@pytest.mark.parametrize("saved", ["Nope-v0", 5, ["a"], "", "CartPole-v1"])
def test_a_run_config_with_a_bad_env_id_is_refused_naming_the_valid_ones(capsys, models, tmp_path, no_evaluation,
                                                                          saved):  # fmt: skip
    # The run config's env section is what is played: a bad env_id beside it was recorded in the --json output.
    (tmp_path / "model.zip").write_bytes(models["v0"].read_bytes())
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"env_id": saved, "env": {}}))
    record = tmp_path / "r.json"
    code, out, err = run_cli(capsys, "evaluate", "--model", tmp_path / "model.zip", "--json", record, *QUICK)
    assert_one_line_error(code, out, err, str(tmp_path / "config.yaml"), repr(saved), ENV_IDS, "--env-id")
    assert not record.exists()


@pytest.mark.parametrize("env_id", ["", "Nope-v0", "CartPole-v1"])
def test_a_bad_env_id_option_is_refused_naming_the_valid_ones(capsys, models, no_evaluation, env_id):
    for source in (["--model", models["v0"]], ["--baseline", "frontier"]):
        code, out, err = run_cli(capsys, "evaluate", *source, "--env-id", env_id, *QUICK)
        assert_one_line_error(code, out, err, f"--env-id {env_id!r}", ENV_IDS)


# --- 2. output paths and the seed, checked up front ---------------------------------------------


BAD_OUTPUTS = {
    "json in a missing directory": (["--json", "{tmp}/nodir/x.json"], "there is no directory"),
    "json is a directory": (["--json", "{tmp}"], "is a directory"),
    "gif in a missing directory": (["--gif", "{tmp}/nodir/x.gif"], "there is no directory"),
    "gif is a directory": (["--gif", "{tmp}"], "is a directory"),
    "gif not named .gif": (["--gif", "{tmp}/x.png"], ".gif"),
    "json and gif the same file": (["--json", "{tmp}/x.gif", "--gif", "{tmp}/x.gif"], "different paths"),
    "json over the layout file": (["--layout", "{tmp}/map.txt", "--json", "{tmp}/map.txt", "--force"], "--layout"),
    "negative seed": (["--seed", "-1"], ">= 0"),
}


@pytest.mark.parametrize("case", list(BAD_OUTPUTS))
def test_bad_outputs_and_seeds_are_refused_before_anything_runs(capsys, tmp_path, no_evaluation, case):
    (tmp_path / "map.txt").write_text("B.F.F\n.....\n")
    args, expected = BAD_OUTPUTS[case]
    code, out, err = run_cli(capsys, "evaluate", "--baseline", "random", *QUICK,
                             *[arg.format(tmp=tmp_path) for arg in args])  # fmt: skip
    assert_one_line_error(code, out, err, expected)
    assert (tmp_path / "map.txt").read_text() == "B.F.F\n.....\n"


@pytest.mark.parametrize("option", ["--json", "--gif"])
def test_an_existing_output_file_is_kept_unless_forced(capsys, tmp_path, monkeypatch, option):
    target = tmp_path / ("out.json" if option == "--json" else "out.gif")
    target.write_text("mine")
    with monkeypatch.context() as patch:
        patch.setattr(gh_harvest.evaluation, "evaluate", lambda *a, **k: pytest.fail("evaluated before refusing"))
        code, out, err = run_cli(capsys, "evaluate", "--baseline", "frontier", *QUICK, option, target)
    assert_one_line_error(code, out, err, "exists already", "--force")
    assert target.read_text() == "mine"

    code, _, err = run_cli(capsys, "evaluate", "--baseline", "frontier", *QUICK, option, target, "--force")
    assert code == 0, err
    assert target.read_bytes() != b"mine"
    if option == "--json":
        assert json.loads(target.read_text())["agents"]["frontier"]["episodes"] == 5


# --- 3. the record names the layouts played and what produced it --------------------------------


def test_the_record_names_the_seed_start_played_and_its_command(capsys, tmp_path):
    record_path = tmp_path / "s.json"
    code, _, err = run_cli(capsys, "evaluate", "--baseline", "frontier", "--seed", "5", "--json", record_path,
                           *QUICK)  # fmt: skip
    assert code == 0, err
    record = json.loads(record_path.read_text())
    assert record["layouts"] == "HarvestEnv.reset(seed=5 + k), k < 5"
    assert record["seed_start"] == 5 and record["episodes"] == 5 and record["env_id"] == "GreenhouseHarvest-v0"
    assert record["baseline"] == "frontier" and "model" not in record
    assert record["command"].startswith("gh-harvest evaluate --baseline frontier --seed 5 --json ")
    assert record["gh_harvest_version"] == gh_harvest.__version__
    # The figures are those of the layouts the record names.
    played = evaluate(make_planner("frontier", HarvestConfig()), 5, seed=5).summary()
    assert record["agents"]["frontier"] == played


def test_the_record_of_a_users_map_names_the_map(capsys, tmp_path):
    (tmp_path / "map.txt").write_text("B.F.F\n.....\n")
    record_path = tmp_path / "o.json"
    code, _, err = run_cli(capsys, "evaluate", "--baseline", "oracle", "--layout", tmp_path / "map.txt",
                           "--json", record_path, *QUICK)  # fmt: skip
    assert code == 0, err
    record = json.loads(record_path.read_text())
    assert str(tmp_path / "map.txt") in record["layouts"] and "reset(seed=" not in record["layouts"]
    assert record["layout"] == {"file": str(tmp_path / "map.txt"), "map": "B.F.F\n....."}
    assert record["agents"]["oracle"]["mean_return"] == 1420.0


def test_a_training_runs_record_keeps_the_evaluation_seeds(tmp_path):
    rows = {"oracle": evaluate(make_planner("oracle"), 2)}
    write_evaluation(rows, tmp_path / "evaluation.json", tmp_path / "evaluation.md", "GreenhouseHarvest-v0")
    record = json.loads((tmp_path / "evaluation.json").read_text())
    assert record["layouts"] == f"HarvestEnv.reset(seed={EVAL_SEED_START} + k), k < 2"
    assert record["seed_start"] == EVAL_SEED_START and set(record["agents"]) == {"oracle"}
    assert "| oracle |" in (tmp_path / "evaluation.md").read_text()


# --- 4. help ------------------------------------------------------------------------------------


def test_the_help_names_the_default_env_the_seed_range_and_force():
    command = typer.main.get_command(app).commands["evaluate"]
    helps = {param.name: param.help for param in command.params}
    assert "GreenhouseHarvest-v0" in helps["env_id"] and "else v0" not in helps["env_id"]
    assert ">= 0" in helps["seed"]
    assert "--json" in helps["force"] and "--gif" in helps["force"]


def test_the_record_of_a_variant_with_a_layout_setting_names_the_map_and_the_seeds(capsys, tmp_path):
    # The Static variant starts every episode from its named map; the seed still draws its regrowth.
    out = tmp_path / "static.json"
    code, _, err = run_cli(capsys, "evaluate", "--baseline", "frontier", "--env-id", "GreenhouseHarvest-Static-v0",
                           "--episodes", "2", "--no-compare", "--json", out, "--no-progress")  # fmt: skip
    assert code == 0, err
    record = json.loads(out.read_text())
    assert "layout setting" in record["layouts"] and f"seed={EVAL_SEED_START} + k" in record["layouts"]
    assert record["layout"]["file"] is None and record["seed_start"] == EVAL_SEED_START


# --- 5. wider windows: every algorithm trains, evaluates and replays them ---------------------

# Per case: the view radius and the run's settings. SB3 guesses an image's channel axis as its smallest, so it
# reads a 5x5x3 window (and a 7x7x6 stack) as channel-last, unlike a 3x3x3 one or a 5x5x6 stack.
WIDE = {
    "drqn": (2, {"drqn": {"learning_starts": 100, "batch_size": 4, "seq_len": 8, "burn_in": 2}}),
    "recurrent-ppo": (2, {"recurrent-ppo": {"n_steps": 16, "batch_size": 32, "n_epochs": 1}}),
    "dqn": (2, {"frame_stack": 1, "dqn": {"learning_starts": 100, "batch_size": 4}}),
    "dqn-stacked": (3, {"frame_stack": 2, "dqn": {"learning_starts": 100, "batch_size": 4}}),
}


@pytest.mark.parametrize("case", list(WIDE))
def test_every_algorithm_trains_and_evaluates_a_wider_window_in_the_envs_layout(capsys, tmp_path, case):
    from gh_harvest.algorithms import load_model
    from gh_harvest.animation import play_frames
    from gh_harvest.evaluation import episode_layouts
    from gh_harvest.model_wrapping import observation_wrapping

    algo, (radius, settings) = case.removesuffix("-stacked"), WIDE[case]
    env_kwargs = {"view_radius": radius}
    (tmp_path / "wide.yaml").write_text(yaml.safe_dump({"algo": algo, "env": env_kwargs, **settings}))
    run = tmp_path / "run"
    code, _, err = run_cli(capsys, "train", "--preset", "paper", "--config", tmp_path / "wide.yaml", "--run-dir", run,
                           "--episodes", "2", "--n-envs", "2", "--eval-episodes", "2", "--no-progress")  # fmt: skip
    assert code == 0, err
    assert set(json.loads((run / "evaluation.json").read_text())["agents"]) == {algo, "frontier", "oracle"}
    # The model saw the window as the env gives it, (H, W, C) with the stacked frames last, as with a 3x3 window.
    stack, side = settings.get("frame_stack", 1), 2 * radius + 1
    model = load_model(run / "model.zip")
    assert model.observation_space.shape == (side, side, 3 * stack)
    record, gif = tmp_path / "wide.json", tmp_path / "wide.gif"
    code, out, err = run_cli(capsys, "evaluate", "--model", run / "model.zip", "--episodes", "2", "--no-progress",
                             "--json", record, "--gif", gif)  # fmt: skip
    assert code == 0, err
    assert algo in out and gif.is_file() and json.loads(record.read_text())["agents"][algo]["episodes"] == 2
    # The replay (GIF, failure_modes.py) plays the first evaluated episode itself.
    wrapping = observation_wrapping(model, HarvestConfig.from_kwargs(**env_kwargs))
    assert wrapping == {"frame_stack": stack, "previous_action_reward": False}
    frames, info = play_frames(model, episode_layouts(1, **env_kwargs)[0], env_kwargs, **wrapping, seed=EVAL_SEED_START)
    assert len(frames) - 1 == info["steps"] == evaluate(model, 1, env_kwargs=env_kwargs).steps[0]
