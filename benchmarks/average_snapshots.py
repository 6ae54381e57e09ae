"""Weight averaging (SWA, Izmailov et al. 2018; for RL, Nikishin et al. 2018) of a run's validated snapshots.

Reads ``OUT.snapshots.pt`` of ``train_paper.py --save-snapshots`` and ``OUT.zip`` (for the network), averages the
weights of the last k snapshots for each k asked, and plays each average greedily on the validation layouts (the
ones a run may choose on) and on the held-out ones (reported, never chosen on).

    python benchmarks/average_snapshots.py /work/runs/odometry-seed-0 --last 1 5 10 21
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch as th

from gh_harvest import DRQN
from gh_harvest.evaluation import EVAL_SEED_START, VALIDATION_SEED_START, evaluate


def average(state_dicts: list[dict[str, th.Tensor]]) -> dict[str, th.Tensor]:
    """The entry-wise mean of state dicts with the same keys."""
    return {name: th.stack([sd[name].float() for sd in state_dicts]).mean(0) for name in state_dicts[0]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="the --out of train_paper.py (without suffix)")
    parser.add_argument("--last", type=int, nargs="+", default=[1, 5, 10], help="how many of the last snapshots")
    parser.add_argument("--validation-episodes", type=int, default=200)
    parser.add_argument("--eval-episodes", type=int, default=1000)
    args = parser.parse_args()
    th.set_num_threads(1)
    snapshots = th.load(f"{args.run}.snapshots.pt")
    record = json.loads(Path(f"{args.run}.json").read_text())
    env_kwargs = record["env"]
    model = DRQN.load(f"{args.run}.zip", device="cpu")
    rows = []
    for k in args.last:
        chosen = snapshots[-k:]
        model.policy.load_state_dict(average([s["state_dict"] for s in chosen]))
        validation = evaluate(model, args.validation_episodes, seed=VALIDATION_SEED_START, env_kwargs=env_kwargs)
        held_out = evaluate(model, args.eval_episodes, seed=EVAL_SEED_START, env_kwargs=env_kwargs)
        row = {
            "last": k,
            "from_episode": chosen[0]["training_episodes"],
            "validation_success": validation.success_rate,
            "validation_return": validation.mean_return,
            "held_out_success": held_out.success_rate,
            "held_out_return": held_out.mean_return,
            "held_out_collisions": held_out.collisions_per_episode,
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
