"""benchmarks/*.py: bad input is one line on stderr and exit status 2, refused before any long work; outputs name
the command and commit that made them; no record is overwritten.

The scripts run in this process through ``main()`` with ``sys.argv`` set, as ``python benchmarks/NAME.py ARGS``
would; where a refusal must come before the long work, that work is replaced by a stub that fails the test.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch as th

from gh_harvest.drqn import DRQN
from gh_harvest.machine import machine_line
from gh_harvest.vec_env import HarvestVecEnv

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
TINY_DRQN = ["--set", "learning_starts=100", "--set", "batch_size=4", "--set", "policy_kwargs.lstm_hidden_size=8"]


@pytest.fixture
def bench(monkeypatch):
    """``bench(NAME)``: the module of ``benchmarks/NAME.py``, importable as the scripts import each other."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    return importlib.import_module


def run(monkeypatch, capsys, module: ModuleType, *args: str) -> tuple[int, str, str]:
    """``python benchmarks/NAME.py ARGS`` in this process: its exit status, stdout and stderr."""
    capsys.readouterr()
    with monkeypatch.context() as patch:
        patch.setattr(sys, "argv", [f"{module.__name__}.py", *map(str, args)])
        try:
            code = module.main()
        except SystemExit as exit_:  # argparse's refusals and --help
            code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


def never(what: str):
    """A stand-in for long work that fails the test if it is reached."""

    def fail(*args, **kwargs):
        raise AssertionError(f"{what} started before the bad input was refused")

    return fail


def assert_one_line_error(code: int, err: str, *phrases: str) -> None:
    """Exit status 2, and stderr one ``error: ...`` line (no traceback) holding ``phrases``."""
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for phrase in phrases:
        assert phrase in lines[0]


def assert_usage_error(code: int, err: str, option: str) -> None:
    """argparse's refusal of ``option``: exit status 2, its usage and one error line naming the option."""
    assert code == 2, err
    assert "Traceback" not in err and f"error: argument {option}" in err.strip().splitlines()[-1], err


# bench_env.py


@pytest.mark.parametrize("seconds", ["0", "-5"])
def test_bench_env_refuses_a_measurement_time_that_is_not_positive(bench, monkeypatch, capsys, seconds):
    bench_env = bench("bench_env")
    monkeypatch.setattr(bench_env, "steps_per_second", never("timing"))
    code, _, err = run(monkeypatch, capsys, bench_env, "--seconds", seconds)
    assert_usage_error(code, err, "--seconds")


@pytest.mark.parametrize("env_id", ["Nope-v0", "CartPole-v1"])
def test_bench_env_refuses_ids_other_than_greenhouse_ones_naming_the_valid_ones(bench, monkeypatch, capsys, env_id):
    bench_env = bench("bench_env")
    monkeypatch.setattr(bench_env, "steps_per_second", never("timing"))
    code, _, err = run(monkeypatch, capsys, bench_env, "--env-id", env_id)
    assert_one_line_error(code, err, env_id, "GreenhouseHarvest-v0", "GreenhouseHarvest-Rows-v0")


def test_bench_env_help_lists_the_valid_env_ids(bench, monkeypatch, capsys):
    code, out, _ = run(monkeypatch, capsys, bench("bench_env"), "--help")
    assert code == 0 and "GreenhouseHarvest-Rows-v0" in out and "GreenhouseHarvest-Static-v0" in out


# bench_deploy.py


def test_bench_deploy_refuses_bad_input_before_exporting_or_timing(bench, monkeypatch, capsys, tmp_path):
    bench_deploy = bench("bench_deploy")
    monkeypatch.setattr(bench_deploy, "measure", never("the measurement"))
    code, _, err = run(monkeypatch, capsys, bench_deploy, "--episodes", "0")
    assert_usage_error(code, err, "--episodes")
    code, _, err = run(monkeypatch, capsys, bench_deploy, "--models", tmp_path / "none.zip")
    assert_one_line_error(code, err, "no model file", "none.zip")


