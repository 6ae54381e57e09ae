"""Environment throughput: random-action env steps per second, autoresets included.

Runs the batched ``HarvestVecEnv`` at several batch sizes beside the single ``HarvestEnv`` and
gymnasium's ``SyncVectorEnv`` of single envs (the usual way to batch a gymnasium env), all in one
process on one core, and prints each rate and its ratio to the single env.

    python benchmarks/bench_env.py [--seconds 3] [--env-id GreenhouseHarvest-v0]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np
from script_args import header_line, positive_float, user_errors_exit_2

import gh_harvest
from gh_harvest.env_ids import check_env_id, greenhouse_env_ids
from gh_harvest.vec_env import HarvestVecEnv


def steps_per_second(step: Callable[[np.ndarray], object], n_envs: int, n_actions: int, seconds: float) -> float:
    """Call ``step(random actions)`` in bursts of 20 for about ``seconds``; env steps per second."""
    rng = np.random.default_rng(0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(20):
            step(rng.integers(0, n_actions, n_envs))
        steps += 20 * n_envs
    return steps / (time.perf_counter() - start)


def rate_vec(n_envs: int, seconds: float, env_kwargs: dict) -> float:
    """Env steps per second of ``HarvestVecEnv(n_envs)``."""
    env = HarvestVecEnv(n_envs, seed=0, **env_kwargs)
    env.reset()
    return steps_per_second(env.step, n_envs, env.action_space.n, seconds)


def rate_sync_vector(n_envs: int, seconds: float, env_id: str) -> float:
    """Env steps per second of gymnasium's ``make_vec(..., vectorization_mode="sync")``."""
    env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="sync")
    env.reset(seed=0)
    return steps_per_second(env.step, n_envs, env.single_action_space.n, seconds)


def rate_single(seconds: float, env_id: str) -> float:
    """Env steps per second of one ``HarvestEnv``, reset by hand as a user's loop does."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)

    def step(actions: np.ndarray) -> None:
        _, _, terminated, truncated, _ = env.step(int(actions[0]))
        if terminated or truncated:
            env.reset()

    return steps_per_second(step, 1, env.action_space.n, seconds)


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print the table; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=positive_float, default=3.0, help="time per measurement (> 0)")
    parser.add_argument(
        "--env-id", default="GreenhouseHarvest-v0", help=f"a greenhouse env: {', '.join(greenhouse_env_ids())}"
    )
    args = parser.parse_args(argv)
    # Only a greenhouse: HarvestVecEnv plays the greenhouse whatever the id, and the rows are labelled so.
    check_env_id(args.env_id, "--env-id")
    env_kwargs = gym.spec(args.env_id).kwargs
    print(header_line(__file__, argv), flush=True)
    load = os.getloadavg()[0]
    print(f"gh-harvest {gh_harvest.__version__}, {args.env_id}, load average {load:.2f} on {os.cpu_count()} cores")
    single = rate_single(args.seconds, args.env_id)
    rows = [("HarvestEnv (single)", single)]
    rows.append(("SyncVectorEnv(HarvestEnv x 16)", rate_sync_vector(16, args.seconds, args.env_id)))
    for n in (1, 16, 256, 1024, 4096):
        rows.append((f"HarvestVecEnv({n})", rate_vec(n, args.seconds, env_kwargs)))
    print(f"{'env':34s} {'steps/s':>12s} {'x single':>9s}")
    for name, rate in rows:
        print(f"{name:34s} {rate:12,.0f} {rate / single:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
