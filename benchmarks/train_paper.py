"""The learning benchmark: DRQN with the paper's protocol, then the greedy agent on 1,000 held-out layouts.

Protocol: the ``--preset`` (default ``paper``; the shipped models are ``odometry`` and ``visits``, each a
Table I greenhouse, 20,000 training episodes, its ``drqn`` section and ``n_envs``/``seed``), training timed on
this machine; evaluation episode k plays the layout of
``HarvestEnv.reset(seed=1_000_000 + k)``, never trained on. Goal: success >= 95 %, collisions <= 0.05 per
episode, mean return >= 700, within 20 minutes of training.

    python benchmarks/train_paper.py --out runs/drqn-paper            # writes .zip and .json
    python benchmarks/train_paper.py --out /tmp/try --set seq_len=60 --set policy_kwargs.lstm_hidden_size=96
    python benchmarks/train_paper.py --out /tmp/try --previous-action-reward     # R2D2's extra LSTM inputs
    python benchmarks/train_paper.py --out /tmp/try --preset odometry --save-snapshots   # + OUT.snapshots.pt

``--set key=value`` (YAML values) overrides a ``drqn`` keyword argument, ``--set policy_kwargs.key=value`` one
entry of its ``policy_kwargs`` (the others stay the preset's): for experiments; the shipped model is made with
the preset alone. Nothing is overwritten: an existing ``--out`` is an error.
"""

from __future__ import annotations

import argparse
import copy
import io
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch as th
import yaml
from script_args import RUN_SUFFIXES, command_line, git_commit, non_negative_int, positive_int, user_errors_exit_2
from stable_baselines3.common.callbacks import BaseCallback

from gh_harvest import HarvestConfig
from gh_harvest.algorithms import build_algorithm, run_wrapping
from gh_harvest.callbacks import KeepBestOnValidation
from gh_harvest.drqn import DRQN
from gh_harvest.errors import UserError
from gh_harvest.evaluation import evaluate
from gh_harvest.machine import describe_machine
from gh_harvest.make import make_vec_env
from gh_harvest.overrides import NotAMapping, set_path
from gh_harvest.run_config import load_preset, validate, with_defaults
from gh_harvest.seeds import EVAL_SEED_START, VALIDATION_SEED_START

GOALS = {"success_rate": 0.95, "collisions_per_episode": 0.05, "mean_return": 700.0, "train_minutes": 20.0}
HELD_OUT_CHECK_EPISODES = 200  # each --eval-every check's held-out episodes


class ProgressPrinter(BaseCallback):
    """Prints training progress every ``every`` episodes, and evaluates on held-out layouts if asked.

    Evaluation time is excluded from the training time (``eval_seconds`` keeps it).
    """

    def __init__(self, every: int, eval_every: int, eval_episodes: int, env_kwargs: dict[str, Any]):
        super().__init__()
        self.every, self.eval_every, self.eval_episodes, self.env_kwargs = every, eval_every, eval_episodes, env_kwargs
        self.next_print, self.next_eval = every, eval_every or None
        self.eval_seconds = 0.0
        self.curve: list[dict[str, Any]] = []
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        model: DRQN = self.model  # type: ignore[assignment]
        episodes = model._episode_num
        if episodes >= self.next_print:
            self.next_print += self.every
            returns = list(model._ep_returns)
            elapsed = time.perf_counter() - self.start - self.eval_seconds
            success = sum(model.ep_success_buffer) / max(1, len(model.ep_success_buffer))
            print(
                f"episodes {episodes:>6}  steps {model.num_timesteps:>9,}  train {elapsed:7.1f}s  "
                f"eps {model.exploration_rate:.3f}  recent return {sum(returns) / max(1, len(returns)):8.1f}  "
                f"success {success:.2f}  load {os.getloadavg()[0]:.2f}",
                flush=True,
            )
        if self.next_eval is not None and episodes >= self.next_eval:
            self.next_eval += self.eval_every
            start = time.perf_counter()
            result = evaluate(model, self.eval_episodes, env_kwargs=self.env_kwargs)
            self.eval_seconds += time.perf_counter() - start
            point = {**result.summary(), "training_episodes": episodes}  # summary() has its own "episodes"
            self.curve.append(point)
            print(f"  held-out ({self.eval_episodes}): {json.dumps(result.summary())}", flush=True)
        return True


