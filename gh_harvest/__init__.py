"""gh-harvest: deep recurrent Q-learning for fruit-harvesting robots in greenhouses.

Importing the package registers the greenhouse environments with gymnasium (as Minigrid does:
gymnasium 1.x has no plugin entry points for environments). It needs numpy and gymnasium only: the names that need
torch and Stable-Baselines3 (``DRQN``, ``Agent``, ``HarvestVecEnv``) are imported on first use, so that the
controller of ``gh_harvest.deploy`` runs where only the ``deploy`` extra is installed.
"""

from importlib import import_module
from typing import Any

from gymnasium.envs.registration import register

from gh_harvest.config import ConfigError, HarvestConfig
from gh_harvest.env import VARIANTS, HarvestEnv
from gh_harvest.layout import Layout, LayoutError, random_layout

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

# Name -> module of the names imported on first use (PEP 562).
_TRAINING_NAMES = {"Agent": "gh_harvest.agent", "DRQN": "gh_harvest.drqn", "HarvestVecEnv": "gh_harvest.vec_env"}


def __getattr__(name: str) -> Any:
    if name in _TRAINING_NAMES:
        return getattr(import_module(_TRAINING_NAMES[name]), name)
    raise AttributeError(f"module 'gh_harvest' has no attribute {name!r}")


__all__ = [
    "Agent",
    "ConfigError",
    "DRQN",
    "HarvestConfig",
    "HarvestEnv",
    "HarvestVecEnv",
    "Layout",
    "LayoutError",
    "VARIANTS",
    "random_layout",
]