def test_bench_deploy_times_the_three_ways_and_names_its_command_commit_and_machine(bench, monkeypatch, capsys):
    code, out, err = run(monkeypatch, capsys, bench("bench_deploy"), "--episodes", "2", "--models",
                         MODELS / "drqn-paper-network.zip")  # fmt: skip
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("# command: ") and "bench_deploy.py --episodes 2" in lines[0] and "commit: " in lines[0]
    assert lines[1] == f"# machine: {machine_line()}" and "onnxruntime " in lines[2]
    rows = [line.split() for line in lines if line.startswith("drqn-paper-network ")]
    assert [row[1] for row in rows] == ["onnx", "torch", "agent", "ort-run"] and rows[0][-2:] == ["1.00", "1.00"]
    assert len({row[2] for row in rows[:3]}) == 1 and int(rows[0][2]) > 2  # the same episodes' steps, each way
    assert rows[3][2] == "20000"  # the bare session runs
    assert "onnx played the torch model's actions in 2 of 2 episodes" in out


# bench_algorithms.py


@pytest.mark.parametrize("script, long_work", [("bench_algorithms", "steps_per_second"), ("bench_pomdp", "run")])
@pytest.mark.parametrize("variant", ["bogus_key=1", "train_freq=abc", "train_freq=-3"])
def test_a_bad_drqn_variant_is_refused_before_anything_is_timed_or_trained(
    bench, monkeypatch, capsys, script, long_work, variant
):
    module = bench(script)
    monkeypatch.setattr(module, long_work, never(long_work))
    code, _, err = run(monkeypatch, capsys, module, "--n-envs", "1", "--drqn-variant", variant)
    assert_one_line_error(code, err, f"--drqn-variant {variant}")


@pytest.mark.parametrize("option, value", [("--steps", "0"), ("--steps", "-5"), ("--repeats", "0"), ("--n-envs", "0")])
def test_bench_algorithms_refuses_counts_below_one(bench, monkeypatch, capsys, option, value):
    bench_algorithms = bench("bench_algorithms")
    monkeypatch.setattr(bench_algorithms, "steps_per_second", never("timing"))
    code, _, err = run(monkeypatch, capsys, bench_algorithms, "--n-envs", "1", option, value)
    assert_usage_error(code, err, option)


def test_bench_algorithms_refuses_a_warmup_below_the_largest_learning_starts(bench, monkeypatch, capsys):
    bench_algorithms = bench("bench_algorithms")
    monkeypatch.setattr(bench_algorithms, "steps_per_second", never("timing"))
    drqn_starts = inspect.signature(DRQN).parameters["learning_starts"].default
    code, _, err = run(monkeypatch, capsys, bench_algorithms, "--n-envs", "1", "--warmup", str(drqn_starts - 1))
    assert_one_line_error(code, err, f"learning_starts {drqn_starts}", "random-action")
    # A variant's own learning_starts counts too.
    args = ["--n-envs", "1", "--warmup", str(drqn_starts), "--drqn-variant", f"learning_starts={drqn_starts + 500}"]
    code, _, err = run(monkeypatch, capsys, bench_algorithms, *args)
    assert_one_line_error(code, err, f"learning_starts {drqn_starts + 500}", "DRQN learning_starts=")


def test_bench_algorithms_output_names_its_command_commit_seed_and_warmup(bench, monkeypatch, capsys):
    bench_algorithms = bench("bench_algorithms")
    monkeypatch.setattr(bench_algorithms, "steps_per_second", lambda *args: 1000.0)
    args = ["--n-envs", "1", "--repeats", "1", "--warmup", "1000", "--seed", "3"]
    code, out, err = run(monkeypatch, capsys, bench_algorithms, *args)
    assert code == 0, err
    header, machine, *table = out.splitlines()
    assert machine == f"# machine: {machine_line()}"  # the CPU and versions that decide the arithmetic
    assert header.startswith("# command: ") and "bench_algorithms.py --n-envs 1 --repeats 1" in header
    assert re.search(r"commit: [0-9a-f]{40}(-dirty)?;", header) and "seed: 3" in header
    assert "warm up: 1000 env steps" in header and "load average" in header
    assert table[0].startswith("HarvestVecEnv(1), ") and table[-1].startswith("goal: DRQN >= DQN (met)")


