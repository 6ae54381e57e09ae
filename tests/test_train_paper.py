"""benchmarks/train_paper.py: the model it saves is the one its record describes, kept snapshot included."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch as th

from gh_harvest import DRQN
from gh_harvest.evaluation import evaluate

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "train_paper.py"


def test_the_saved_model_plays_the_recorded_held_out_episodes(tmp_path):
    out = tmp_path / "run-0.5"  # a dot in the name must not eat the suffix
    small = ["--set", "learning_starts=100", "--set", "batch_size=4", "--set", "policy_kwargs.lstm_hidden_size=8"]
    args = ["--out", str(out), "--preset", "odometry", "--episodes", "60", "--n-envs", "2", "--eval-episodes", "20",
            "--validate-every", "15", "--validate-from", "15", "--validation-episodes", "5", "--print-every", "1000",
            "--save-snapshots", *small]  # fmt: skip
    done = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    record = json.loads(Path(f"{out}.json").read_text())
    assert record["previous_action_reward"] is True and record["selection"]["kept"].startswith("best validation")
    # A dotted --set changes one policy_kwargs entry and keeps the preset's others.
    assert record["drqn_kwargs"]["policy_kwargs"] == {"net_arch": [64], "lstm_hidden_size": 8}
    model = DRQN.load(f"{out}.zip", device="cpu")
    result = evaluate(model, 20)
    np.testing.assert_allclose(result.returns, record["per_episode"]["returns"])
    # --save-snapshots: one snapshot per validation, and the kept one is the saved model.
    snapshots = th.load(f"{out}.snapshots.pt")
    validations = record["selection"]["validation"]
    assert [s["training_episodes"] for s in snapshots] == [v["training_episodes"] for v in validations]
    assert len(snapshots) >= 4, "validated at 15, 30, 45 and 60 episodes"
    kept_at = int(record["selection"]["kept"].split(" at ")[1].split()[0])
    kept = next(s["state_dict"] for s in snapshots if s["training_episodes"] == kept_at)
    for name, value in model.policy.state_dict().items():
        th.testing.assert_close(value, kept[name])
    # study_snapshots.py choosing again on the run's own 5 validation layouts keeps the run's snapshot.
    study = Path(__file__).resolve().parents[1] / "benchmarks" / "study_snapshots.py"
    args_study = [str(out), "--reselect", "5", "--eval-episodes", "20", "--average", "1"]
    done = subprocess.run([sys.executable, str(study), *args_study], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rows = [json.loads(line) for line in done.stdout.splitlines()]
    assert rows[-1]["kept_episode"] == kept_at
    assert rows[-1]["held_out_return"] == record["metrics"]["mean_return"]
    assert rows[0]["from_episode"] == validations[-1]["training_episodes"]  # the average of one: the last weights
    # --max-collisions 0 on the record's own validation figures: the best return among collision-free snapshots.
    args_study = [str(out), "--max-collisions", "0", "--eval-episodes", "20"]
    done = subprocess.run([sys.executable, str(study), *args_study], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    row = json.loads(done.stdout.splitlines()[-1])
    pool = [v for v in validations if v["collisions_per_episode"] == 0] or validations
    assert row["kept_episode"] == max(pool, key=lambda v: v["mean_return"])["training_episodes"]
    again = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "exists" in again.stderr, "an existing record is never overwritten"


def test_the_run_trains_its_whole_episode_budget_when_episodes_run_long(tmp_path):
    # 16 envs, 2 episodes: every env is inside a long first episode when the budget's last one ends.
    out = tmp_path / "short"
    small = ["--set", "learning_starts=100", "--set", "batch_size=4", "--set", "policy_kwargs.lstm_hidden_size=8"]
    args = ["--out", str(out), "--episodes", "2", "--n-envs", "16", "--eval-episodes", "2", "--print-every", "1000"]
    done = subprocess.run([sys.executable, str(SCRIPT), *args, *small], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    record = json.loads(Path(f"{out}.json").read_text())
    assert record["episodes"] == 2 and record["episodes_trained"] >= 2
