"""Draw ``docs/variant-*.png``: each registered variant a few frontier-planner steps into an episode.

python docs/make_variant_pictures.py
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

from gh_harvest import VARIANTS
from gh_harvest.planners import FrontierPlanner

# Steps into the episode at which each picture is taken (so the robot is under way).
STEPS = {"Static": 6, "Ripening": 12, "MultiFruit": 37, "Rows": 20}


def main() -> None:
    out = Path(__file__).parent
    for env_id in VARIANTS:
        name = env_id.split("-")[1]
        env = gym.make(env_id, render_mode="rgb_array").unwrapped
        obs, _ = env.reset(seed=0)
        planner, state, start = FrontierPlanner(env.config), None, np.ones(1, dtype=bool)
        for _ in range(STEPS[name]):
            action, state = planner.predict(obs[None], state, start)
            start[:] = False
            obs, *_ = env.step(int(action[0]))
        path = out / f"variant-{name.lower()}.png"
        Image.fromarray(env.render()).save(path)
        print(f"{path}: {env_id}, step {STEPS[name]}")


if __name__ == "__main__":
    main()
