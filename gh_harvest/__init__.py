"""gh-harvest: deep recurrent Q-learning for fruit-harvesting robots in greenhouses.

Importing the package registers the greenhouse environments with gymnasium (as Minigrid does: gymnasium 1.x has
no plugin entry points for environments), and loads neither torch nor Stable-Baselines3. The learners live in
submodules: ``from gh_harvest.drqn import DRQN``, ``from gh_harvest.vec_env import HarvestVecEnv``, and a saved
model's player ``from gh_harvest.agent import Agent`` (the torch-free controller is ``gh_harvest.deploy``).
"""

from gymnasium.envs.registration import register

from gh_harvest.config import ConfigError, HarvestConfig
from gh_harvest.env import VARIANTS, HarvestEnv
from gh_harvest.layout import Layout, LayoutError
from gh_harvest.random_layouts import random_layout

__version__ = "0.1.0"

register(
    id="GreenhouseHarvest-v0",
    entry_point="gh_harvest.env:HarvestEnv",
    vector_entry_point="gh_harvest.vector:HarvestVectorEnv",
)
for _env_id, _kwargs in VARIANTS.items():
    register(
        id=_env_id,
        entry_point="gh_harvest.env:HarvestEnv",
        vector_entry_point="gh_harvest.vector:HarvestVectorEnv",
        kwargs=_kwargs,
    )

__all__ = [
    "ConfigError",
    "HarvestConfig",
    "HarvestEnv",
    "Layout",
    "LayoutError",
    "VARIANTS",
    "random_layout",
]
