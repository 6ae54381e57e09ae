"""Does a DRQN's LSTM state know where the base is? A linear probe of the robot's displacement from it.

Plays greedy episodes on validation layouts (``reset(seed=VALIDATION_SEED_START + k)``), records the LSTM
state (h and c) before every action with the robot's (row, column) offset from the base, fits a least-squares
linear map on the steps of half of the episodes and reports R^2 on the steps of the other half (split by episode:
the steps of one episode are too alike to fit on some and test on others). The way home needs this displacement:
a state that explains little of it cannot steer the robot back.

    python benchmarks/probe_odometry.py models/drqn-paper-network.zip
    python benchmarks/probe_odometry.py runs/x.zip --episodes 300
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
import torch as th
from script_args import at_least, provenance, user_errors_exit_2

from gh_harvest import HarvestConfig
from gh_harvest.algorithms import detect_algorithm, load_model
from gh_harvest.env_ids import model_env
from gh_harvest.episode import GreedyEpisode
from gh_harvest.errors import UserError
from gh_harvest.evaluation import evaluation_layouts
from gh_harvest.model_wrapping import observation_wrapping
from gh_harvest.seeds import VALIDATION_SEED_START


def probe(model_path: str, episodes: int, env_id: str | None = None) -> dict[str, float]:
    """R^2 and median error (cells) of the row and column offsets from the base, linear in the LSTM state."""
    algo = detect_algorithm(model_path)
    if algo != "drqn":  # a DQN has no state to probe, and the probe is made for (and checked on) DRQN's
        raise UserError(f"the probe reads a recurrent (DRQN) model's LSTM state; {model_path} is a {algo} model")
    model = load_model(model_path)
    _, env_kwargs = model_env(model_path, env_id)
    wrapped = observation_wrapping(model, HarvestConfig.from_kwargs(**env_kwargs))["previous_action_reward"]
    states, offsets, episode_of_step = [], [], []
    for k, layout in enumerate(evaluation_layouts(episodes, VALIDATION_SEED_START, **env_kwargs)):
        episode = GreedyEpisode(
            model, layout, env_kwargs, previous_action_reward=wrapped, seed=VALIDATION_SEED_START + k
        )
        for _, state in episode:
            world = episode.harvest.world
            row, col = world.to_row_col(world.position[0])
            states.append(np.concatenate([state[0].ravel(), state[1].ravel()]))
            offsets.append((row - layout.base[0], col - layout.base[1]))
            episode_of_step.append(k)
    x = np.c_[np.array(states), np.ones(len(states))]
    y = np.array(offsets, dtype=np.float64)
    fitted_episodes = np.random.default_rng(0).permutation(episodes)[: episodes // 2]
    in_fit = np.isin(np.array(episode_of_step), fitted_episodes)
    fit, test = np.flatnonzero(in_fit), np.flatnonzero(~in_fit)
    weights, *_ = np.linalg.lstsq(x[fit], y[fit], rcond=None)
    error = x[test] @ weights - y[test]
    r2 = 1.0 - (error**2).mean(axis=0) / y[test].var(axis=0)
    # R^2 weighs squared errors, so a few test episodes whose state lies far outside the fitted ones can dominate
    # it; the median error (in cells) is the robust companion.
    median = np.median(np.abs(error), axis=0)
    return {"steps": len(x), "r2_row": float(r2[0]), "r2_col": float(r2[1]),
            "median_error_row": float(median[0]), "median_error_col": float(median[1])}  # fmt: skip


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Print the probe's figures with the command and commit that made them; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a DRQN model.zip")
    parser.add_argument(
        "--episodes", type=at_least(2), default=300, help="episodes played (>= 2: half to fit on, half to test on)"
    )
    parser.add_argument("--env-id", help="the env to play (default: the model's run config, else GreenhouseHarvest-v0)")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    made = provenance(__file__, argv)  # the commit and load as the run starts, not after it
    result = probe(args.model, args.episodes, args.env_id)
    print({**made, "seed_start": VALIDATION_SEED_START, **result})
    return 0


if __name__ == "__main__":
    sys.exit(main())