def test_bench_algorithms_help_describes_every_option(bench, monkeypatch, capsys):
    code, out, _ = run(monkeypatch, capsys, bench("bench_algorithms"), "--help")
    assert code == 0
    for option in ("--n-envs N_ENVS", "--repeats REPEATS", "--seed SEED"):
        assert re.search(rf"{option} +\w", out), option


# bench_pomdp.py


@pytest.mark.parametrize(
    "option, value", [("--steps", "0"), ("--steps", "-5"), ("--eval-episodes", "0"), ("--n-envs", "0")]
)
def test_bench_pomdp_refuses_counts_below_one(bench, monkeypatch, capsys, option, value):
    bench_pomdp = bench("bench_pomdp")
    monkeypatch.setattr(bench_pomdp, "run", never("training"))
    code, _, err = run(monkeypatch, capsys, bench_pomdp, option, value)
    assert_usage_error(code, err, option)


def test_bench_pomdp_output_names_its_command_commit_and_load(bench, monkeypatch, capsys):
    bench_pomdp = bench("bench_pomdp")
    monkeypatch.setattr(bench_pomdp, "run", lambda *args: (500.0, 1000.0))
    code, out, err = run(monkeypatch, capsys, bench_pomdp, "--n-envs", "1", "--seeds", "0")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("# command: ") and "bench_pomdp.py --n-envs 1 --seeds 0" in lines[0]
    assert re.search(r"commit: [0-9a-f]{40}", lines[0]) and "load average" in lines[0]
    assert lines[1] == f"# machine: {machine_line()}"
    assert lines[2].startswith("masked CartPole-v1") and lines[-1].startswith("load average (1 min) after")


# train_paper.py


@pytest.mark.parametrize(
    "option, value",
    [("--eval-episodes", "0"), ("--eval-episodes", "-5"), ("--eval-every", "-1"), ("--print-every", "0"),
     ("--episodes", "0"), ("--episodes", "-5"), ("--n-envs", "0"), ("--seed", "-1")],
)  # fmt: skip
def test_train_paper_refuses_bad_counts_before_training(bench, monkeypatch, capsys, tmp_path, option, value):
    train_paper = bench("train_paper")
    monkeypatch.setattr(train_paper, "make_vec_env", never("training"))
    code, _, err = run(monkeypatch, capsys, train_paper, "--out", tmp_path / "run", option, value)
    assert_usage_error(code, err, option)


def test_train_paper_refuses_an_unknown_preset_in_one_line(bench, monkeypatch, capsys, tmp_path):
    train_paper = bench("train_paper")
    monkeypatch.setattr(train_paper, "make_vec_env", never("training"))
    code, _, err = run(monkeypatch, capsys, train_paper, "--out", tmp_path / "run", "--preset", "nope")
    assert_one_line_error(code, err, "unknown preset 'nope'")


def test_train_paper_refuses_an_unknown_policy_setting_in_one_line(bench, monkeypatch, capsys, tmp_path):
    train_paper = bench("train_paper")
    monkeypatch.setattr(DRQN, "learn", never("training"))
    args = ["--out", tmp_path / "run", "--episodes", "2", "--n-envs", "2", "--set", "policy_kwargs.bogus=1"]
    code, _, err = run(monkeypatch, capsys, train_paper, *args)
    assert_one_line_error(code, err, "bogus")


