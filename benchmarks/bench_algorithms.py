"""Training throughput, side by side in one run: DRQN vs SB3 DQN vs sb3-contrib RecurrentPPO, all with defaults.

Each algorithm trains on its own ``HarvestVecEnv(n_envs)`` (Table I greenhouse) for ``--steps`` env steps after a
warm-up past its ``learning_starts`` (RecurrentPPO: one rollout, then two timed rollouts with their updates), so
the figure is the steady training rate, learning included.
The algorithms run interleaved, ``--repeats`` rounds, and the table shows each one's median rate.

    python benchmarks/bench_algorithms.py            # ~1-2 minutes on 2 cores
    python benchmarks/bench_algorithms.py --steps 20000 --repeats 3
    python benchmarks/bench_algorithms.py --drqn-variant train_freq=80   # adds a DRQN row with that setting

The goal lines judge DRQN on its defaults; a ``--drqn-variant`` row is there for scale only.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable

import torch as th
import yaml
from sb3_contrib import RecurrentPPO
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from gh_harvest import DRQN, HarvestVecEnv

# The three rows the goal lines judge; ``--drqn-variant`` rows are added beside them, for scale only.
DRQN_ROW, DQN_ROW, PPO_ROW = "DRQN (LstmQPolicy)", "DQN (MlpPolicy)", "RecurrentPPO (MlpLstmPolicy)"
ALGORITHMS = {
    DRQN_ROW: lambda env, seed: DRQN("LstmQPolicy", env, seed=seed),
    DQN_ROW: lambda env, seed: DQN("MlpPolicy", env, seed=seed),
    PPO_ROW: lambda env, seed: RecurrentPPO("MlpLstmPolicy", env, seed=seed),
}
# RecurrentPPO is ~100x slower: it is timed over whole rollouts (its default n_steps=128 per env), so that each
# timed stretch holds complete collect-and-update cycles, and fewer of them.
ROLLOUTS_OF_PPO = 2


def steps_per_second(name: str, n_envs: int, steps: int, warmup: int, seed: int) -> float:
    """Env steps per second of ``learn`` (collection and gradient steps), after ``warmup`` env steps."""
    model = ALGORITHMS[name](HarvestVecEnv(n_envs, seed=seed), seed)
    model.learn(warmup)
    start_steps, start = model.num_timesteps, time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return (model.num_timesteps - start_steps) / (time.perf_counter() - start)


def parse_variant(items: list[str]) -> dict[str, object]:
    """DRQN keyword arguments from ``--drqn-variant KEY=VALUE`` items (values read as YAML); exits on a bad item."""
    variant: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            sys.exit(f"error: --drqn-variant takes KEY=VALUE, got {item!r}")
        variant[key] = yaml.safe_load(value)
    return variant


def variant_label(variant: dict[str, object]) -> str:
    """The table row name of a DRQN variant."""
    return "DRQN " + ", ".join(f"{key}={value}" for key, value in variant.items())


def variant_maker(variant: dict[str, object]) -> Callable[[VecEnv, int], BaseAlgorithm]:
    """A DRQN constructor ``(env, seed) -> model`` with the variant's keyword arguments."""
    return lambda env, seed: DRQN("LstmQPolicy", env, seed=seed, **variant)  # type: ignore[arg-type]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=10_000, help="timed env steps per algorithm and round")
    parser.add_argument("--warmup", type=int, default=3_000, help="untimed env steps first (past learning_starts)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--drqn-variant", action="append", default=[], metavar="KEY=VALUE", help="also time DRQN with these kwargs"
    )
    args = parser.parse_args()
    variant = parse_variant(args.drqn_variant)
    if variant:
        label = variant_label(variant)
        ALGORITHMS[label] = variant_maker(variant)
    th.set_num_threads(1)  # all three alike; more threads made DQN ~25x slower on this 2-core machine

    rates: dict[str, list[float]] = {name: [] for name in ALGORITHMS}
    load_before = os.getloadavg()[0]
    ppo_rollout = 128 * args.n_envs
    for _ in range(args.repeats):
        for name in ALGORITHMS:
            steps, warmup = (
                (ROLLOUTS_OF_PPO * ppo_rollout, ppo_rollout) if name == PPO_ROW else (args.steps, args.warmup)
            )
            rates[name].append(steps_per_second(name, args.n_envs, steps, warmup, args.seed))
    load_after = os.getloadavg()[0]

    median = {name: statistics.median(values) for name, values in rates.items()}
    drqn, dqn, ppo = median[DRQN_ROW], median[DQN_ROW], median[PPO_ROW]
    print(
        f"HarvestVecEnv({args.n_envs}), {args.steps} timed env steps (RecurrentPPO: {ROLLOUTS_OF_PPO} rollouts, "
        f"{ROLLOUTS_OF_PPO * ppo_rollout}) x {args.repeats} rounds, torch threads 1"
    )
    print(f"load average (1 min) before {load_before:.2f}, after {load_after:.2f} on {os.cpu_count()} cores")
    width = max(30, *(len(name) for name in ALGORITHMS))
    print(
        f"{'algorithm':<{width}} {'env steps/s (median)':>22} {'all rounds':>28} {'DRQN / this':>12} {'this / DQN':>11}"
    )
    for name, value in median.items():
        rounds = ", ".join(f"{v:,.0f}" for v in rates[name])
        print(f"{name:<{width}} {value:>22,.0f} {rounds:>28} {drqn / value:>12.2f} {value / dqn:>11.2f}")
    print(
        f"goal: DRQN >= DQN ({'met' if drqn >= dqn else 'NOT met'}), "
        f"DRQN >= 10x RecurrentPPO ({'met' if drqn >= 10 * ppo else 'NOT met'})"
    )


if __name__ == "__main__":
    main()
