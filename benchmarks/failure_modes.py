"""How a model's failed held-out episodes end: the load carried, and whether the robot was stuck in a loop.

Plays the greedy agent on the held-out layouts (``reset(seed=EVAL_SEED_START + k)``, as ``evaluate`` does)
and, for each failed episode, records the load at the end and the distinct cells the robot stood on in its
last ``--tail`` steps. A robot that searches or heads home keeps reaching new cells; one that covers only a
handful of cells in 50 steps is cycling, and a greedy policy stays in such a cycle until the step limit.

    python benchmarks/failure_modes.py models/drqn-odometry.zip
    python benchmarks/failure_modes.py runs/x/model.zip --episodes 300
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from script_args import positive_int, provenance, user_errors_exit_2

from gh_harvest import HarvestConfig
from gh_harvest.algorithms import load_model
from gh_harvest.env_ids import model_env
from gh_harvest.episode import GreedyEpisode
from gh_harvest.evaluation import episode_layouts
from gh_harvest.model_wrapping import observation_wrapping
from gh_harvest.seeds import EVAL_SEED_START

# At most this many distinct cells in the tail: a cycle (a search or a way home moves on to new cells).
LOOP_CELLS = 10


def failure_modes(model_path: str, episodes: int, tail: int = 50, env_id: str | None = None) -> dict[str, Any]:
    """``count_failures`` of a saved model, on the env of its run config (or ``env_id``)."""
    _, env_kwargs = model_env(model_path, env_id)
    return count_failures(load_model(model_path), env_kwargs, episodes, tail)


def count_failures(agent: Any, env_kwargs: dict[str, Any], episodes: int, tail: int = 50) -> dict[str, Any]:
    """Counts of ``agent``'s failed held-out episodes by final load, and how many of them end cycling over few cells."""
    wrapping = observation_wrapping(agent, HarvestConfig.from_kwargs(**env_kwargs))
    loads: Counter[int] = Counter()
    tail_cells, covered = [], []
    for k, layout in enumerate(episode_layouts(episodes, EVAL_SEED_START, **env_kwargs)):
        episode = GreedyEpisode(agent, layout, env_kwargs, seed=EVAL_SEED_START + k, **wrapping)
        positions = [int(episode.harvest.world.position[0]) for _ in episode]
        if episode.info.get("is_success"):
            continue
        loads[int(episode.harvest.world.load[0])] += 1
        tail_cells.append(len(set(positions[-tail:])))
        covered.append(len(set(positions)))
    failures = len(tail_cells)
    return {
        "episodes": episodes,
        "failures": failures,
        "failures_by_final_load": {str(load): count for load, count in sorted(loads.items())},
        f"distinct_cells_in_last_{tail}_steps_mean": float(np.mean(tail_cells)) if failures else None,
        f"cycling (<= {LOOP_CELLS} cells in the last {tail} steps)": int(np.sum(np.array(tail_cells) <= LOOP_CELLS)),
        "distinct_cells_per_failed_episode_mean": float(np.mean(covered)) if failures else None,
    }


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Print the counts as JSON with the command and commit that made them; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a model.zip (any of the three algorithms)")
    parser.add_argument("--episodes", type=positive_int, default=1000)
    parser.add_argument(
        "--tail", type=positive_int, default=50, help="last steps of a failed episode to count cells in"
    )
    parser.add_argument("--env-id", help="the env to play (default: the model's run config, else GreenhouseHarvest-v0)")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    made = provenance(__file__, argv)  # the commit and load as the run starts, not after it
    result = failure_modes(args.model, args.episodes, args.tail, args.env_id)
    print(json.dumps({**made, "seed_start": EVAL_SEED_START, **result}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