class KeepBestKeepingAll(KeepBestOnValidation):
    """``KeepBestOnValidation`` that also keeps a copy of every validated snapshot, for offline study."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.snapshots: list[dict[str, Any]] = []

    def validate(self) -> float:
        score = super().validate()
        weights = copy.deepcopy(self.model.policy.state_dict())
        self.snapshots.append({"training_episodes": self.episodes, "score": score, "state_dict": weights})
        return score


def write_outputs(out: Path, contents: dict[str, bytes]) -> Path:
    """Write ``OUT + suffix`` for each suffix of ``contents``, each file created exclusively; the OUT written to.

    ``OUT``'s files are checked at the start, but a run takes minutes: if one appeared since, none of them is
    replaced (those of ours already written are taken back, so a model never sits beside another run's record) and
    all go to the first free ``OUT.new-N`` instead.
    """
    for base in (out, *(Path(f"{out}.new-{n}") for n in range(1, 1000))):
        written: list[Path] = []
        try:
            base.parent.mkdir(parents=True, exist_ok=True)  # made at the start, but it may have gone since
            # Another run's file of any suffix, even one this run does not write (its snapshots would pass for ours).
            if any(Path(f"{base}{suffix}").exists() for suffix in RUN_SUFFIXES):
                raise FileExistsError
            for suffix, data in contents.items():
                path = Path(f"{base}{suffix}")
                with open(path, "xb") as file:  # "x": never replaces a file, whoever made it
                    written.append(path)
                    file.write(data)
            return base
        except FileExistsError:
            for path in written:
                path.unlink()
        except OSError as error:  # a full disk, a folder made unwritable: keep the minutes of training anyway
            for path in written:
                path.unlink(missing_ok=True)
            kept = Path(tempfile.mkdtemp(prefix="train_paper-")) / out.name
            for suffix, data in contents.items():
                Path(f"{kept}{suffix}").write_bytes(data)
            raise UserError(
                f"cannot write {base}'s outputs ({error.strerror}); this run's outputs are {kept}.*"
            ) from None
    raise UserError(f"{out}.new-1 to .new-999 are all taken; this run's outputs are lost")


def serialized(save: Callable[[io.BytesIO], object]) -> bytes:
    """What ``save(file)`` writes to a file, as bytes."""
    buffer = io.BytesIO()
    save(buffer)
    return buffer.getvalue()


def output_directory(out: Path) -> None:
    """Create ``--out``'s directory now: a path that cannot be written must fail before training, not after."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:  # a parent that is a file, or no permission
        raise UserError(f"--out {out}: cannot create the directory {out.parent}: {error.strerror}") from None
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: the directory {out.parent} is not writable; choose another --out")


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Train, evaluate and write the model and its record; 2 on a bad option or a clash with another file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output path without suffix: writes OUT.zip and OUT.json")
    parser.add_argument("--preset", default="paper", help="a preset of gh_harvest/presets: paper, odometry or visits")
    parser.add_argument("--seed", type=non_negative_int, default=None, help="default: the preset's")
    parser.add_argument("--episodes", type=positive_int, default=None, help="default: the preset's (20000)")
    parser.add_argument("--n-envs", type=positive_int, default=None, help="default: the preset's")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a drqn kwarg")
    parser.add_argument(
        "--previous-action-reward",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="feed the previous action and reward to the LSTM (default: the preset's, off)",
    )
    parser.add_argument(
        "--visit-targets",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="give drqn's auxiliary_loss its targets (where the robot has stood; default: the preset's, off)",
    )
    parser.add_argument(
        "--home-targets",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="add the base's direction to the visit targets (default: the preset's, off)",
    )
    parser.add_argument("--eval-episodes", type=positive_int, default=1000, help="held-out layouts played at the end")
    parser.add_argument(
        "--validate-every",
        type=int,
        default=None,
        help="episodes between validations; keep the best snapshot (0: keep the last weights; default: the preset's)",
    )
    parser.add_argument("--validate-from", type=int, default=None, help="first episode count to validate at")
    parser.add_argument("--validation-episodes", type=int, default=None)
    parser.add_argument(
        "--validation-max-collisions",
        type=float,
        default=None,
        help="keep snapshots with at most this many collisions per validation episode first (default: the preset's)",
    )
    parser.add_argument(
        "--eval-every",
        type=non_negative_int,
        default=0,
        help=f"episodes between held-out checks of {HELD_OUT_CHECK_EPISODES} held-out episodes each, "
        "not counted as training time (0: none)",
    )
    parser.add_argument("--print-every", type=positive_int, default=1000, help="episodes between progress lines")
    parser.add_argument(
        "--save-snapshots", action="store_true", help="also write every validated snapshot to OUT.snapshots.pt"
    )
    args = parser.parse_args(argv)

    out = Path(args.out)
    # OUT plus a suffix, never with_suffix: "--out runs/eps0.5" must not write runs/eps0.zip.
    model_path, record_path, snapshots_path = Path(f"{out}.zip"), Path(f"{out}.json"), Path(f"{out}.snapshots.pt")
    for path in (model_path, record_path, snapshots_path):  # a leftover snapshots file too: it would pass for ours
        if path.exists():
            raise UserError(f"{path} exists; choose another --out or move it away")
    output_directory(out)
    commit = git_commit()  # the code that trains, before anyone edits the tree during a 20-minute run
    preset = with_defaults(load_preset(args.preset))  # a preset leaves the optional run settings out
    kwargs = copy.deepcopy(preset["drqn"])
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            raise UserError(f"--set takes KEY=VALUE, got {item!r}")
        try:
            set_path(kwargs, key, yaml.safe_load(value))
        except NotAMapping:
            raise UserError(f"--set {key}: {key.rpartition('.')[0]} is not a mapping of settings") from None
    seed = preset["seed"] if args.seed is None else args.seed
    episodes = preset["episodes"] if args.episodes is None else args.episodes
    n_envs = preset["n_envs"] if args.n_envs is None else args.n_envs
    env_kwargs = dict(preset.get("env") or {})  # HarvestConfig fields; the defaults are Table I
    max_steps = HarvestConfig.from_kwargs(**env_kwargs).max_steps

    th.set_num_threads(1)
    # Flags override the preset's run settings; unset ones keep the preset's, as gh-harvest train does.
    flags = {"previous_action_reward": args.previous_action_reward, "visit_targets": args.visit_targets,
             "home_targets": args.home_targets,
             "validate_every": args.validate_every, "validate_from": args.validate_from,
             "validation_episodes": args.validation_episodes,
             "validation_max_collisions": args.validation_max_collisions}  # fmt: skip
    config = {**preset, "algo": "drqn", "drqn": kwargs, "env": env_kwargs} | {
        key: value for key, value in flags.items() if value is not None
    }
    # The run's own counts too, so validate judges what trains (a seed above numpy's range, say).
    config |= {"seed": seed, "episodes": episodes, "n_envs": n_envs}
    validate(config)  # the rules gh-harvest train applies (a collision limit >= 0, home targets on visit targets)
    if args.save_snapshots and not config["validate_every"]:
        raise UserError(
            "--save-snapshots keeps the validated snapshots, and this run validates none; add --validate-every N"
        )
    env = make_vec_env(n_envs, seed=seed, env_kwargs=env_kwargs, **run_wrapping(config))
    model: DRQN = build_algorithm(config, env, seed)  # type: ignore[assignment]
    policy = kwargs.pop("policy")
    progress = ProgressPrinter(args.print_every, args.eval_every, HELD_OUT_CHECK_EPISODES, env_kwargs)
    callbacks: list[BaseCallback] = [progress]
    keep_best = None
    if config["validate_every"]:
        # Validation is part of training: its time counts (unlike the held-out checks of --eval-every).
        keeper = KeepBestKeepingAll if args.save_snapshots else KeepBestOnValidation
        keep_best = keeper.from_run_config(config)
        callbacks.append(keep_best)
    load_before = os.getloadavg()
    start, cpu_start = time.perf_counter(), time.process_time()
    # A step cap that never binds first (as gh-harvest train's): when the budget's last episode ends, each other
    # env may be up to max_steps into an episode of its own. DRQN stops at the episode budget.
    step_cap = (episodes + n_envs) * max_steps
    model.learn(step_cap, callback=callbacks, total_episodes=episodes, log_interval=None)
    train_seconds = time.perf_counter() - start - progress.eval_seconds
    # CPU time says what the training costs whatever else the machine runs (eval time included; it is small).
    train_cpu_seconds = time.process_time() - cpu_start
    load_after = os.getloadavg()
    print(f"trained {model._episode_num} episodes, {model.num_timesteps:,} steps in {train_seconds:.0f}s", flush=True)

    result = evaluate(model, args.eval_episodes, seed=EVAL_SEED_START, env_kwargs=env_kwargs)
    # Saved now, before any weights are swapped in for reporting below; written with the record at the end.
    outputs: dict[str, bytes] = {".zip": serialized(model.save)}
    selection: dict[str, Any] = {"kept": "last weights"}
    if isinstance(keep_best, KeepBestKeepingAll):
        outputs[".snapshots.pt"] = serialized(lambda file: th.save(keep_best.snapshots, file))
    if keep_best is not None:
        # Reported, never chosen on: the held-out figures of the last weights beside the kept ones.
        with keep_best.last_weights():
            last = evaluate(model, args.eval_episodes, seed=EVAL_SEED_START, env_kwargs=env_kwargs)
        selection = {
            "kept": f"best validation {keep_best.metric} at {keep_best.best_episodes} episodes",
            "max_collisions": keep_best.max_collisions,
            "validation_seed_start": VALIDATION_SEED_START,
            "validation_seconds": keep_best.seconds,
            "validation": keep_best.history,
            "last_weights_held_out": last.summary(),
        }
        print(f"kept the weights of episode {keep_best.best_episodes}; last weights held-out: {last.summary()}")
    metrics = {**result.summary(), "train_minutes": train_seconds / 60.0, "train_cpu_minutes": train_cpu_seconds / 60}
    met = {
        "success_rate": metrics["success_rate"] >= GOALS["success_rate"],
        "collisions_per_episode": metrics["collisions_per_episode"] <= GOALS["collisions_per_episode"],
        "mean_return": metrics["mean_return"] >= GOALS["mean_return"],
        "train_minutes": metrics["train_minutes"] <= GOALS["train_minutes"],
    }
    record = {
        "command": command_line(__file__, argv),
        "git_commit": commit,
        "seed": seed,
        "episodes": episodes,
        "episodes_trained": model._episode_num,  # the budget, plus any other env's episode ending on its last step
        "n_envs": n_envs,
        "timesteps": model.num_timesteps,
        "policy": policy,
        "drqn_kwargs": kwargs,
        "previous_action_reward": config["previous_action_reward"],
        "visit_targets": config["visit_targets"],
        "home_targets": config["home_targets"],
        "env": env_kwargs,
        "evaluation": f"{args.eval_episodes} held-out layouts: episode k = HarvestEnv.reset(seed={EVAL_SEED_START}+k)",
        "metrics": metrics,
        "goals": GOALS,
        "goals_met": met,
        "curve": progress.curve,
        "selection": selection,
        "per_episode": {"returns": list(result.returns), "successes": list(result.successes)},
        "machine": {**describe_machine(), "load_before": load_before, "load_after": load_after},
    }
    outputs[".json"] = (json.dumps(record, indent=2) + "\n").encode()
    written = write_outputs(out, outputs)
    print(json.dumps({"metrics": metrics, "goals_met": met}, indent=2))
    if written != out:
        taken = [f"{out}{suffix}" for suffix in RUN_SUFFIXES if Path(f"{out}{suffix}").exists()]
        ours = ", ".join(f"{written}{suffix}" for suffix in outputs)
        what = (
            f"{', '.join(taken)} appeared during the run and {'is' if len(taken) == 1 else 'are'} kept"
            if taken
            else (f"{out}'s outputs appeared during the run")
        )
        print(f"error: {what}; this run's outputs are {ours}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
