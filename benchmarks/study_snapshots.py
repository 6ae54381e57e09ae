"""Offline studies of a run's validated snapshots (``train_paper.py --save-snapshots`` writes ``OUT.snapshots.pt``).

``--average K ...``: weight averaging (SWA, Izmailov et al. 2018; for RL, Nikishin et al. 2018): the mean of the
last K snapshots' weights, for each K, played greedily on the validation layouts and on the held-out ones.

``--reselect N``: every snapshot played on N validation layouts, and the one that a run validating on N layouts
would have kept (best mean return) played on the held-out ones. Training does not depend on the number of
validation layouts (they are played on their own envs, and greedily), so this is exactly what
``--validation-episodes N`` would have kept, without its training time.

``--max-collisions C``: the snapshot that ``KeepBestOnValidation(max_collisions=C)`` would have kept (those with at
most C collisions per validation episode first), chosen on the run's own validation figures (from its record), or
with ``--reselect N`` on N validation layouts; training does not depend on the choice, so this is exact.

Held-out figures are reported, never chosen on.

    python benchmarks/study_snapshots.py runs/odometry-seed-4 --average 1 3 5 10 21
    python benchmarks/study_snapshots.py runs/odometry-seed-4 --reselect 1000
    python benchmarks/study_snapshots.py runs/odometry-seed-4 --max-collisions 0.05 [--reselect 1000]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch as th
from script_args import RUN_SUFFIXES, non_negative_float, positive_int, provenance, user_errors_exit_2

from gh_harvest.callbacks import validation_rank
from gh_harvest.drqn import DRQN
from gh_harvest.errors import UserError
from gh_harvest.evaluation import evaluate
from gh_harvest.evaluation_report import EvaluationResult
from gh_harvest.seeds import EVAL_SEED_START, VALIDATION_SEED_START


def average(state_dicts: list[dict[str, th.Tensor]]) -> dict[str, th.Tensor]:
    """The entry-wise mean of state dicts with the same keys."""
    return {name: th.stack([sd[name].float() for sd in state_dicts]).mean(0) for name in state_dicts[0]}


def figures(result: EvaluationResult, prefix: str) -> dict[str, float]:
    """Success, mean return and collisions of ``result``, keyed with ``prefix``."""
    return {
        f"{prefix}_success": result.success_rate,
        f"{prefix}_return": result.mean_return,
        f"{prefix}_collisions": result.collisions_per_episode,
    }


def run_files(run: str) -> tuple[str, list[dict[str, Any]], dict[str, Any]]:
    """The run's ``--out`` (``RUN`` or one of its files named), its snapshots and its record; one line if missing."""
    if not Path(f"{run}.snapshots.pt").is_file():  # else RUN is the --out as given, whatever it ends in
        for suffix in RUN_SUFFIXES:
            run = run.removesuffix(suffix)
    snapshots_path, record_path, model_path = (Path(f"{run}{suffix}") for suffix in (".snapshots.pt", ".json", ".zip"))
    if not snapshots_path.is_file():
        raise UserError(f"no {snapshots_path}; train it with train_paper.py --save-snapshots (on a run that validates)")
    for path in (record_path, model_path):
        if not path.is_file():
            raise UserError(f"no {path} beside {snapshots_path}; pass the --out of a train_paper.py run")
    return run, th.load(snapshots_path), json.loads(record_path.read_text())


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Print one JSON line of provenance, then one per study row; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="the --out of train_paper.py (without suffix; a .zip is stripped)")
    parser.add_argument(
        "--average", type=positive_int, nargs="+", metavar="K", help="average the last K snapshots (1 to their number)"
    )
    parser.add_argument("--reselect", type=positive_int, metavar="N", help="choose again on N validation layouts")
    parser.add_argument(
        "--max-collisions", type=non_negative_float, metavar="C", help="choose again, preferring <= C collisions"
    )
    parser.add_argument("--validation-episodes", type=positive_int, default=200, help="for --average")
    parser.add_argument("--eval-episodes", type=positive_int, default=1000)
    args = parser.parse_args(argv)
    if not args.average and args.reselect is None and args.max_collisions is None:
        parser.error("give --average K ..., --reselect N or --max-collisions C")
    th.set_num_threads(1)
    run, snapshots, record = run_files(args.run)
    too_many = [k for k in args.average or [] if k > len(snapshots)]
    if too_many:
        raise UserError(f"--average {too_many[0]}: {run} has only {len(snapshots)} snapshots")
    if args.reselect is None and args.max_collisions is not None:
        # The run's own validation figures choose: they must be those of the snapshots.
        validations = record["selection"]["validation"]
        if [v["training_episodes"] for v in validations] != [s["training_episodes"] for s in snapshots]:
            raise UserError(f"{run}.json's validation history does not match its snapshots")
    env_kwargs = record["env"]
    model = DRQN.load(f"{run}.zip", device="cpu")
    seeds = {"validation_seed_start": VALIDATION_SEED_START, "eval_seed_start": EVAL_SEED_START}
    print(json.dumps(provenance(__file__, argv) | seeds), flush=True)

    def play(weights: dict[str, th.Tensor], episodes: int, seed: int) -> EvaluationResult:
        model.policy.load_state_dict(weights)
        return evaluate(model, episodes, seed=seed, env_kwargs=env_kwargs)

    for k in args.average or []:
        chosen = snapshots[-k:]
        weights = average([s["state_dict"] for s in chosen])
        row = {"average_of_last": k, "from_episode": chosen[0]["training_episodes"]}
        row |= figures(play(weights, args.validation_episodes, VALIDATION_SEED_START), "validation")
        row |= figures(play(weights, args.eval_episodes, EVAL_SEED_START), "held_out")
        print(json.dumps(row), flush=True)
    if args.reselect is not None or args.max_collisions is not None:
        if args.reselect is not None:
            validations = []
            for snapshot in snapshots:
                validations.append(play(snapshot["state_dict"], args.reselect, VALIDATION_SEED_START).summary())
                row = {"episode": snapshot["training_episodes"]}
                print(json.dumps(row | {f"validation_{args.reselect}": validations[-1]}), flush=True)
        else:  # the run's own validation figures (checked above)
            validations = record["selection"]["validation"]
        ranks = [validation_rank(v, "mean_return", args.max_collisions) for v in validations]
        best = max(range(len(ranks)), key=ranks.__getitem__)  # the first of equals, as KeepBestOnValidation
        row = {"validation_episodes": validations[best]["episodes"], "max_collisions": args.max_collisions}
        row |= {"kept_episode": snapshots[best]["training_episodes"]}
        row |= {"validation_return": validations[best]["mean_return"]}
        row |= {"validation_collisions": validations[best]["collisions_per_episode"]}
        row |= figures(play(snapshots[best]["state_dict"], args.eval_episodes, EVAL_SEED_START), "held_out")
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
