"""Offline studies of a run's validated snapshots (``train_paper.py --save-snapshots`` writes ``OUT.snapshots.pt``).

``--average K ...``: weight averaging (SWA, Izmailov et al. 2018; for RL, Nikishin et al. 2018): the mean of the
last K snapshots' weights, for each K, played greedily on the validation layouts and on the held-out ones.

``--reselect N``: every snapshot played on N validation layouts, and the one that a run validating on N layouts
would have kept (best mean return) played on the held-out ones. Training does not depend on the number of
validation layouts (they are played on their own envs, and greedily), so this is exactly what
``--validation-episodes N`` would have kept, without its training time.

Held-out figures are reported, never chosen on.

    python benchmarks/study_snapshots.py runs/odometry-seed-4 --average 1 3 5 10 21
    python benchmarks/study_snapshots.py runs/odometry-seed-4 --reselect 1000
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import torch as th

from gh_harvest import DRQN
from gh_harvest.evaluation import EVAL_SEED_START, VALIDATION_SEED_START, EvaluationResult, evaluate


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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="the --out of train_paper.py (without suffix)")
    parser.add_argument("--average", type=int, nargs="+", metavar="K", help="average the last K snapshots")
    parser.add_argument("--reselect", type=int, metavar="N", help="choose again on N validation layouts")
    parser.add_argument("--validation-episodes", type=int, default=200, help="for --average")
    parser.add_argument("--eval-episodes", type=int, default=1000)
    args = parser.parse_args()
    if not args.average and not args.reselect:
        parser.error("give --average K ... or --reselect N")
    th.set_num_threads(1)
    snapshots: list[dict[str, Any]] = th.load(f"{args.run}.snapshots.pt")
    env_kwargs = json.loads(Path(f"{args.run}.json").read_text())["env"]
    model = DRQN.load(f"{args.run}.zip", device="cpu")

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
    if args.reselect:
        scores = []
        for snapshot in snapshots:
            validation = play(snapshot["state_dict"], args.reselect, VALIDATION_SEED_START)
            scores.append(validation.mean_return)
            row = {"episode": snapshot["training_episodes"]} | figures(validation, f"validation_{args.reselect}")
            print(json.dumps(row), flush=True)
        best = snapshots[max(range(len(scores)), key=scores.__getitem__)]
        row = {"kept_on_validation": args.reselect, "episode": best["training_episodes"]}
        row |= figures(play(best["state_dict"], args.eval_episodes, EVAL_SEED_START), "held_out")
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
