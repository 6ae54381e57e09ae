"""DRQN on each variant: ``gh-harvest train --env-id ID`` on seeds 0-2, judged against the frontier planner.

Each run is the user's own command, ``gh-harvest train --env-id ID --seed S --run-dir OUT/NAME/seed-S``, in a
process of its own: without ``--preset`` it trains the variant's preset (``VARIANT_PRESETS``). The table reads each
run directory's held-out evaluation (1,000 layouts, DRQN beside the planners on the same layouts) against the
goals: success >= 95 %, collisions <= 0.05 per episode, mean return >= 90 % of the frontier planner's, and the
training minutes (validation included) within the variant's limit. ``--ship SEED`` copies that seed's model to
``models/drqn-NAME.zip`` with a record of it, ``models/drqn-NAME.json`` (what the replay test checks).

    python benchmarks/variants.py --out runs/variants
    python benchmarks/variants.py --variants static ripening --seeds 0 --out runs/v --ship 0
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from script_args import header_line, non_negative_int, provenance, user_errors_exit_2
from time_to_goal import run_seed

from gh_harvest.algorithms import load_model
from gh_harvest.errors import UserError
from gh_harvest.evaluation import evaluate
from gh_harvest.validation_goal import return_vs_frontier
from gh_harvest.yaml_files import read_yaml

VARIANTS = {
    "static": "GreenhouseHarvest-Static-v0",
    "ripening": "GreenhouseHarvest-Ripening-v0",
    "multifruit": "GreenhouseHarvest-MultiFruit-v0",
    "rows": "GreenhouseHarvest-Rows-v0",
}
MINUTES = {"rows": 60.0}  # the training time limits; 20 minutes elsewhere
GOALS = {"success_rate": 0.95, "collisions_per_episode": 0.05, "return_vs_frontier": 0.90}
MODELS = Path(__file__).resolve().parents[1] / "models"


def row(name: str, seed: int, run_dir: Path) -> dict[str, object]:
    """One run's figures, read from its run directory."""
    training = json.loads((run_dir / "training.json").read_text())
    agents = json.loads((run_dir / "evaluation.json").read_text())["agents"]
    drqn, frontier, oracle = agents["drqn"], agents["frontier"], agents["oracle"]
    figures = {
        "variant": name,
        "seed": seed,
        "minutes": training["seconds"] / 60,
        "episodes": training["episodes"],
        "success": drqn["success_rate"],
        "return": drqn["mean_return"],
        "frontier": frontier["mean_return"],
        "oracle": oracle["mean_return"],
        "vs frontier": return_vs_frontier(drqn["mean_return"], frontier["mean_return"]),
        "collisions/ep": drqn["collisions_per_episode"],
        "steps/success": drqn["steps_per_success"],
    }
    met = (
        figures["success"] >= GOALS["success_rate"],
        figures["collisions/ep"] <= GOALS["collisions_per_episode"],
        figures["vs frontier"] is not None and figures["vs frontier"] >= GOALS["return_vs_frontier"],
        figures["minutes"] <= MINUTES.get(name, 20.0),
    )
    return figures | {"goals met": f"{sum(met)}/4"}


HEAD = (f"{'variant':<10} {'seed':>4} {'minutes':>7} {'episodes':>8} {'success':>8} {'return':>7} {'frontier':>8} "
        f"{'vs frontier':>11} {'oracle':>7} {'collisions/ep':>13} {'steps/success':>13} {'goals met':>9}")  # fmt: skip


def format_row(f: dict[str, object]) -> str:
    """A table line."""
    steps = "-" if f["steps/success"] is None else f"{f['steps/success']:.1f}"
    ratio = "-" if f["vs frontier"] is None else f"{100 * f['vs frontier']:.1f} %"  # type: ignore[operator]
    return (f"{f['variant']:<10} {f['seed']:>4} {f['minutes']:>7.2f} {f['episodes']:>8,} {100 * f['success']:>6.1f} % "  # type: ignore[operator]
            f"{f['return']:>7,.0f} {f['frontier']:>8,.0f} {ratio:>11} {f['oracle']:>7,.0f} "  # type: ignore[operator]
            f"{f['collisions/ep']:>13.3f} {steps:>13} {f['goals met']:>9}")  # fmt: skip


def ship(name: str, seed: int, run_dir: Path, figures: dict[str, object], record_head: dict[str, object]) -> Path:
    """Copy a run's model to ``models/drqn-NAME.zip`` and write ``models/drqn-NAME.json``: how it was made, its
    figures and its held-out episodes (replayed again to list them)."""
    config = read_yaml(run_dir / "config.yaml")
    played = evaluate(load_model(run_dir / "model.zip"), 1000, env_kwargs=config["env"])
    agents = json.loads((run_dir / "evaluation.json").read_text())["agents"]
    record = {
        **record_head,
        "train_command": (run_dir / "command.txt").read_text().strip().splitlines()[-1],
        "seed": seed,
        "env_id": config["env_id"],
        "env": config["env"],
        "config": config,
        "drqn_kwargs": config["drqn"],
        "training": json.loads((run_dir / "training.json").read_text()),
        "evaluation": "1000 held-out layouts: episode k = HarvestEnv.reset(seed=1000000+k)",
        "metrics": played.summary(),
        "figures": figures,
        "planners": {key: value for key, value in agents.items() if key != "drqn"},
        "per_episode": {"returns": played.returns, "successes": played.successes},
    }
    MODELS.mkdir(exist_ok=True)
    shutil.copyfile(run_dir / "model.zip", MODELS / f"drqn-{name}.zip")
    path = MODELS / f"drqn-{name}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Train the variants' seeds, print the table; 2 on a bad option or a failed run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="a new directory: the runs go to OUT/NAME/seed-S")
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--seeds", type=non_negative_int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="passed to gh-harvest train")
    parser.add_argument("--ship", type=non_negative_int, metavar="SEED", help="ship this seed's model of each variant")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if out.exists():
        raise UserError(f"{out} exists; choose another --out")
    if args.ship is not None and args.ship not in args.seeds:
        raise UserError(f"--ship {args.ship} is not among --seeds {' '.join(map(str, args.seeds))}")
    extra = [word for item in args.set for word in ("--set", item)]
    print(header_line(__file__, argv, variants=" ".join(args.variants), seeds=" ".join(map(str, args.seeds))))
    print("goals: held-out success >= 95 %, collisions <= 0.05 / episode, return >= 90 % of the frontier planner's, "
          f"<= 20 min (rows {MINUTES['rows']:.0f})")  # fmt: skip
    print(HEAD, flush=True)
    head = {key: value for key, value in provenance(__file__, argv).items() if key != "load_average"}
    for name in args.variants:
        for seed in args.seeds:
            run_dir = out / name / f"seed-{seed}"
            run_seed(["--env-id", VARIANTS[name], *extra], seed, run_dir)
            figures = row(name, seed, run_dir)
            print(format_row(figures), flush=True)
            if seed == args.ship:
                print(f"  shipped: {ship(name, seed, run_dir, figures, head)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
