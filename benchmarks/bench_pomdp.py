"""Learning at the defaults on a standard POMDP: CartPole-v1 with its velocities hidden, DRQN beside SB3 DQN.

Masked CartPole (the cart's position and the pole's angle only, no velocities) is the classic check that a
recurrent agent uses its memory: a policy of the current observation alone cannot tell which way the pole is
falling. Each algorithm trains for ``--steps`` env steps on ``--n-envs`` envs, at its constructor's defaults,
then plays ``--eval-episodes`` greedy episodes on fresh seeds (return = steps balanced, at most 500; random play
averages about 22). SB3 DQN gets the last 4 observations stacked, as gh-harvest's memoryless baseline does,
once at its defaults and once with rl-baselines3-zoo's tuned CartPole-v1 hyperparameters; sb3-contrib
RecurrentPPO is optional (``--recurrent-ppo``): at its defaults it trains 55-60x slower than DRQN here.

    python benchmarks/bench_pomdp.py                                # 3 seeds, 300,000 steps: ~6 minutes
    python benchmarks/bench_pomdp.py --drqn-variant n_steps=1 --drqn-variant reward_scale=1.0   # a DRQN row more
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch as th
from bench_algorithms import (
    ALGORITHMS,
    DRQN_ROW,
    PPO_ROW,
    Maker,
    build_variant,
    parse_variant,
    variant_label,
    variant_maker,
)
from script_args import header_line, non_negative_int, positive_int, user_errors_exit_2
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack

EVAL_SEED_OFFSET = 10_000  # evaluation envs are seeded far from the training ones
# rl-baselines3-zoo's hyperparams/dqn.yml for CartPole-v1: the tuned peer, beside SB3's defaults.
ZOO_DQN_CARTPOLE = {
    "learning_rate": 2.3e-3, "batch_size": 64, "buffer_size": 100_000, "learning_starts": 1000, "gamma": 0.99,
    "target_update_interval": 10, "train_freq": 256, "gradient_steps": 128, "exploration_fraction": 0.16,
    "exploration_final_eps": 0.04, "policy_kwargs": {"net_arch": [256, 256]},
}  # fmt: skip


def zoo_dqn_cartpole(n_envs: int) -> dict:
    """The zoo's settings on ``n_envs`` envs: they are tuned on one, and SB3 counts ``train_freq`` in vector steps.

    So 128 gradient steps every 256 transitions, as in the zoo, is ``train_freq=256 // n_envs`` here (SB3 already
    divides ``target_update_interval`` by ``n_envs``).
    """
    return ZOO_DQN_CARTPOLE | {"train_freq": max(ZOO_DQN_CARTPOLE["train_freq"] // n_envs, 1)}


class HideVelocities(gym.ObservationWrapper):
    """CartPole's observation without the cart's and the pole's velocities: (position, angle)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        box = env.observation_space
        assert isinstance(box, gym.spaces.Box)
        self.observation_space = gym.spaces.Box(box.low[[0, 2]], box.high[[0, 2]], dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return observation[[0, 2]].astype(np.float32)


def masked_cartpole(n_envs: int, seed: int, frame_stack: int = 1) -> VecEnv:
    """``n_envs`` masked CartPoles, optionally with the last ``frame_stack`` observations stacked."""
    venv = make_vec_env("CartPole-v1", n_envs=n_envs, seed=seed, wrapper_class=HideVelocities)
    return VecFrameStack(venv, frame_stack) if frame_stack > 1 else venv


def run(make: Maker, frame_stack: int, args: argparse.Namespace, seed: int) -> tuple[float, float]:
    """Greedy mean return after training, and the training's env steps per second."""
    model = make(masked_cartpole(args.n_envs, seed, frame_stack), seed)
    started = time.perf_counter()
    model.learn(args.steps)
    rate = model.num_timesteps / (time.perf_counter() - started)
    evaluation = masked_cartpole(1, EVAL_SEED_OFFSET + seed, frame_stack)
    mean_return, _ = evaluate_policy(model, evaluation, n_eval_episodes=args.eval_episodes, deterministic=True)
    return float(mean_return), rate


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Train, evaluate and print the table; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=300_000, help="training env steps per run")
    parser.add_argument("--n-envs", type=positive_int, default=8)
    parser.add_argument("--seeds", type=non_negative_int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--eval-episodes", type=positive_int, default=20)
    parser.add_argument("--recurrent-ppo", action="store_true", help="also train sb3-contrib RecurrentPPO (slow)")
    parser.add_argument("--drqn-variant", action="append", default=[], metavar="KEY=VALUE",
                        help="also train DRQN with these kwargs")  # fmt: skip
    args = parser.parse_args(argv)
    th.set_num_threads(1)

    rows: dict[str, tuple[Maker, int]] = {
        DRQN_ROW: (ALGORITHMS[DRQN_ROW], 1),
        "DQN (MlpPolicy), 4 stacked": (lambda env, seed: DQN("MlpPolicy", env, seed=seed), 4),
        "DQN, zoo's CartPole settings, 4 stacked": (
            lambda env, seed: DQN("MlpPolicy", env, seed=seed, **zoo_dqn_cartpole(env.num_envs)),  # type: ignore[arg-type]
            4,
        ),
    }
    variant = parse_variant(args.drqn_variant)
    if variant:
        # Built now, on the env it will train on: a bad variant fails here, not after the other rows trained.
        build_variant(variant, masked_cartpole(args.n_envs, args.seeds[0]), args.seeds[0])
        rows[variant_label(variant)] = (variant_maker(variant), 1)
    if args.recurrent_ppo:
        rows[PPO_ROW] = (ALGORITHMS[PPO_ROW], 1)

    print(header_line(__file__, argv), flush=True)
    print(f"masked CartPole-v1 (position and angle only), {args.n_envs} envs, {args.steps:,} training steps, "
          f"greedy return over {args.eval_episodes} episodes, seeds {args.seeds}")  # fmt: skip
    width = max(len(name) for name in rows)
    print(f"{'algorithm':<{width}} {'median return':>14} {'per seed':>28} {'env steps/s':>12}")
    for name, (make, frame_stack) in rows.items():
        results = [run(make, frame_stack, args, seed) for seed in args.seeds]
        returns = [mean_return for mean_return, _ in results]
        per_seed = ", ".join(f"{value:.1f}" for value in returns)
        rate = statistics.median(rate for _, rate in results)
        print(f"{name:<{width}} {statistics.median(returns):>14.1f} {per_seed:>28} {rate:>12,.0f}", flush=True)
    print(f"load average (1 min) after {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