def test_train_paper_refuses_an_output_path_it_cannot_create_before_training(bench, monkeypatch, capsys, tmp_path):
    train_paper = bench("train_paper")
    monkeypatch.setattr(train_paper, "make_vec_env", never("training"))
    (tmp_path / "a-file").write_text("")
    code, _, err = run(monkeypatch, capsys, train_paper, "--out", tmp_path / "a-file" / "run", "--episodes", "2")
    assert_one_line_error(code, err, "cannot create the directory")


def test_train_paper_help_says_how_long_a_held_out_check_is(bench, monkeypatch, capsys):
    code, out, _ = run(monkeypatch, capsys, bench("train_paper"), "--help")
    assert code == 0 and "200 held-out episodes" in " ".join(out.split())


def test_train_paper_never_overwrites_a_record_made_during_the_run(bench, monkeypatch, capsys, tmp_path):
    train_paper = bench("train_paper")
    out = tmp_path / "run"
    theirs = '{"someone": "else"}\n'
    real = train_paper.evaluate

    def evaluate_while_another_writes(*args, **kwargs):
        if not Path(f"{out}.json").exists():  # after training, before the outputs are written
            Path(f"{out}.json").write_text(theirs)
        return real(*args, **kwargs)

    monkeypatch.setattr(train_paper, "evaluate", evaluate_while_another_writes)
    args = ["--out", out, "--episodes", "2", "--n-envs", "2", "--eval-episodes", "2", *TINY_DRQN]
    code, _, err = run(monkeypatch, capsys, train_paper, *args)
    assert_one_line_error(code, err, f"{out}.json appeared during the run", f"{out}.new-1.zip", f"{out}.new-1.json")
    assert Path(f"{out}.json").read_text() == theirs
    assert not Path(f"{out}.zip").exists(), "no model of this run beside another run's record"
    record = json.loads(Path(f"{out}.new-1.json").read_text())
    assert record["episodes"] == 2 and len(record["per_episode"]["returns"]) == 2
    DRQN.load(f"{out}.new-1.zip", device="cpu")


def test_train_paper_keeps_its_outputs_when_its_folder_went_away_during_the_run(bench, monkeypatch, capsys, tmp_path):
    import shutil

    train_paper = bench("train_paper")
    out = tmp_path / "runs" / "run"
    real = train_paper.evaluate

    def evaluate_after_the_folder_went(*args, **kwargs):
        shutil.rmtree(out.parent, ignore_errors=True)  # after training, before the outputs are written
        return real(*args, **kwargs)

    monkeypatch.setattr(train_paper, "evaluate", evaluate_after_the_folder_went)
    args = ["--out", out, "--episodes", "2", "--n-envs", "2", "--eval-episodes", "2", *TINY_DRQN]
    code, _, _ = run(monkeypatch, capsys, train_paper, *args)
    assert code == 0 and json.loads(Path(f"{out}.json").read_text())["episodes"] == 2


def test_train_paper_keeps_its_outputs_elsewhere_when_they_cannot_be_written(bench, monkeypatch, capsys, tmp_path):
    import builtins
    import errno
    import re
    import tempfile

    train_paper = bench("train_paper")

    def full_disk(path, mode="r", *args, **kwargs):
        if mode == "xb":
            raise OSError(errno.ENOSPC, "No space left on device")
        return builtins.open(path, mode, *args, **kwargs)

    monkeypatch.setattr(train_paper, "open", full_disk, raising=False)
    elsewhere = tmp_path / "elsewhere"  # where the outputs are kept: a temporary folder
    elsewhere.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(elsewhere))
    out = tmp_path / "run"
    args = ["--out", out, "--episodes", "2", "--n-envs", "2", "--eval-episodes", "2", *TINY_DRQN]
    code, _, err = run(monkeypatch, capsys, train_paper, *args)
    assert_one_line_error(code, err, "No space left on device", "this run's outputs are")
    kept = re.search(r"this run's outputs are (\S+)\.\*", err).group(1)
    assert json.loads(Path(f"{kept}.json").read_text())["episodes"] == 2 and Path(f"{kept}.zip").is_file()
    assert Path(kept).parent.parent == elsewhere
    assert not [path for path in tmp_path.iterdir() if path != elsewhere], "nothing half-written beside --out"


