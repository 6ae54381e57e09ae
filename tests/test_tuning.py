"""``gh-harvest tune``: the search space, a tiny real study, its report and best config, bad input."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import optuna
import pytest
import yaml
from optuna.storages.journal import JournalFileBackend, JournalStorage
from optuna.trial import TrialState
from tuning_helpers import TINY_TRIAL, dashboard_get, load_study, run_tune, write_tiny_config

from gh_harvest.errors import UserError
from gh_harvest.machine import machine_line
from gh_harvest.run_config import resolve
from tuning.base import load_base_config, table_i_config
from tuning.cli import tune
from tuning.report import slice_png
from tuning.space import SearchSpace, constructor_default

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _base_values(config):
    from gh_harvest.drqn import DRQN
    from policies.lstm_q import LstmQPolicy

    return SearchSpace.from_file(None).base_values(config, lambda t: constructor_default(t, DRQN, LstmQPolicy))


def test_default_space_replays_the_default_recipe_and_table_one_with_rewards_relative_to_r_f():
    config = load_base_config(None)
    assert config["training_rewards"] == {"reward_move": -10.0, "reward_collision": -1000.0,
                                          "reward_fruit": 250.0, "reward_goal": 1000.0}  # fmt: skip
    values = _base_values(config)
    assert values["r_g/r_f"] == pytest.approx(1000 / 250)
    assert values["r_o/r_f"] == pytest.approx(-1000 / 250)  # the default recipe's training penalty
    assert values["r_m/r_f"] == pytest.approx(-10 / 250)
    assert (values["eps_initial"], values["eps_final"], values["eps_fraction"]) == pytest.approx((0.99, 0.0, 0.5))
    assert values["eps_shape"] == "exponential"
    table_i = _base_values(table_i_config(config))
    assert table_i["r_o/r_f"] == pytest.approx(-300 / 250) and table_i["r_g/r_f"] == pytest.approx(4.0)
    assert (table_i["eps_initial"], table_i["eps_final"], table_i["eps_fraction"]) == pytest.approx((0.99, 0.0, 0.8))
    assert table_i["eps_shape"] == "linear"
    space = SearchSpace.from_file(None)
    # Applying the base values gives the base config back; other values never move r_f, nor the task's rewards.
    replayed = space.apply(config, values)
    assert replayed["training_rewards"] == pytest.approx(config["training_rewards"])
    assert _contains(replayed["drqn"], config["drqn"])  # plus the defaults the preset leaves unset
    changed = space.apply(config, values | {"r_g/r_f": 2.0, "r_o/r_f": -1.0})
    assert changed["training_rewards"]["reward_fruit"] == 250.0
    assert changed["training_rewards"]["reward_goal"] == 500.0
    assert changed["training_rewards"]["reward_collision"] == -250.0
    assert changed["env"] == config["env"]  # the task, which scores every trial, stays Table I
    assert config["training_rewards"]["reward_goal"] == 1000.0  # the base config is not modified


def _contains(bigger: dict, smaller: dict) -> bool:
    return all(
        _contains(bigger[k], v) if isinstance(v, dict) else bigger.get(k) == pytest.approx(v)
        for k, v in smaller.items()
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("params: {}", "must hold a mapping 'params'"),
        ("params: {x: {target: drqn.tau, type: float, low: 0, high: 1, typo: 1}}", "unknown key(s) typo"),
        ("params: {x: {target: drqn.tau, type: beta}}", "type must be one of"),
        ("params: {x: {target: drqn.tau, type: float, low: 2, high: 1}}", "must not exceed high"),
        ("params: {x: {target: drqn.learning_rate, type: float, low: 0, high: 1, log: true}}", "needs low > 0"),
        (
            "params: {a: {target: env.reward_goal, relative_to: env.reward_fruit, type: float, low: 1, high: 2},"
            " b: {target: env.reward_fruit, type: float, low: 1, high: 2}}",
            "which is searched too",
        ),
        ("params: [", "is not valid YAML"),
        ("params: {1: {target: drqn.learning_rate, type: float, low: 1e-4, high: 1e-3}}", "parameter name 1 must be a"),
        ("params: {null: {target: drqn.learning_rate, type: float, low: 1e-4, high: 1e-3}}", "name None must be a"),
        # What Optuna refuses or rounds, refused before a study holds it: int(0.5) was a step of 0, every trial failed.
        (
            "params: {x: {target: drqn.batch_size, type: int, low: 1, high: 3, step: 0.5}}",
            "must be an integer for type",
        ),
        (
            "params: {x: {target: drqn.exploration_initial_eps, type: float, low: 0.3, high: 1.0, step: 0.2}}",
            "whole number of steps of 0.2, as Optuna requires; set high to 0.9 or change step",
        ),
        ("params: {x: {target: drqn.tau, type: float, low: 0, high: 1, step: .inf}}", "step must be a positive number"),
        # YAML 1.1 reads 1e-4 (no dot) as text; the bundled space writes 1.0e-4.
        (
            "params: {x: {target: drqn.learning_rate, type: float, low: 1e-4, high: 1.0e-3}}",
            "got '1e-4' (YAML reads a number such as 1e-4 as text: write 0.0001)",
        ),
    ],
)
def test_bad_space_files_are_one_line_errors(tmp_path, text, message):
    path = tmp_path / "space.yaml"
    path.write_text(text)
    with pytest.raises(UserError, match=None) as error:
        SearchSpace.from_file(path)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_base_value_outside_the_space_is_refused(tmp_path):
    path = tmp_path / "space.yaml"
    path.write_text("params: {g: {target: drqn.gamma, type: float, low: 0.1, high: 0.5}}")
    with pytest.raises(UserError, match=r"g = 0.99 in the base config is outside \[0.1, 0.5\]"):
        SearchSpace.from_file(path).base_values(load_base_config(None), lambda t: None)
    path.write_text("params: {lr: {target: drqn.learning_rate, type: float, low: 1.0e-4, high: 1.0e-2}}")
    with pytest.raises(UserError, match=r"the base config's drqn.learning_rate is 'lin_0.003_0.0003'; set it to a"):
        SearchSpace.from_file(path).base_values(load_base_config(None), lambda t: None)


@pytest.mark.parametrize("text", ["1e-5", "2e+20", "1.0e300", "3e-4", "1e5", "1.5e3"])
def test_the_spelling_a_text_number_is_told_to_use_is_a_yaml_number(text):
    from gh_harvest.yaml_files import text_number_hint

    for integer in (False, True):
        hint = text_number_hint(text, integer=integer)
        if integer and not float(text).is_integer():
            assert hint == ""
            continue
        spelt = hint.rsplit("write ", 1)[1].rstrip(")")
        assert yaml.safe_load(spelt) == (int(float(text)) if integer else float(text)), spelt  # Python's 1e-05 is text


@pytest.mark.parametrize(
    ("param", "message"),
    [
        ("{target: drqn.tau, type: float, low: 0, high: 1, step: 1.0e-30}", "more than Optuna counts; use a larger"),
        ("{target: drqn.batch_size, type: int, low: 2, high: 1000000000000, step: 3}", "set high to 999999999998 or"),
        ("{target: drqn.batch_size, type: int, low: 2, high: 100, step: 1e1}", "write 10)"),  # text, for an int
    ],
)
def test_steps_at_the_edges_of_decimal_arithmetic_are_one_line_errors(tmp_path, param, message):
    path = tmp_path / "space.yaml"
    path.write_text(f"params: {{x: {param}}}")
    with pytest.raises(UserError) as error:  # not decimal.InvalidOperation (Optuna's, or the check's own)
        SearchSpace.from_file(path)
    assert message in str(error.value)


def test_a_base_value_on_the_grid_is_trial_0(tmp_path):
    path = tmp_path / "space.yaml"
    path.write_text("params: {tau: {target: drqn.tau, type: float, low: 0.1, high: 0.9, step: 0.2}}")  # 0.3 = 0.1 + 0.2
    assert SearchSpace.from_file(path).base_values(load_base_config(None), lambda t: None) == {"tau": 0.3}


TINY_OPTIONS = {"episodes": 12, "eval_episodes": 8, "n_evals": 2}
# What the shell hands the console script (tune() itself is called with keywords), a space to quote included.
TINY_ARGV = ["/opt/venv/bin/gh-harvest", "tune", "--out", "runs/tiny study", "--n-trials", "3"]


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    """A real 3-trial study of the tiny config, two trials at a time, in this process (subprocesses: see workers)."""
    root = tmp_path_factory.mktemp("tiny_study")
    out = root / "out"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "argv", TINY_ARGV)
        tune(config=write_tiny_config(root), out=out, n_trials=3, n_jobs=2, sampler="random", **TINY_OPTIONS)
    return out


def _journal(out: Path) -> JournalStorage:
    return JournalStorage(JournalFileBackend(str(out / "study.journal")))


def test_tiny_study_starts_from_the_base_config_and_scores_every_trial(tiny_study):
    out = tiny_study
    study = load_study(_journal(out))
    trials = study.get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 3
    base = load_base_config(out.parent / "tiny.yaml")
    assert trials[0].params == pytest.approx(_base_values(base))
    assert trials[0].user_attrs["base_config"] is True
    assert trials[1].params == pytest.approx(_base_values(table_i_config(base)))
    assert trials[1].user_attrs["table_i"] is True
    for trial in trials:
        assert trial.user_attrs["config"]["env"]["reward_fruit"] == 250.0
        assert sorted(trial.intermediate_values) == [6, 12]  # two evaluations of seed 0
        assert trial.intermediate_values[12] == trial.value
    assert len({json.dumps(t.params, sort_keys=True) for t in trials}) == 3


def test_best_yaml_is_a_training_config_of_the_best_trial(tiny_study):
    out = tiny_study
    study = load_study(_journal(out))
    best = max(study.trials, key=lambda t: t.value)
    written = yaml.safe_load((out / "best.yaml").read_text())
    resolved = resolve("paper", out / "best.yaml")  # exactly what `gh-harvest train --config best.yaml` reads
    assert resolved["drqn"] == best.user_attrs["config"]["drqn"]
    assert resolved["env"] == best.user_attrs["config"]["env"]
    assert written["episodes"] == load_base_config(out.parent / "tiny.yaml")["episodes"]
    assert f"Best trial {best.number}" in (out / "best.yaml").read_text()


def test_report_puts_the_base_config_beside_the_best_trial(tiny_study):
    out = tiny_study
    study = load_study(_journal(out))
    best = max(study.trials, key=lambda t: t.value)
    report = (out / "report.md").read_text()
    # Which trial wins this study is up to training; both cases are pinned down on made-up studies below.
    columns = ["base config, trial 0", "Table I, trial 1"] + ([f"best, trial {best.number}"] if best.number > 1 else [])
    assert f"| | {' | '.join(columns)} |" in report.splitlines()
    assert f"**{best.value:.1f}**" in report and f"**{study.trials[0].value:.1f}**" in report
    assert "| r_g/r_f | 4 |" in report
    slices = [slice_png(name) for name in study.trials[0].params]
    assert "slice_r_g-r_f.png" in slices and "slice_eps_fraction.png" in slices
    for png in ("optimization_history.png", "param_importances.png", *slices):
        assert f"]({png})" in report
        assert (out / png).read_bytes()[:8] == PNG_MAGIC
    record = yaml.safe_load((out / "tune.yaml").read_text())
    assert record["study_name"] == "drqn" and record["episodes"] == 12
    assert record["command"] == "gh-harvest tune --out 'runs/tiny study' --n-trials 3"
    assert (out / "commands.txt").read_text().endswith(" created: " + record["command"] + "\n")
    assert (out / "commands.txt").read_text().startswith(f"# on {machine_line()}\n")  # each worker's machine


@pytest.mark.parametrize(
    ("values", "header", "objective"),
    [
        ((3.0, 1.0), "| | base config, trial 0 |", "| **objective** | **3** |"),
        ((1.0, 3.0), "| | base config, trial 0 | best, trial 1 |", "| **objective** | **1** | **3** |"),
    ],
)
def test_the_report_shows_the_base_config_once_when_it_is_the_best_trial(values, header, objective):
    from tuning.report import report_markdown

    study = optuna.create_study(direction="maximize")
    for number, value in enumerate(values):
        study.add_trial(
            optuna.trial.create_trial(
                params={"x": 0.25 * (number + 1)},
                distributions={"x": optuna.distributions.FloatDistribution(0, 1)},
                value=value,
                user_attrs={"base_config": True} if number == 0 else {},
            )
        )
    lines = report_markdown(study, plots={}).splitlines()
    assert header in lines and objective in lines


def test_the_journal_opens_in_optuna_dashboard(tiny_study):
    from optuna_dashboard import wsgi

    out = tiny_study
    app = wsgi(str(out / "study.journal"))  # as `optuna-dashboard OUT/study.journal` opens it
    status, body = dashboard_get(app, "/api/studies")
    assert status.startswith("200")
    studies = json.loads(body)["study_summaries"]
    assert [s["study_name"] for s in studies] == ["drqn"]
    status, body = dashboard_get(app, f"/api/studies/{studies[0]['study_id']}")
    assert status.startswith("200") and [t["state"] for t in json.loads(body)["trials"]] == ["Complete"] * 3


def test_trials_dataframe_reads_the_journal_in_a_plain_python_session(tiny_study):
    script = (
        "import sys, optuna\n"
        "from optuna.storages import JournalStorage\n"
        "from optuna.storages.journal import JournalFileBackend\n"
        "study = optuna.load_study(study_name='drqn', storage=JournalStorage(JournalFileBackend(sys.argv[1])))\n"
        "frame = study.trials_dataframe()\n"
        "print(len(frame), frame['value'].notna().sum(), 'params_r_o/r_f' in frame.columns)\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(tiny_study / "study.journal")],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["3", "3", "True"]


def test_a_worker_says_each_evaluation_within_a_trial(tmp_path):
    result = run_tune("--config", write_tiny_config(tmp_path), "--out", tmp_path / "out", "--n-trials", "1",
                      *TINY_TRIAL)  # fmt: skip
    assert result.returncode == 0, result.stderr
    said = [line for line in result.stderr.splitlines() if line.startswith("trial 0, seed 0:")]
    assert [line.split(":")[1].split(",")[0].strip() for line in said] == ["6 of 12 episodes", "12 of 12 episodes"]
    assert all("validation return" in line and "success" in line for line in said)


def test_joining_with_other_settings_or_another_study_dir_is_refused(tiny_study):
    out = tiny_study
    config = out.parent / "tiny.yaml"
    result = run_tune("--config", config, "--out", out, "--n-trials", "1", "--episodes", "13", "--n-evals", "2")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "episodes (study: 12, here: 13)" in lines[0] and "Traceback" not in result.stderr
    assert len(load_study(_journal(out)).trials) == 3  # nothing was added or lost


def test_joining_with_another_sampler_or_pruner_is_refused_unless_the_study_predates_them(tiny_study, tmp_path):
    out = tmp_path / "copy"
    out.mkdir()
    shutil.copy(tiny_study / "study.journal", out / "study.journal")
    config = write_tiny_config(tmp_path)
    for options, message in [
        ({}, 'sampler (study: "random", here: "tpe")'),
        ({"sampler": "random", "pruner": "none"}, 'pruner (study: "median", here: "none")'),
    ]:
        with pytest.raises(UserError) as error:
            tune(config=config, out=out, n_trials=1, **options, **TINY_OPTIONS)
        assert f"other settings: {message};" in str(error.value)
        # A new study name alone would be refused here: the --out belongs to this one.
        assert str(error.value).endswith("or choose a new --study-name and a new --out")
    # A study made before the sampler and pruner were recorded is joined with whichever.
    old = load_study(_journal(out))
    old.set_user_attr(
        "settings", {k: v for k, v in old.user_attrs["settings"].items() if k not in ("sampler", "pruner")}
    )
    tune(config=config, out=out, n_trials=1, max_trials=3, pruner="none", **TINY_OPTIONS)
    assert len(load_study(_journal(out)).trials) == 3


def test_a_diverging_trial_is_pruned_with_its_reason(tmp_path):
    config = write_tiny_config(tmp_path, "  learning_rate: 1.0e+37\n")
    space = tmp_path / "space.yaml"
    space.write_text("params: {lr: {target: drqn.learning_rate, type: float, low: 1.0e+36, high: 1.0e+38, log: true}}")
    out = tmp_path / "out"
    tune(config=config, space=space, out=out, n_trials=1, **TINY_OPTIONS)
    (trial,) = load_study(_journal(out)).get_trials()
    assert trial.state == TrialState.PRUNED
    assert trial.user_attrs["pruned_reason"].startswith("diverged")
    assert "diverged" in (out / "report.md").read_text()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"n_trials": 0}, "--n-trials must be at least 1"),
        ({"episodes": 2, "n_evals": 3}, "--n-evals (3) cannot exceed --episodes (2)"),
        ({"sampler": "grid"}, "--sampler must be one of tpe, random"),
        ({"pruner": "hyperband"}, "--pruner must be one of median, halving, none"),
        ({"storage": "postgresql://user:secret@127.0.0.1:1/none"}, "cannot open --storage postgresql://user:***@"),
        ({"timeout": -1.0}, "--timeout must be a positive number"),
    ],
)
def test_bad_options_are_one_line_errors(tmp_path, options, message):
    with pytest.raises(UserError) as error:
        tune(**({"out": tmp_path / "out", "config": write_tiny_config(tmp_path)} | options))
    assert message in str(error.value) and "\n" not in str(error.value)
    assert "secret" not in str(error.value)


def test_an_out_dir_that_is_not_a_study_is_left_alone(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "model.zip").write_bytes(b"a user's model")
    with pytest.raises(UserError, match="not a tuning directory"):
        tune(out=out, config=write_tiny_config(tmp_path))
    assert sorted(p.name for p in out.iterdir()) == ["model.zip"]


@pytest.mark.parametrize("name", ["random", "tpe"])
def test_trial_seeded_sampler_keeps_simultaneous_workers_apart(name):
    from tuning.study import make_sampler

    space = {"x": optuna.distributions.FloatDistribution(0, 1), "y": optuna.distributions.FloatDistribution(0, 1)}

    def params(sampler_seed: int, workers: int) -> dict[int, dict[str, float]]:
        # Workers started with the same --seed: each its own sampler, all asking one storage in turn.
        storage = optuna.storages.InMemoryStorage()
        studies = [
            optuna.create_study(storage=storage, study_name="s", sampler=make_sampler(name, sampler_seed))
            if k == 0
            else optuna.load_study(storage=storage, study_name="s", sampler=make_sampler(name, sampler_seed))
            for k in range(workers)
        ]
        for k in range(4):
            study = studies[k % workers]
            trial = study.ask(space)
            study.tell(trial, trial.params["x"])
        return {t.number: t.params for t in studies[0].trials}

    together = params(0, workers=2)
    # One seed per study would give both workers the same draws: trial 0's params again in trial 1.
    assert len({json.dumps(p, sort_keys=True) for p in together.values()}) == 4
    # Trial n draws with seed + n, whichever worker asks for it: two workers draw what one would.
    assert together == params(0, workers=1)
    assert together != params(1, workers=2)


def test_a_trial_behind_the_median_is_pruned_at_an_intermediate_evaluation(tmp_path):
    from tuning.base import build_model
    from tuning.objective import Objective
    from tuning.study import make_pruner

    study = optuna.create_study(direction="maximize", pruner=make_pruner("median"))
    for _ in range(3):  # finished trials far ahead at every evaluation (the best a greedy agent can do is ~1400)
        study.add_trial(optuna.trial.create_trial(value=1e6, intermediate_values={6: 1e6, 12: 1e6}))
    base = load_base_config(write_tiny_config(tmp_path))
    objective = Objective(base, SearchSpace.from_file(None), build_model, episodes=12, n_evals=2, eval_episodes=8)
    study.optimize(objective, n_trials=1)
    trial = study.trials[-1]
    assert trial.state == TrialState.PRUNED
    assert list(trial.intermediate_values) == [6]  # stopped at its first evaluation, not trained to the end
    assert trial.user_attrs["pruned_reason"].startswith("pruned at seed 0, episode 6: mean return")


def test_a_retried_base_trial_is_still_the_base_trial():
    from tuning.storage import enqueue_retry

    study = optuna.create_study(direction="maximize")
    study.enqueue_trial({"x": 0.5}, user_attrs={"base_config": True})
    trial = study.ask({"x": optuna.distributions.FloatDistribution(0, 1)})
    enqueue_retry(study, trial)
    (waiting,) = study.get_trials(states=(TrialState.WAITING,))
    assert waiting.user_attrs == {"retry_of": trial.number, "base_config": True}
    assert waiting.system_attrs["fixed_params"] == {"x": 0.5}


def test_same_seed_same_study(tmp_path):
    config = write_tiny_config(tmp_path)
    results = []
    for name in ("first", "second"):
        tune(config=config, out=tmp_path / name, n_trials=2, seed=3, **TINY_OPTIONS)
        results.append([(t.params, t.value) for t in load_study(_journal(tmp_path / name)).trials])
    assert results[0] == results[1]
    assert results[0][0][0] != results[0][1][0]


def test_max_trials_caps_the_study_so_rerunning_the_command_finishes_it(tmp_path, capsys):
    config = write_tiny_config(tmp_path)
    out = tmp_path / "out"
    tune(config=config, out=out, n_trials=5, max_trials=2, **TINY_OPTIONS)
    assert len(load_study(_journal(out)).trials) == 2
    assert "this worker runs up to 2 trial(s) (--max-trials 2) of 12 episodes" in capsys.readouterr().err
    tune(config=config, out=out, n_trials=5, max_trials=2, **TINY_OPTIONS)  # already done: runs nothing
    tune(config=config, out=out, n_trials=5, max_trials=3, **TINY_OPTIONS)
    assert "(2 finished trial(s)); this worker runs up to 1 trial(s) (--max-trials 3)" in capsys.readouterr().err
    assert [t.state for t in load_study(_journal(out)).trials] == [TrialState.COMPLETE] * 3


def test_layer_lists_are_searched_as_categorical_choices(tmp_path):
    # Optuna's categorical choices are primitives: a list is searched as its JSON text, and trains as the list.
    space = tmp_path / "space.yaml"
    space.write_text(
        "params:\n"
        "  encoder: {target: drqn.policy_kwargs.net_arch, type: categorical, choices: [[16], [16, 16]]}\n"
        "  q_head: {target: drqn.policy_kwargs.q_net_arch, type: categorical, choices: [[64], [8]]}\n"
    )
    out = tmp_path / "out"
    tune(
        config=write_tiny_config(tmp_path),
        out=out,
        space=space,
        n_trials=4,
        sampler="random",
        pruner="none",
        **TINY_OPTIONS,
    )
    trials = load_study(_journal(out)).get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 4
    assert trials[0].params == {"encoder": "[16]", "q_head": "[64]"}, "trial 0 replays the base config"
    for trial in trials:
        policy_kwargs = trial.user_attrs["config"]["drqn"]["policy_kwargs"]
        assert policy_kwargs["net_arch"] == json.loads(trial.params["encoder"])
        assert policy_kwargs["q_net_arch"] == json.loads(trial.params["q_head"])
    best = yaml.safe_load((out / "best.yaml").read_text())["drqn"]["policy_kwargs"]
    assert best["net_arch"] in ([16], [16, 16]), "best.yaml trains the list, not its text"


# --- Scoring on validation layouts (not the held-out ones), with the base rewards recounted ----------------------


def test_a_study_is_scored_on_validation_layouts_and_refuses_one_scored_on_held_out_ones(tiny_study, tmp_path):
    from gh_harvest.seeds import EVAL_SEED_START, VALIDATION_SEED_START

    record = yaml.safe_load((tiny_study / "tune.yaml").read_text())
    assert record["eval_seed"] == VALIDATION_SEED_START != EVAL_SEED_START
    assert f"reset(seed={VALIDATION_SEED_START} + k)" in (tiny_study / "report.md").read_text()
    assert "validation layouts" in (tiny_study / "best.yaml").read_text()
    # A study an older version scored on the held-out layouts: the same settings but eval_seed 1_000_000.
    out = tmp_path / "old"
    out.mkdir()
    shutil.copy(tiny_study / "study.journal", out / "study.journal")
    old = load_study(_journal(out))
    old.set_user_attr("settings", old.user_attrs["settings"] | {"eval_seed": EVAL_SEED_START})
    with pytest.raises(UserError) as error:
        tune(config=write_tiny_config(tmp_path), out=out, n_trials=1, sampler="random", **TINY_OPTIONS)
    assert "other settings: eval_seed (study: 1000000, here: 2000000);" in str(error.value)
    assert len(load_study(_journal(out)).trials) == 3


def test_a_trial_plays_with_its_own_rewards_and_is_scored_with_the_base_ones(tmp_path, monkeypatch):
    import tuning.objective as objective_module
    from gh_harvest.evaluation import evaluate
    from gh_harvest.seeds import VALIDATION_SEED_START
    from tuning.base import build_model
    from tuning.objective import Objective

    base = load_base_config(write_tiny_config(tmp_path))
    space = tmp_path / "space.yaml"
    space.write_text(
        "params:\n"
        "  r_m/r_f: {target: env.reward_move, relative_to: env.reward_fruit, type: float, low: -0.08, high: -0.04}\n"
        "  r_g/r_f: {target: env.reward_goal, relative_to: env.reward_fruit, type: float, low: 2.0, high: 4.0}\n"
    )
    calls = []

    def recording_evaluate(model, n_episodes, seed, env_kwargs):
        played = evaluate(model, n_episodes, seed=seed, env_kwargs=env_kwargs)
        # This model does not read rewards, so playing the base rewards themselves is the reference.
        calls.append((seed, env_kwargs, played, evaluate(model, n_episodes, seed=seed, env_kwargs=base["env"])))
        return played

    monkeypatch.setattr(objective_module, "evaluate", recording_evaluate)
    objective = Objective(base, SearchSpace.from_file(space), build_model, episodes=4, n_evals=1, eval_episodes=6)
    study = optuna.create_study(direction="maximize")
    study.enqueue_trial({"r_m/r_f": -0.08, "r_g/r_f": 2.0})
    study.optimize(objective, n_trials=1)
    (trial,) = study.trials
    assert trial.state == TrialState.COMPLETE
    ((seed, env, played, direct),) = calls
    assert seed == VALIDATION_SEED_START
    assert env == base["env"] | {"reward_move": -20.0, "reward_goal": 500.0}  # the trial's rewards, base greenhouse
    assert trial.value == pytest.approx(direct.mean_return) and trial.value != pytest.approx(played.mean_return)
    metrics = trial.user_attrs["metrics"]
    for key in ("success_rate", "collisions_per_episode", "fruits_per_100_steps", "steps_per_success"):
        assert metrics[key] == getattr(direct, key)
    assert base["env"]["reward_move"] == -10.0  # the base config is not modified


@pytest.mark.parametrize("agent", ["frontier planner", "untrained drqn"])
def test_recounting_an_episode_s_return_with_other_rewards_equals_playing_them(tmp_path, agent):
    from gh_harvest.evaluation import evaluate
    from gh_harvest.planners import FrontierPlanner
    from gh_harvest.seeds import VALIDATION_SEED_START
    from tuning.base import build_model
    from tuning.objective import REWARD_FIELDS

    if agent == "frontier planner":
        base_env, player, episodes = load_base_config(None)["env"], FrontierPlanner(), 30
    else:
        # An agent that sees no reward: its actions, and so the events, do not depend on the rewards.
        config = load_base_config(write_tiny_config(tmp_path, "previous_action_reward: false\n"))
        assert not config["previous_action_reward"]
        base_env, player, episodes = config["env"], build_model(config, 0), 8
    base_rewards = {key: base_env[key] for key in REWARD_FIELDS}
    trial_rewards = {"reward_move": -3.5, "reward_collision": -700.0, "reward_fruit": 90.0, "reward_goal": 123.25}
    direct = evaluate(player, episodes, seed=VALIDATION_SEED_START, env_kwargs=base_env)
    played = evaluate(player, episodes, seed=VALIDATION_SEED_START, env_kwargs=base_env | trial_rewards)
    assert len(direct.fruits_collected) == episodes
    # With the base rewards the recount is the return itself; under other rewards it is what they would have paid.
    assert direct.returns_under(base_rewards).tolist() == pytest.approx(direct.returns, abs=1e-6)
    assert played.returns_under(trial_rewards).tolist() == pytest.approx(played.returns, abs=1e-3)
    assert played.returns_under(base_rewards).tolist() == pytest.approx(direct.returns, abs=1e-6)
    assert played.mean_return != pytest.approx(direct.mean_return)
    # Everything but the returns is the same: the rewards change no event of an episode.
    for key in ("success_rate", "collisions_per_episode", "fruits_per_100_steps", "steps_per_success", "successes",
                "steps", "collisions", "fruits_collected"):  # fmt: skip
        assert getattr(played, key) == getattr(direct, key), key
    if agent == "frontier planner":  # every term of the reward occurs
        assert any(direct.successes) and sum(direct.fruits_collected) > 0


# --- Sampler seeding with --n-jobs ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["random", "tpe"])
def test_trial_n_samples_with_seed_plus_n_in_parallel_threads_too(name):
    from tuning.study import make_sampler

    def params(n_jobs: int) -> dict[int, dict[str, float]]:
        study = optuna.create_study(sampler=make_sampler(name, 5), direction="maximize")
        together = threading.Barrier(n_jobs)
        met = []

        def objective(trial):
            x = trial.suggest_float("x", 0, 1)
            # With 2 jobs, two trials are between their draws at once. A wait that times out (a loaded machine,
            # or trials run one at a time) lets its trial go on alone, and the run proves nothing: counted below.
            with contextlib.suppress(threading.BrokenBarrierError):
                met.append(together.wait(timeout=30))
            return x + trial.suggest_float("y", 0, 1)

        study.optimize(objective, n_trials=4, n_jobs=n_jobs)  # 4 < TPE's 5 startup trials: seeded draws only
        assert len(met) == 4, f"only {len(met)} of 4 trials met another at the barrier"
        return {t.number: t.params for t in study.trials}

    one_thread = params(1)
    for _ in range(2):  # twice: which thread samples which trial differs between runs
        assert params(2) == one_thread
    assert len({json.dumps(p, sort_keys=True) for p in one_thread.values()}) == 4


# --- A sampled config the algorithm refuses ----------------------------------------------------------------------


def test_a_config_the_algorithm_refuses_fails_its_trial_and_the_study_goes_on(tmp_path):
    space = tmp_path / "space.yaml"
    space.write_text("params: {d: {target: drqn.exploration_decay, type: categorical, choices: [exponential, bogus]}}")
    out = tmp_path / "out"
    options = {"episodes": 4, "eval_episodes": 2, "n_evals": 1}
    # Seed 0's random draws: trial 0 replays the base config (exponential), trial 1 draws bogus (Table I's linear
    # is no choice: no trial of it), trial 2 exponential.
    tune(config=write_tiny_config(tmp_path), space=space, out=out, n_trials=3, sampler="random", **options)
    trials = load_study(_journal(out)).get_trials()
    assert [t.params["d"] for t in trials] == ["exponential", "bogus", "exponential"]
    assert [t.state for t in trials] == [TrialState.COMPLETE, TrialState.FAIL, TrialState.COMPLETE]
    reason = trials[1].user_attrs["fail_reason"]
    assert reason.startswith("UserError: cannot build drqn") and "exploration_decay must be one of" in reason
    report = (out / "report.md").read_text()
    assert "1 fail" in report and "exploration_decay must be one of" in report
    assert (out / "best.yaml").exists()


def test_a_categorical_choice_of_the_wrong_type_is_refused_before_the_study_starts(tmp_path):
    space = tmp_path / "space.yaml"
    space.write_text("params: {sl: {target: drqn.seq_len, type: categorical, choices: [20, long]}}")
    out = tmp_path / "out"
    with pytest.raises(UserError) as error:
        tune(config=write_tiny_config(tmp_path), space=space, out=out, n_trials=1, **TINY_OPTIONS)
    assert "sl: choice 'long': drqn.seq_len must be an integer, got 'long'" in str(error.value)
    assert not out.exists()


@pytest.mark.parametrize(
    ("param", "message"),
    [
        # Off Optuna's grid: trial 0 would hold a value no trial of the space can draw.
        ("{target: drqn.tau, type: float, low: 0.0, high: 1.0, step: 0.25}", "ms = 0.3 in the base config is "
         "outside [0.0, 1.0] in steps of 0.25; widen the range or move low so it is a step"),
        ("{target: drqn.gamma, type: int, low: 0, high: 1}", "ms = 0.99 in the base config is outside [0.0, 1.0]"),
        # Every sampled trial failed on these (HarvestConfig refused them), after trial 0 had completed.
        ("{target: env.max_steps, type: float, low: 40, high: 60}",
         "ms: type float draws 40.0, but env.max_steps must be an integer, got 40.0"),
        ("{target: env.max_steps, type: categorical, choices: [50, sixty]}",
         "ms: choice 'sixty': env.max_steps must be an integer, got 'sixty'"),
        ("{target: env.max_stepz, type: int, low: 40, high: 60}", "ms targets env.max_stepz, which is no greenhouse "
         "setting; valid: capacity, fruits_per_plant,"),
        ("{target: drqn.batch_size, type: float, low: 8, high: 64}",
         "ms: type float draws 8.0, but drqn.batch_size must be an integer, got 8.0"),
        ("{target: env.max_steps, relative_to: env.height, type: float, low: 10, high: 30}",
         "ms: relative to env.height writes floats, but env.max_steps must be an integer, got 10.0"),
    ],
)  # fmt: skip
def test_values_trial_0_or_a_setting_cannot_take_are_refused_before_the_study_starts(tmp_path, param, message):
    space = tmp_path / "space.yaml"
    space.write_text(f"params: {{ms: {param}}}")
    out = tmp_path / "out"
    with pytest.raises(UserError) as error:
        tune(config=write_tiny_config(tmp_path), space=space, out=out, n_trials=1, **TINY_OPTIONS)
    assert message in str(error.value) and "\n" not in str(error.value)
    assert "YAML reads" not in str(error.value)  # 'sixty' is no number spelt as text
    assert not out.exists()


def test_results_are_written_whatever_stops_the_worker(tmp_path, monkeypatch):
    import tuning.run

    class BrokenAfterOne:
        """Trial 0 completes; trial 1 raises an error no trial is expected to raise."""

        def __init__(self, base_config, *args):
            self.config = base_config

        def __call__(self, trial):
            if trial.number:
                raise KeyError("a bug")
            trial.set_user_attr("config", self.config)
            return 1.0

    monkeypatch.setattr(tuning.run, "Objective", BrokenAfterOne)
    out = tmp_path / "out"
    with pytest.raises(KeyError, match="a bug"):
        tune(config=write_tiny_config(tmp_path), out=out, n_trials=3, **TINY_OPTIONS)
    assert [t.state for t in load_study(_journal(out)).trials] == [TrialState.COMPLETE, TrialState.FAIL]
    assert "1 complete, 1 fail" in (out / "report.md").read_text()
    assert "Best trial 0" in (out / "best.yaml").read_text()


# --- best.yaml trains what the trial trained ---------------------------------------------------------------------


def test_best_yaml_trains_the_seed_the_trial_trained(tmp_path):
    out = tmp_path / "out"
    options = {"episodes": 4, "eval_episodes": 2, "n_evals": 1}
    tune(config=write_tiny_config(tmp_path), out=out, n_trials=1, seed=7, seeds=2, **options)
    trial = load_study(_journal(out)).trials[0]  # trial 1, Table I, waits for a worker
    assert trial.state == TrialState.COMPLETE
    assert trial.user_attrs["config"]["seed"] == 7 and trial.user_attrs["seeds"] == [7, 8]
    assert [result["seed"] for result in trial.user_attrs["per_seed"]] == [7, 8]
    text = (out / "best.yaml").read_text()
    assert yaml.safe_load(text)["seed"] == 7 and resolve("paper", out / "best.yaml")["seed"] == 7
    assert "trained 4 episodes per seed (seed(s) 7, 8); this config trains seed 7 for" in text


def test_a_worker_joining_while_the_creator_records_its_settings_waits_for_them(tmp_path):
    from tuning.study import SETTINGS_ATTR, create_or_join

    storage = JournalStorage(JournalFileBackend(str(tmp_path / "study.journal")))
    settings = {"episodes": 10, "space": "x"}
    # The creator's first write only: the study exists, its settings are not recorded yet.
    created = optuna.create_study(storage=storage, study_name="s", direction="maximize")
    with pytest.raises(UserError, match="not made by gh-harvest tune"):
        create_or_join(storage, "s", settings, {}, None, None, settle_seconds=0.3)
    recorder = threading.Timer(0.5, lambda: created.set_user_attr(SETTINGS_ATTR, settings))
    recorder.start()
    study, was_created = create_or_join(storage, "s", settings, {}, None, None, settle_seconds=5.0)
    recorder.join()
    assert not was_created and study.user_attrs[SETTINGS_ATTR] == settings


# --- files that are not what they should be, and seeds numpy refuses ----------------------------------------------


def _one_line(error: pytest.ExceptionInfo) -> str:
    message = str(error.value)
    assert "\n" not in message
    return message


def _write_journal(path: Path) -> bytes:
    """A journal of a few records (a study and its attributes), as Optuna writes it; returns its bytes."""
    study = optuna.create_study(storage=JournalStorage(JournalFileBackend(str(path))), study_name="other")
    study.set_user_attr("a", 1)
    study.set_user_attr("b", 2)
    return path.read_bytes()


@pytest.mark.parametrize("content", [b"my notes\n", b"my notes", b"\x89PNG\r\n\x1a\n\x00\xff", b'{"a": 1}\n'])
@pytest.mark.parametrize("where", ["storage", "default"])
def test_a_journal_path_holding_another_file_is_refused_and_left_alone(tmp_path, content, where):
    out = tmp_path / "out"
    if where == "storage":
        path, options = tmp_path / "notes.txt", {"storage": str(tmp_path / "notes.txt")}
    else:
        out.mkdir()
        path, options = out / "study.journal", {}
    path.write_bytes(content)
    with pytest.raises(UserError) as error:
        tune(out=out, config=write_tiny_config(tmp_path), n_trials=1, **options, **TINY_OPTIONS)
    assert f"{path} " in _one_line(error) and "is not an Optuna journal" in _one_line(error)
    assert ("choose another --out" in _one_line(error)) == (where == "default")
    assert path.read_bytes() == content  # Optuna appended a record to it
    assert sorted(p.name for p in path.parent.iterdir() if p.name != "tiny.yaml") == [path.name]
    assert where == "default" or not out.exists()


def test_an_empty_journal_file_is_a_new_journal(tmp_path):
    from tuning.storage import open_storage

    path = tmp_path / "new.journal"
    path.touch()  # what Optuna itself creates before the first record
    assert open_storage(str(path), tmp_path / "out").get_all_studies() == []
    assert path.read_bytes() == b""


@pytest.mark.parametrize("damage", ["cut", "line"])
def test_a_damaged_journal_is_refused_and_left_alone_with_how_to_cut_it(tmp_path, damage):
    out = tmp_path / "out"
    out.mkdir()
    journal = out / "study.journal"
    lines = _write_journal(journal).splitlines(keepends=True)
    if damage == "cut":  # a worker killed while writing its last record
        damaged = b"".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2]
        expected = "ends in a cut-off record"
    else:
        damaged = b"".join(lines[:1]) + b'{"op_code": 5, "worker\n' + b"".join(lines[1:])
        expected = "is damaged at line 2 (not a journal record)"
    journal.write_bytes(damaged)
    with pytest.raises(UserError) as error:
        tune(out=out, config=write_tiny_config(tmp_path), n_trials=1, **TINY_OPTIONS)
    message = _one_line(error)
    assert str(journal) in message and expected in message
    assert journal.read_bytes() == damaged and sorted(p.name for p in out.iterdir()) == ["study.journal"]
    # The advice works: truncate -s N leaves the whole records before the damage, which Optuna reads.
    size = int(message.split("truncate -s ")[1].split()[0])
    assert size == len(lines[0]) if damage == "line" else size == len(b"".join(lines[:-1]))
    journal.write_bytes(damaged[:size])
    from tuning.storage import check_journal

    check_journal(journal, "the journal", "")
    assert load_study(_journal(out), "other").study_name == "other"


def test_a_record_another_worker_is_writing_is_waited_for(tmp_path):
    from optuna.storages.journal import JournalFileSymlinkLock

    from tuning.storage import check_journal

    journal = tmp_path / "study.journal"
    whole = _write_journal(journal)
    record = b'{"op_code":4,"worker_id":"w","study_id":0,"key":"c","value":3}\n'
    half_written = threading.Event()

    def write_slowly():
        """A worker's append as the reader may see it: under the journal's lock, half now, the rest later."""
        lock = JournalFileSymlinkLock(str(journal))
        lock.acquire()
        try:
            with open(journal, "ab") as handle:
                handle.write(record[:20])
                handle.flush()
                half_written.set()
                threading.Event().wait(0.3)
                handle.write(record[20:])
        finally:
            lock.release()

    writer = threading.Thread(target=write_slowly)
    writer.start()
    half_written.wait(5)
    check_journal(journal, "the journal", "")  # no "cut-off record": the line was whole once the writer let go
    writer.join()
    assert journal.read_bytes() == whole + record


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"seed": -5}, "--seed must be between 0 and 4294967295, got -5"),
        ({"seed": 2**32}, "--seed must be between 0 and 4294967295, got 4294967296"),
        ({"seed": 2**32 - 1, "seeds": 2}, "--seed 4294967295 + --seeds 2 - 1 exceeds the largest seed, 4294967295"),
    ],
)
def test_a_seed_numpy_refuses_is_refused_before_anything_is_written(tmp_path, options, message):
    out = tmp_path / "out"
    with pytest.raises(UserError) as error:
        tune(out=out, config=write_tiny_config(tmp_path), n_trials=1, **options, **TINY_OPTIONS)
    assert message in _one_line(error)
    assert not out.exists()  # a rerun with a good seed is not refused as "other settings: seed"


def test_trial_samplers_past_the_largest_seed_wrap_around():
    from tuning.study import _STUDY_SEED_SPREAD, TrialSeededSampler

    last = -pow(_STUDY_SEED_SPREAD, -1, 2**32) % 2**32  # the study seed whose trial 0 gets sampler seed 2**32 - 1
    seeds = []
    sampler = TrialSeededSampler(lambda s: seeds.append(s) or optuna.samplers.RandomSampler(seed=s), last)
    study = optuna.create_study(sampler=sampler)
    study.optimize(lambda trial: trial.suggest_float("x", 0, 1), n_trials=2)
    assert seeds == [2**32 - 1, 0] and len(study.get_trials(states=(TrialState.COMPLETE,))) == 2


def test_studies_of_other_seeds_draw_other_points_not_the_same_ones_a_trial_later():
    from tuning.study import trial_sampler_seed

    assert [trial_sampler_seed(0, n) for n in range(3)] == [0, 1, 2]  # seed 0's studies draw as they always have
    # seed + n gave study 1's trial n the sampler of study 0's trial n + 1: the same points, shifted by one.
    per_study = [{trial_sampler_seed(seed, n) for n in range(10_000)} for seed in range(50)]
    assert all(len(seeds) == 10_000 for seeds in per_study)
    assert all(a.isdisjoint(b) for i, a in enumerate(per_study) for b in per_study[i + 1 :])


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b"study_name: drqn\n{{{\n", "not valid YAML at line 3"),  # where the parser gave up: the end
        (b"- a\n- b\n", "no mapping with a study_name"),
        (b"", "no mapping with a study_name"),  # a worker killed while writing it
        (b"study_name: drqn\ncommand: gh-harvest tune \xff\n", "not UTF-8 text"),
    ],
)
@pytest.mark.parametrize("storage", [None, "shared.journal"])
def test_a_damaged_tune_record_is_refused_and_left_alone(tmp_path, content, problem, storage):
    out = tmp_path / "out"
    out.mkdir()
    (out / "tune.yaml").write_bytes(content)
    options = {"storage": str(tmp_path / storage)} if storage else {}
    with pytest.raises(UserError) as error:
        tune(out=out, config=write_tiny_config(tmp_path), n_trials=1, **options, **TINY_OPTIONS)
    message = _one_line(error)
    assert message.startswith(f"--out {out}'s record {out / 'tune.yaml'} is ") and problem in message
    assert ("delete it and rerun" in message) == (storage is None)
    assert sorted(p.name for p in out.iterdir()) == ["tune.yaml"] and (out / "tune.yaml").read_bytes() == content


def test_parallel_threads_are_said_not_to_repeat_a_trial_s_training(tmp_path, capsys):
    tune(out=tmp_path / "threads", config=write_tiny_config(tmp_path), n_trials=2, n_jobs=2, **TINY_OPTIONS)
    assert (
        "--n-jobs 2: trials train in threads that share numpy's and torch's random streams" in capsys.readouterr().err
    )
    tune(out=tmp_path / "serial", config=write_tiny_config(tmp_path), n_trials=1, **TINY_OPTIONS)
    assert "random streams" not in capsys.readouterr().err


def test_an_out_holds_one_study_another_storage_of_the_same_name_is_refused_and_nothing_is_replaced(
    tmp_path, monkeypatch
):
    config, out, elsewhere = write_tiny_config(tmp_path), tmp_path / "out", tmp_path / "other.journal"
    tune(out=out, config=config, n_trials=1, **TINY_OPTIONS)
    assert yaml.safe_load((out / "tune.yaml").read_text())["storage"] == "study.journal"  # --out's own
    before = {path.name: path.read_bytes() for path in out.iterdir() if path.is_file()}
    for storage, remedy in [
        (str(elsewhere), "leave out --storage"),
        (f"sqlite:///{tmp_path}/x.db", "leave out --storage"),
    ]:
        with pytest.raises(UserError) as error:
            tune(out=out, config=config, n_trials=1, storage=storage, **TINY_OPTIONS)
        message = _one_line(error)
        assert message.startswith(f"--out {out} holds the results of study 'drqn' in {out / 'study.journal'}, not in ")
        assert remedy in message
    assert not elsewhere.exists() and not (tmp_path / "x.db").exists()
    assert {path.name: path.read_bytes() for path in out.iterdir() if path.is_file()} == before
    # The same journal under another spelling is the same study: joined, not refused.
    monkeypatch.chdir(tmp_path)
    tune(out=out, config=config, n_trials=1, storage="out/study.journal", **TINY_OPTIONS)
    assert "joined:" in (out / "commands.txt").read_text()
    # Its own journal moves with the folder: the moved --out goes on with its study.
    moved = out.rename(tmp_path / "moved")
    tune(out=moved, config=config, n_trials=1, **TINY_OPTIONS)
    assert len(load_study(_journal(moved)).trials) == 3
    # So does one whose record is older, naming the own journal by the path it had (docs/tune's does).
    record = yaml.safe_load((moved / "tune.yaml").read_text()) | {"storage": "/work/runs/old-place/study.journal"}
    (moved / "tune.yaml").write_text(yaml.safe_dump(record, sort_keys=False))
    tune(out=moved, config=config, n_trials=1, **TINY_OPTIONS)
    assert len(load_study(_journal(moved)).trials) == 4
    # A database is the same study with its password, hidden or not, and an SQLite path from any folder.
    database = tmp_path / "db"
    tune(out=database, config=config, n_trials=1, storage="sqlite:///study.db", **TINY_OPTIONS)  # from tmp_path
    assert yaml.safe_load((database / "tune.yaml").read_text())["storage"] == f"sqlite:///{tmp_path}/study.db"
    monkeypatch.chdir(database)
    with pytest.raises(UserError) as error:  # another file, from this folder
        tune(out=database, config=config, n_trials=1, storage="sqlite:///study.db", **TINY_OPTIONS)
    assert "give the --storage URL it was started with" in _one_line(error)
    tune(out=database, config=config, n_trials=1, storage=f"sqlite:///{tmp_path}/study.db", **TINY_OPTIONS)
    monkeypatch.chdir(tmp_path)
    # A study in --storage is refused from the same --out without it, naming the storage to give.
    shared = tmp_path / "shared"
    tune(out=shared, config=config, n_trials=1, storage=str(elsewhere), **TINY_OPTIONS)
    with pytest.raises(UserError) as error:
        tune(out=shared, config=config, n_trials=1, **TINY_OPTIONS)
    assert f"give --storage {elsewhere} to go on with it" in _one_line(error)


def test_a_relative_journal_path_gets_a_lock_that_points_at_the_journal(tmp_path, monkeypatch):
    # Optuna's lock is a symlink to the journal; one to a relative name would dangle from the lock's folder, and
    # a worker killed while holding it would leave the next one spinning on it (os.stat fails, retried at once).
    from tuning.storage import open_storage

    monkeypatch.chdir(tmp_path)
    backend = open_storage(None, Path("runs/tune"))._backend
    backend._lock.acquire()
    try:
        lock = tmp_path / "runs/tune/study.journal.lock"
        assert Path(os.readlink(lock)).is_absolute() and lock.resolve() == tmp_path / "runs/tune/study.journal"
    finally:
        backend._lock.release()


@pytest.mark.parametrize("target", ["runs/tune/study.journal", "/moved/away/study.journal"])
def test_a_lock_that_points_nowhere_is_refused_with_the_command_that_removes_it(tmp_path, monkeypatch, target):
    # Optuna waits for a lock to age 30 s before it takes it over, reading its age through the link: one that
    # points nowhere (a relative one from an older gh-harvest, or a killed worker's after its study was moved)
    # would keep every worker spinning for good.
    from gh_harvest.errors import UserError
    from tuning.storage import open_storage

    out = tmp_path / "out"
    out.mkdir()
    (out / "study.journal").touch()
    (out / "study.journal.lock").symlink_to(target)
    with pytest.raises(UserError) as error:
        open_storage(None, out)
    message = _one_line(error)
    assert f"rm {out / 'study.journal.lock'}" in message and "points to nothing" in message
    assert os.readlink(out / "study.journal.lock") == target, "left as it is"


def test_a_lock_that_points_nowhere_is_refused_before_the_journal_check_would_wait_on_it(tmp_path, monkeypatch):
    # A worker killed while writing leaves both: its lock, and a last record without its newline, which makes
    # check_journal wait for the lock (for good, when the lock points nowhere).
    from optuna.storages.journal import JournalFileSymlinkLock

    from gh_harvest.errors import UserError
    from tuning.storage import open_storage

    def would_wait(self):
        raise AssertionError("waited on a lock that nothing can release")

    monkeypatch.setattr(JournalFileSymlinkLock, "acquire", would_wait)
    out = tmp_path / "out"
    out.mkdir()
    (out / "study.journal").write_bytes(b'{"op_code": 0, "worker_id": "w", "study_na')
    (out / "study.journal.lock").symlink_to("/moved/away/study.journal")
    with pytest.raises(UserError, match="points to nothing"):
        open_storage(None, out)


def test_set_changes_the_base_config_as_train_takes_it_and_a_rejoin_must_repeat_it(tmp_path):
    config, out = write_tiny_config(tmp_path), tmp_path / "out"
    tune(config=config, set_=["drqn.gamma=0.95", "drqn.policy=GruQPolicy"], out=out, n_trials=1, **TINY_OPTIONS)
    trial = load_study(_journal(out)).trials[0]
    assert trial.user_attrs["config"]["drqn"]["gamma"] == 0.95
    assert trial.user_attrs["config"]["drqn"]["policy"] == "GruQPolicy"
    with pytest.raises(UserError, match="started with other settings: base_config"):  # without the --set items
        tune(config=config, out=out, n_trials=1, **TINY_OPTIONS)
    tune(config=config, set_=["drqn.policy=GruQPolicy", "drqn.gamma=0.95"], out=out, n_trials=1, **TINY_OPTIONS)
    assert len(load_study(_journal(out)).trials) == 2, "the same items, in another order, join the study"
    space = tmp_path / "space.yaml"
    space.write_text("params: {lstm: {target: drqn.policy_kwargs.lstm_hidden_size, type: categorical, choices: [32]}}")
    with pytest.raises(UserError, match="the base config's drqn.policy_kwargs is null, not a mapping"):
        # a space that sizes the LSTM through policy_kwargs: a plugin that drops them needs its own space
        tune(config=config, set_=["drqn.policy_kwargs=null"], out=tmp_path / "null", space=space, n_trials=1,
             **TINY_OPTIONS)  # fmt: skip
    with pytest.raises(UserError, match="--set takes KEY=VALUE"):
        tune(config=config, set_=["gamma"], out=tmp_path / "other", n_trials=1, **TINY_OPTIONS)
