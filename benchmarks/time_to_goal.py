"""Time to goal: ``gh-harvest train`` on seeds 0-4 of a preset, one after another, and one table of their figures.

Each seed is the user's own command, ``gh-harvest train --preset PRESET --seed S --run-dir OUT/seed-S``, in a
process of its own; the run stops itself once its validation layouts meet the preset's ``validation_goal`` (or
at its episode budget). The table reads each run directory: training wall time (validation included, the
held-out evaluation not), episodes, env steps, and the 1,000 held-out layouts' success, return and collisions,
judged against the goal (success >= 95 %, mean return >= 700, collisions <= 0.05 per episode, <= 5 minutes).

    python benchmarks/time_to_goal.py --out runs/ttg                   # the default preset, seeds 0-4
    python benchmarks/time_to_goal.py --preset visits --seeds 0 1 --out runs/ttg-visits
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from script_args import header_line, non_negative_int, user_errors_exit_2

from gh_harvest.errors import UserError
from gh_harvest.run_config import DEFAULT_PRESET

GOALS = {"success_rate": 0.95, "mean_return": 700.0, "collisions_per_episode": 0.05, "minutes": 5.0}
COLUMNS = ("seed", "minutes", "episodes", "env steps", "success", "return", "collisions/ep", "goals met")


def run_seed(options: Sequence[str], seed: int, run_dir: Path) -> None:
    """Train one seed through the command line, as a user would (``gh-harvest train OPTIONS``); its output goes to
    ``run_dir.log``."""
    command = [Path(sys.executable).with_name("gh-harvest"), "train", *options, "--seed", str(seed),
               "--run-dir", run_dir, "--no-progress"]  # fmt: skip
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    with open(f"{run_dir}.log", "w") as log:
        done = subprocess.run([str(word) for word in command], stdout=log, stderr=subprocess.STDOUT)
    if done.returncode != 0:
        raise UserError(f"gh-harvest train for seed {seed} exited {done.returncode}; see {run_dir}.log")


def row(seed: int, run_dir: Path) -> dict[str, object]:
    """One seed's figures, read from its run directory."""
    training = json.loads((run_dir / "training.json").read_text())
    held_out = json.loads((run_dir / "evaluation.json").read_text())["agents"]["drqn"]
    figures = {
        "seed": seed,
        "minutes": training["seconds"] / 60,
        "episodes": training["episodes"],
        "env steps": training["timesteps"],
        "success": held_out["success_rate"],
        "return": held_out["mean_return"],
        "collisions/ep": held_out["collisions_per_episode"],
    }
    met = (
        figures["success"] >= GOALS["success_rate"],
        figures["return"] >= GOALS["mean_return"],
        figures["collisions/ep"] <= GOALS["collisions_per_episode"],
        figures["minutes"] <= GOALS["minutes"],
    )
    return figures | {"goals met": f"{sum(met)}/4"}


def format_row(figures: dict[str, object]) -> str:
    """A table line."""
    cells = [
        f"{figures['seed']:>4}",
        f"{figures['minutes']:>7.2f}",
        f"{figures['episodes']:>8,}",
        f"{figures['env steps']:>10,}",
        f"{100 * figures['success']:>6.1f} %",  # type: ignore[operator]
        f"{figures['return']:>7,.0f}",
        f"{figures['collisions/ep']:>13.3f}",
        f"{figures['goals met']:>9}",
    ]
    return " ".join(cells)


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Train the seeds, print the table; 2 on a bad option or a failed run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="a new directory: the runs go to OUT/seed-S")
    parser.add_argument("--preset", default=DEFAULT_PRESET, help=f"the preset to train (default: {DEFAULT_PRESET})")
    parser.add_argument("--seeds", type=non_negative_int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="passed to gh-harvest train")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if out.exists():
        raise UserError(f"{out} exists; choose another --out")
    extra = [word for item in args.set for word in ("--set", item)]
    print(header_line(__file__, argv, preset=args.preset, seeds=" ".join(map(str, args.seeds))), flush=True)
    print(f"goals: held-out success >= 95 %, return >= 700, collisions <= 0.05 / episode, <= {GOALS['minutes']} min")
    print(f"{'seed':>4} {'minutes':>7} {'episodes':>8} {'env steps':>10} {'success':>8} {'return':>7} "
          f"{'collisions/ep':>13} {'goals met':>9}", flush=True)  # fmt: skip
    rows = []
    for seed in args.seeds:
        run_dir = out / f"seed-{seed}"
        run_seed(["--preset", args.preset, *extra], seed, run_dir)
        rows.append(row(seed, run_dir))
        print(format_row(rows[-1]), flush=True)
    minutes = [float(r["minutes"]) for r in rows]  # type: ignore[arg-type]
    every = all(r["goals met"] == "4/4" for r in rows)
    print(f"minutes {min(minutes):.2f}-{max(minutes):.2f}; every goal on every seed: {'yes' if every else 'NO'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