def test_train_paper_refuses_a_leftover_snapshots_file_and_snapshots_of_a_run_that_validates_none(
    bench, monkeypatch, capsys, tmp_path
):
    train_paper = bench("train_paper")
    monkeypatch.setattr(train_paper, "make_vec_env", never("training"))
    out = tmp_path / "run"
    flags = ["--episodes", "2", "--n-envs", "2", "--eval-episodes", "2", *TINY_DRQN]
    code, _, err = run(monkeypatch, capsys, train_paper, "--out", out, "--save-snapshots", *flags)  # paper: validate 0
    assert_one_line_error(code, err, "--save-snapshots", "--validate-every N")
    Path(f"{out}.snapshots.pt").write_bytes(b"another run's")
    code, _, err = run(monkeypatch, capsys, train_paper, "--out", out, *flags)
    assert_one_line_error(code, err, f"{out}.snapshots.pt exists")


# study_snapshots.py


@pytest.fixture
def fake_run(tmp_path) -> Path:
    """A run's three files, of which only the snapshots' count and episodes are real: nothing may play them."""
    run = tmp_path / "run"
    episodes = [15, 30, 45]
    th.save([{"training_episodes": e, "score": 0.0, "state_dict": {"w": th.zeros(1)}} for e in episodes],
            f"{run}.snapshots.pt")  # fmt: skip
    validation = [{"training_episodes": e, "episodes": 5, "mean_return": 0.0, "collisions_per_episode": 0.0}
                  for e in episodes]  # fmt: skip
    Path(f"{run}.json").write_text(json.dumps({"env": {}, "selection": {"validation": validation}}))
    Path(f"{run}.zip").write_bytes(b"not a model")
    return run


def test_study_snapshots_says_how_to_make_the_snapshots_it_needs(bench, monkeypatch, capsys, tmp_path, fake_run):
    study = bench("study_snapshots")
    code, _, err = run(monkeypatch, capsys, study, tmp_path / "nope", "--average", "1")
    assert_one_line_error(
        code, err, f"no {tmp_path / 'nope'}.snapshots.pt; train it with train_paper.py --save-snapshots"
    )
    Path(f"{fake_run}.snapshots.pt").unlink()  # a run trained without --save-snapshots
    code, _, err = run(monkeypatch, capsys, study, fake_run, "--average", "1")
    assert_one_line_error(code, err, f"no {fake_run}.snapshots.pt; train it")


def test_study_snapshots_takes_the_run_named_by_its_zip(bench, monkeypatch, capsys, fake_run):
    code, _, err = run(monkeypatch, capsys, bench("study_snapshots"), f"{fake_run}.zip", "--average", "50")
    assert_one_line_error(code, err, f"{fake_run} has only 3 snapshots")


def test_study_snapshots_refuses_to_average_more_snapshots_than_there_are(bench, monkeypatch, capsys, fake_run):
    code, _, err = run(monkeypatch, capsys, bench("study_snapshots"), fake_run, "--average", "1", "50")
    assert_one_line_error(code, err, "--average 50", "only 3 snapshots")


@pytest.mark.parametrize(
    "args, option",
    [(["--average", "0"], "--average"), (["--average", "-1"], "--average"), (["--reselect", "0"], "--reselect"),
     (["--reselect", "-3"], "--reselect"), (["--average", "1", "--eval-episodes", "0"], "--eval-episodes"),
     (["--max-collisions", "-1"], "--max-collisions")],
)  # fmt: skip
def test_study_snapshots_refuses_out_of_range_options(bench, monkeypatch, capsys, fake_run, args, option):
    code, _, err = run(monkeypatch, capsys, bench("study_snapshots"), fake_run, *args)
    assert_usage_error(code, err, option)


