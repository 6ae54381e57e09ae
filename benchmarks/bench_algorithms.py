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
from collections.abc import Callable, Sequence

import torch as th
import yaml
from sb3_contrib import RecurrentPPO
from script_args import header_line, non_negative_int, positive_int, user_errors_exit_2
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from gh_harvest.drqn import DRQN
from gh_harvest.errors import UserError
from gh_harvest.vec_env import HarvestVecEnv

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


Maker = Callable[[VecEnv, int], BaseAlgorithm]


def steps_per_second(make: Maker, n_envs: int, steps: int, warmup: int, seed: int) -> float:
    """Env steps per second of ``learn`` (collection and gradient steps), after ``warmup`` env steps."""
    model = make(HarvestVecEnv(n_envs, seed=seed), seed)
    model.learn(warmup)
    start_steps, start = model.num_timesteps, time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return (model.num_timesteps - start_steps) / (time.perf_counter() - start)


def parse_variant(items: list[str]) -> dict[str, object]:
    """DRQN keyword arguments from ``--drqn-variant KEY=VALUE`` items (values read as YAML); error on a bad item."""
    variant: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UserError(f"--drqn-variant takes KEY=VALUE, got {item!r}")
        variant[key] = yaml.safe_load(value)
    return variant


def variant_label(variant: dict[str, object]) -> str:
    """The table row name of a DRQN variant."""
    return "DRQN " + ", ".join(f"{key}={value}" for key, value in variant.items())


def variant_maker(variant: dict[str, object]) -> Maker:
    """A DRQN constructor ``(env, seed) -> model`` with the variant's keyword arguments."""
    return lambda env, seed: DRQN("LstmQPolicy", env, seed=seed, **variant)  # type: ignore[arg-type]


def build_variant(variant: dict[str, object], env: VecEnv, seed: int) -> BaseAlgorithm:
    """A DRQN with the variant's keyword arguments on ``env``; a one-line error if DRQN refuses them.

    Built before anything is timed: a bad variant would otherwise fail only when its row is reached, after the
    other algorithms trained.
    """
    try:
        return variant_maker(variant)(env, seed)
    except (TypeError, ValueError) as error:  # an unknown keyword, or one out of DRQN's range
        raise UserError(f"--drqn-variant {variant_label(variant).removeprefix('DRQN ')}: {error}") from None


def largest_learning_starts(makers: dict[str, Maker], n_envs: int, seed: int) -> tuple[int, str]:
    """The largest ``learning_starts`` of the off-policy rows of ``makers`` (RecurrentPPO has none), and its row,
    read from the models they build on ``HarvestVecEnv(n_envs)`` (so a default's change is seen)."""
    starts = {
        name: int(make(HarvestVecEnv(n_envs, seed=seed), seed).learning_starts)  # type: ignore[attr-defined]
        for name, make in makers.items()
        if name != PPO_ROW
    }
    name = max(starts, key=starts.__getitem__)
    return starts[name], name


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Time the algorithms and print the table; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-envs", type=positive_int, default=8, help="envs of each algorithm's HarvestVecEnv")
    parser.add_argument("--steps", type=positive_int, default=10_000, help="timed env steps per algorithm and round")
    parser.add_argument(
        "--warmup",
        type=non_negative_int,
        default=3_000,
        help="untimed env steps first; at least the largest learning_starts of DRQN, DQN and any variant",
    )
    parser.add_argument("--repeats", type=positive_int, default=3, help="rounds; the table shows each one's median")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of every model and env")
    parser.add_argument(
        "--drqn-variant", action="append", default=[], metavar="KEY=VALUE", help="also time DRQN with these kwargs"
    )
    args = parser.parse_args(argv)
    th.set_num_threads(1)  # all three alike; more threads made DQN ~25x slower on this 2-core machine
    variant = parse_variant(args.drqn_variant)
    algorithms = dict(ALGORITHMS)  # a copy: a variant row must not outlive this call of main
    if variant:
        build_variant(variant, HarvestVecEnv(args.n_envs, seed=args.seed), args.seed)
        algorithms[variant_label(variant)] = variant_maker(variant)
    learning_starts, slowest = largest_learning_starts(algorithms, args.n_envs, args.seed)
    if args.warmup < learning_starts:
        # Steps before learning_starts are random actions with no gradient step: timing them is no training rate.
        raise UserError(
            f"--warmup {args.warmup} is below {slowest}'s learning_starts {learning_starts}: its timed steps would "
            f"include untrained random-action steps; pass --warmup {learning_starts} or more"
        )
    print(header_line(__file__, argv, seed=args.seed, warm_up=f"{args.warmup} env steps"), flush=True)

    rates: dict[str, list[float]] = {name: [] for name in algorithms}
    load_before = os.getloadavg()[0]
    ppo_rollout = 128 * args.n_envs
    for _ in range(args.repeats):
        for name, make in algorithms.items():
            steps, warmup = (
                (ROLLOUTS_OF_PPO * ppo_rollout, ppo_rollout) if name == PPO_ROW else (args.steps, args.warmup)
            )
            rates[name].append(steps_per_second(make, args.n_envs, steps, warmup, args.seed))
    load_after = os.getloadavg()[0]

    median = {name: statistics.median(values) for name, values in rates.items()}
    drqn, dqn, ppo = median[DRQN_ROW], median[DQN_ROW], median[PPO_ROW]
    print(
        f"HarvestVecEnv({args.n_envs}), {args.steps} timed env steps (RecurrentPPO: {ROLLOUTS_OF_PPO} rollouts, "
        f"{ROLLOUTS_OF_PPO * ppo_rollout}) x {args.repeats} rounds, torch threads 1"
    )
    print(f"load average (1 min) before {load_before:.2f}, after {load_after:.2f} on {os.cpu_count()} cores")
    width = max(30, *(len(name) for name in algorithms))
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
