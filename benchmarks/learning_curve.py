"""A learning curve against wall time: a preset with overrides, validated every few seconds of training.

The exploration tool behind the default recipe: it trains like ``gh-harvest train`` (the same config, envs and
model), plays 200 validation layouts every ``--every-s`` seconds of training (not counted as training time) and
prints one JSON line per check (training seconds, episodes, env steps, epsilon, validation success, return and
collisions); at the end it plays the 1,000 held-out layouts with the last weights and with the best-validating
ones (within ``--max-coll`` collisions per episode), and writes everything to ``--out``.

    python benchmarks/learning_curve.py --preset visits --episodes 5000 --set drqn.learning_rate=0.003 --out c.json
    python benchmarks/learning_curve.py --preset fast --seed 1 --out runs/curve-fast-1.json
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch as th
from script_args import non_negative_int, positive_int, provenance, user_errors_exit_2
from stable_baselines3.common.callbacks import BaseCallback

from gh_harvest.algorithms import build_algorithm, run_wrapping
from gh_harvest.errors import UserError
from gh_harvest.evaluation import evaluate
from gh_harvest.make import make_vec_env
from gh_harvest.overrides import parse_settings
from gh_harvest.run_config import resolve
from gh_harvest.seeds import EVAL_SEED_START, VALIDATION_SEED_START


class Curve(BaseCallback):
    """Validates every ``every_s`` seconds of training; keeps the best snapshot within ``max_collisions``."""

    def __init__(self, every_s: float, n_episodes: int, env_kwargs: dict[str, Any], max_collisions: float):
        super().__init__()
        self.every_s, self.n_episodes, self.env_kwargs = every_s, n_episodes, env_kwargs
        self.max_collisions = max_collisions
        self.points: list[dict[str, Any]] = []
        self.best: tuple[bool, float] | None = None
        self.best_weights: dict[str, Any] | None = None
        self.check_seconds = 0.0
        self.started = time.perf_counter()
        self.next_check = every_s

    def training_seconds(self) -> float:
        """Wall time since training started, less the checks'."""
        return time.perf_counter() - self.started - self.check_seconds

    def _on_training_start(self) -> None:
        self.started = time.perf_counter()

    def _on_step(self) -> bool:
        if self.training_seconds() >= self.next_check:
            self.next_check += self.every_s
            self.check()
        return True

    def check(self) -> None:
        """Play the validation layouts now; print and keep the point."""
        start = time.perf_counter()
        figures = evaluate(self.model, self.n_episodes, seed=VALIDATION_SEED_START, env_kwargs=self.env_kwargs)
        summary = figures.summary()
        self.check_seconds += time.perf_counter() - start
        model = self.model
        point = {"t": round(self.training_seconds(), 1), "ep": model._episode_num, "steps": model.num_timesteps,
                 "eps": round(model.exploration_rate, 3), "succ": summary["success_rate"],
                 "ret": round(summary["mean_return"], 1), "coll": summary["collisions_per_episode"]}  # fmt: skip
        self.points.append(point)
        print(json.dumps(point), flush=True)
        rank = (summary["collisions_per_episode"] <= self.max_collisions, summary["mean_return"])
        if self.best is None or rank > self.best:
            self.best, self.best_weights = rank, copy.deepcopy(model.policy.state_dict())


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Train, validate along the way, evaluate; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="fast")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--episodes", type=positive_int, default=None, help="default: the preset's")
    parser.add_argument("--n-envs", type=positive_int, default=None, help="default: the preset's")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as gh-harvest train --set")
    parser.add_argument("--every-s", type=float, default=20.0, help="seconds of training between checks")
    parser.add_argument("--val-episodes", type=positive_int, default=200, help="validation layouts per check")
    parser.add_argument("--max-coll", type=float, default=0.05, help="collision limit of the best snapshot")
    parser.add_argument("--max-s", type=float, default=1e9, help="stop after this many seconds of training")
    parser.add_argument("--out", required=True, help="the JSON record to write (must not exist)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if out.exists():
        raise UserError(f"{out} exists; choose another --out")
    flags = {"seed": args.seed, "episodes": args.episodes, "n_envs": args.n_envs, "algo": "drqn"}
    # The preset's own stop and snapshot choice are off: this tool validates on its clock and keeps every weight.
    settings = parse_settings(args.set) | {"validate_every": 0, "validation_goal": None}
    config = resolve(args.preset, None, flags, settings)
    th.set_num_threads(1)
    venv = make_vec_env(config["n_envs"], seed=config["seed"], env_kwargs=config["env"], **run_wrapping(config))
    model = build_algorithm(config, venv, config["seed"])
    curve = Curve(args.every_s, args.val_episodes, config["env"], args.max_coll)

    class TimeCap(BaseCallback):
        def _on_step(self) -> bool:
            return curve.training_seconds() < args.max_s

    step_cap = (config["episodes"] + config["n_envs"]) * config["env"]["max_steps"]
    model.learn(step_cap, callback=[curve, TimeCap()], total_episodes=config["episodes"], log_interval=None)
    seconds = curve.training_seconds()
    print(f"trained {model._episode_num} episodes, {model.num_timesteps} steps in {seconds:.1f} s", flush=True)
    record: dict[str, Any] = {**provenance(__file__, argv), "config": config, "train_seconds": seconds}
    record |= {"episodes": model._episode_num, "steps": model.num_timesteps, "curve": curve.points}
    record["held_out_last"] = evaluate(model, 1000, seed=EVAL_SEED_START, env_kwargs=config["env"]).summary()
    if curve.best_weights is not None:
        model.policy.load_state_dict(curve.best_weights)
        record["held_out_best"] = evaluate(model, 1000, seed=EVAL_SEED_START, env_kwargs=config["env"]).summary()
    print(json.dumps({key: record.get(key) for key in ("held_out_last", "held_out_best")}))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