def test_study_snapshots_output_names_its_command_and_commit(bench, monkeypatch, capsys, tmp_path):
    run_path = tmp_path / "run"
    model = DRQN("LstmQPolicy", HarvestVecEnv(1, seed=0), seed=0, policy_kwargs={"lstm_hidden_size": 8})
    model.save(f"{run_path}.zip")
    th.save([{"training_episodes": 10, "score": 0.0, "state_dict": model.policy.state_dict()}],
            f"{run_path}.snapshots.pt")  # fmt: skip
    Path(f"{run_path}.json").write_text(json.dumps({"env": {}, "selection": {"validation": []}}))
    args = [run_path, "--average", "1", "--validation-episodes", "1", "--eval-episodes", "1"]
    code, out, err = run(monkeypatch, capsys, bench("study_snapshots"), *args)
    assert code == 0, err
    header, row = (json.loads(line) for line in out.splitlines())
    assert "study_snapshots.py" in header["command"] and re.fullmatch(r"[0-9a-f]{40}(-dirty)?", header["git_commit"])
    assert header["eval_seed_start"] == 1_000_000 and row["average_of_last"] == 1


# probe_odometry.py and failure_modes.py


@pytest.mark.parametrize("script", ["probe_odometry", "failure_modes"])
def test_model_scripts_print_a_users_mistake_in_one_line(bench, monkeypatch, capsys, tmp_path, script):
    module = bench(script)
    (tmp_path / "notes.zip").write_text("not a model")
    cases = [
        ([tmp_path / "missing.zip"], "no model file"),
        ([tmp_path / "notes.zip"], "is not a Stable-Baselines3 model zip"),
        ([MODELS / "drqn-odometry.zip", "--env-id", "Nope-v0"], "'Nope-v0' is not a registered greenhouse env"),
        ([MODELS / "drqn-odometry.zip", "--env-id", "GreenhouseHarvest-MultiFruit-v0", "--episodes", "2"], "Discrete"),
    ]
    for args, phrase in cases:
        code, _, err = run(monkeypatch, capsys, module, *args)
        assert_one_line_error(code, err, phrase)


@pytest.mark.parametrize("episodes", ["1", "0", "-5"])
def test_probe_odometry_needs_two_episodes_to_fit_on_one_and_test_on_another(bench, monkeypatch, capsys, episodes):
    probe = bench("probe_odometry")
    code, _, err = run(monkeypatch, capsys, probe, MODELS / "drqn-odometry.zip", "--episodes", episodes)
    assert_usage_error(code, err, "--episodes")


def test_probe_odometry_says_it_needs_a_recurrent_model(bench, monkeypatch, capsys, tmp_path):
    from stable_baselines3 import DQN

    DQN("MlpPolicy", HarvestVecEnv(1, seed=0), buffer_size=10).save(tmp_path / "dqn.zip")
    code, _, err = run(monkeypatch, capsys, bench("probe_odometry"), tmp_path / "dqn.zip", "--episodes", "2")
    assert_one_line_error(code, err, "recurrent (DRQN)", "dqn model")


@pytest.mark.parametrize("args", [["--episodes", "0"], ["--episodes", "-5"], ["--tail", "0"], ["--tail", "-5"]])
def test_failure_modes_refuses_counts_below_one(bench, monkeypatch, capsys, args):
    module = bench("failure_modes")
    code, _, err = run(monkeypatch, capsys, module, MODELS / "drqn-paper-network.zip", "--episodes", "2", *args)
    assert_usage_error(code, err, args[0])


