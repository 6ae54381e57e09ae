"""benchmarks/train_paper.py: the model it saves is the one its record describes, kept snapshot included."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import torch as th

import gh_harvest.callbacks
from gh_harvest.drqn import DRQN
from gh_harvest.evaluation import evaluate
from gh_harvest.machine import describe_machine

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPT = BENCHMARKS / "train_paper.py"
# A validation's scripted (mean return, collisions per episode), at 15, 30, 45 and 60 episodes: the highest return
# is the second's, and the highest among the collision-free ones the first's, so neither choice is the last weights.
SCRIPTED = [(-2.0, 0.0), (-1.0, 1.0), (-3.0, 0.0), (-4.0, 1.0)]


def script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_script(monkeypatch, capsys, name: str, *args: str) -> tuple[int, str, str]:
    """``python benchmarks/NAME.py ARGS`` in this process (so the test can script its validations)."""
    capsys.readouterr()
    with monkeypatch.context() as patch:
        patch.syspath_prepend(str(BENCHMARKS))  # the scripts import their shared script_args, as when run
        main = script(name).main
        patch.setattr(sys, "argv", [name, *map(str, args)])
        code = main()
    out, err = capsys.readouterr()
    return code, out, err


def test_the_saved_model_plays_the_recorded_held_out_episodes(tmp_path, monkeypatch, capsys):
    played = []  # what each validation really played
    real = gh_harvest.callbacks.evaluate

    def scripted(*args, **kwargs):
        # Played as they come, this run's best validation is its last (kept weights == last weights) and none is
        # free of collisions (a --max-collisions 0 choice would fall back to all): the scripted figures are not.
        played.append(real(*args, **kwargs))
        mean_return, collisions = SCRIPTED[len(played) - 1]
        return dataclasses.replace(played[-1], mean_return=mean_return, collisions_per_episode=collisions)

    monkeypatch.setattr(gh_harvest.callbacks, "evaluate", scripted)
    out = tmp_path / "run-0.5"  # a dot in the name must not eat the suffix
    small = ["--set", "learning_starts=100", "--set", "batch_size=4", "--set", "policy_kwargs.lstm_hidden_size=8"]
    args = ["--out", str(out), "--preset", "odometry", "--episodes", "60", "--n-envs", "2", "--eval-episodes", "20",
            "--validate-every", "15", "--validate-from", "15", "--validation-episodes", "5", "--print-every", "1000",
            "--save-snapshots", *small]  # fmt: skip
    code, _, err = run_script(monkeypatch, capsys, "train_paper", *args)
    assert code == 0, err
    record = json.loads(Path(f"{out}.json").read_text())
    assert record["previous_action_reward"] is True and record["selection"]["kept"].startswith("best validation")
    assert record["machine"].items() >= describe_machine().items() and "load_before" in record["machine"]
    # A dotted --set changes one policy_kwargs entry and keeps the preset's others.
    assert record["drqn_kwargs"]["policy_kwargs"] == {"net_arch": [64], "lstm_hidden_size": 8}
    model = DRQN.load(f"{out}.zip", device="cpu")
    result = evaluate(model, 20)
    np.testing.assert_allclose(result.returns, record["per_episode"]["returns"])
    # --save-snapshots: one snapshot per validation, and the kept one is the saved model.
    snapshots = th.load(f"{out}.snapshots.pt")
    validations = record["selection"]["validation"]
    checked_at = [v["training_episodes"] for v in validations]
    assert [s["training_episodes"] for s in snapshots] == checked_at == [15, 30, 45, 60]
    kept_at = int(record["selection"]["kept"].split(" at ")[1].split()[0])
    assert kept_at == 30, "the highest scripted return"
    kept = snapshots[1]["state_dict"]
    for name, value in model.policy.state_dict().items():
        th.testing.assert_close(value, kept[name])
    last = snapshots[-1]["state_dict"]
    assert not all(th.equal(kept[name], last[name]) for name in kept)
    # Reported beside the kept ones: the last weights' held-out figures. They differ here, so a report of the kept
    # weights in their place would show.
    last_held_out = record["selection"]["last_weights_held_out"]
    assert last_held_out["mean_return"] != record["metrics"]["mean_return"]

    # study_snapshots.py: the average of one snapshot is the last weights, played as the record reports them; choosing
    # again on the run's own 5 validation layouts replays each validation and keeps the best of what they played
    # (--validation-episodes only sizes the average's validation, which nothing here checks).
    args_study = [str(out), "--reselect", "5", "--eval-episodes", "20", "--average", "1", "--validation-episodes", "5"]
    code, stdout, err = run_script(monkeypatch, capsys, "study_snapshots", *args_study)
    assert code == 0, err
    header, *rows = [json.loads(line) for line in stdout.splitlines()]
    assert header["command"].endswith(" ".join(args_study)) and header["git_commit"]
    assert header["machine"] == describe_machine()
    assert rows[0]["from_episode"] == 60 and rows[0]["held_out_return"] == last_held_out["mean_return"]
    assert [row["validation_5"] for row in rows[1:-1]] == [result.summary() for result in played]
    best = max(range(len(played)), key=lambda k: played[k].mean_return)  # the first of equals
    assert rows[-1]["kept_episode"] == checked_at[best]
    model.policy.load_state_dict(snapshots[best]["state_dict"])
    assert rows[-1]["held_out_return"] == evaluate(model, 20).mean_return
    # --max-collisions 0 on the record's own validation figures: the best return among collision-free snapshots.
    args_study = [str(out), "--max-collisions", "0", "--eval-episodes", "20"]
    code, stdout, err = run_script(monkeypatch, capsys, "study_snapshots", *args_study)
    assert code == 0, err
    assert json.loads(stdout.splitlines()[-1])["kept_episode"] == 15
    code, _, err = run_script(monkeypatch, capsys, "train_paper", *args)
    assert code == 2 and "exists" in err, "an existing record is never overwritten"


def test_the_run_trains_its_whole_episode_budget_when_episodes_run_long(tmp_path):
    # 16 envs, 2 episodes: every env is inside a long first episode when the budget's last one ends.
    out = tmp_path / "short"
    small = ["--set", "learning_starts=100", "--set", "batch_size=4", "--set", "policy_kwargs.lstm_hidden_size=8"]
    args = ["--out", str(out), "--episodes", "2", "--n-envs", "16", "--eval-episodes", "2", "--print-every", "1000"]
    done = subprocess.run([sys.executable, str(SCRIPT), *args, *small], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    record = json.loads(Path(f"{out}.json").read_text())
    assert record["episodes"] == 2 and record["episodes_trained"] >= 2