def test_probe_and_failure_modes_outputs_name_their_command_and_commit(bench, monkeypatch, capsys):
    code, out, err = run(monkeypatch, capsys, bench("probe_odometry"), MODELS / "drqn-odometry.zip", "--episodes", "2")
    assert code == 0, err
    probed = ast.literal_eval(out)
    assert "probe_odometry.py" in probed["command"] and re.fullmatch(r"[0-9a-f]{40}(-dirty)?", probed["git_commit"])
    assert probed["seed_start"] == 2_000_000 and "r2_row" in probed
    code, out, err = run(
        monkeypatch, capsys, bench("failure_modes"), MODELS / "drqn-paper-network.zip", "--episodes", "2"
    )
    assert code == 0, err
    counted = json.loads(out)
    assert "failure_modes.py" in counted["command"] and re.fullmatch(r"[0-9a-f]{40}(-dirty)?", counted["git_commit"])
    assert counted["seed_start"] == 1_000_000 and counted["episodes"] == 2


# variants.py


def fake_variant_run(run_dir: Path, seconds: float = 300.0) -> None:
    """A finished run directory: an untrained DRQN on a small greenhouse and the records train writes."""
    import yaml

    env = {"height": 5, "width": 5, "min_fruits": 2, "max_fruits": 3, "min_obstacles": 1, "max_obstacles": 2,
           "max_steps": 20}  # fmt: skip
    run_dir.mkdir(parents=True)
    DRQN("LstmQPolicy", HarvestVecEnv(2, seed=0, **env), policy_kwargs={"lstm_hidden_size": 8}).save(
        run_dir / "model.zip"
    )
    (run_dir / "config.yaml").write_text(yaml.safe_dump({"env_id": "GreenhouseHarvest-v0", "env": env, "drqn": {}}))
    (run_dir / "command.txt").write_text("# on a machine\ngh-harvest train --env-id X --seed 0\n")
    (run_dir / "training.json").write_text(json.dumps({"seconds": seconds, "episodes": 9000}))
    agents = {name: {"success_rate": rate, "mean_return": value, "collisions_per_episode": 0.01,
                     "steps_per_success": 30.0} for name, rate, value in
              (("drqn", 0.96, 930.0), ("frontier", 1.0, 1000.0), ("oracle", 1.0, 1200.0))}  # fmt: skip
    (run_dir / "evaluation.json").write_text(json.dumps({"agents": agents}))


def test_variants_judges_each_run_against_the_frontier_planner_and_ships_the_chosen_seed(
    bench, monkeypatch, capsys, tmp_path
):
    variants = bench("variants")
    monkeypatch.setattr(variants, "run_seed", lambda options, seed, run_dir: fake_variant_run(run_dir, 60.0 * seed))
    monkeypatch.setattr(variants, "MODELS", tmp_path / "models")
    code, out, err = run(monkeypatch, capsys, variants, "--out", tmp_path / "v", "--variants", "rows",
                         "--seeds", "0", "61", "--ship", "0")  # fmt: skip
    assert code == 0, err
    lines = out.splitlines()
    assert "commit: " in lines[0] and lines[1].startswith("# machine: ")
    rows = [line.split() for line in lines if line.startswith("rows ")]
    assert [row[-1] for row in rows] == ["4/4", "3/4"]  # 93 % of the planner's; 61 minutes is over Rows' 60
    record = json.loads((tmp_path / "models" / "drqn-rows.json").read_text())
    assert record["seed"] == 0 and record["train_command"] == "gh-harvest train --env-id X --seed 0"
    assert len(record["per_episode"]["returns"]) == 1000 and record["figures"]["vs frontier"] == 0.93
    assert (tmp_path / "models" / "drqn-rows.zip").is_file()


def test_variants_refuses_an_existing_output_and_a_ship_seed_it_does_not_train(bench, monkeypatch, capsys, tmp_path):
    variants = bench("variants")
    monkeypatch.setattr(variants, "run_seed", never("training"))
    code, _, err = run(monkeypatch, capsys, variants, "--out", tmp_path, "--seeds", "0")
    assert_one_line_error(code, err, "exists; choose another --out")
    code, _, err = run(monkeypatch, capsys, variants, "--out", tmp_path / "new", "--seeds", "0", "--ship", "1")
    assert_one_line_error(code, err, "--ship 1 is not among --seeds 0")
