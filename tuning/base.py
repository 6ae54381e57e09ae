"""The base training config a study starts from (the default recipe under ``--config``), and a trial's model."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gh_harvest.algorithms import build_algorithm, check_greenhouses_memory, run_wrapping
from gh_harvest.config import REWARD_FIELDS, HarvestConfig
from gh_harvest.errors import UserError
from gh_harvest.make import make_vec_env
from gh_harvest.overrides import parse_settings
from gh_harvest.run_config import load_preset, resolve


def load_base_config(path: str | Path | None, settings: Sequence[str] = ()) -> dict[str, Any]:
    """The default recipe with ``path`` (``gh-harvest train --config`` format) and ``settings`` (``--set KEY=VALUE``)
    on top, resolved as ``train`` does.

    ``env`` is spelled out in full (every ``HarvestConfig`` field), and so is ``training_rewards`` (every reward
    the learner is paid, the task's where the config pays none apart), so the search space's targets exist and
    each trial's recorded config is complete.
    """
    config = resolve(None, path, settings=parse_settings(settings))
    if config["algo"] != "drqn":
        raise UserError(f"gh-harvest tune studies DRQN; the base config trains algo {config['algo']!r}: set algo: drqn")
    if config["curriculum"]:  # a trial trains one model on one greenhouse
        raise UserError("gh-harvest tune does not train a curriculum; set curriculum: [] in the base config")
    config["env"] = HarvestConfig.from_kwargs(**config["env"]).to_dict()
    config["training_rewards"] |= {name: float(config["training_rewards"].get(name, config["env"][name]))
                                   for name in REWARD_FIELDS}  # fmt: skip
    config.setdefault("drqn", {})
    check_greenhouses_memory(config)  # before the study starts: every trial builds them
    return config


def table_i_config(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` with the paper's Table I for what a study searches: the learner paid the task's rewards (no
    shaping bonus), and the paper preset's epsilon schedule."""
    paper = load_preset("paper")["drqn"]
    schedule = {key: value for key, value in paper.items() if key.startswith("exploration_")}
    drqn = {key: value for key, value in config["drqn"].items() if not key.startswith("exploration_")}
    rewards = {name: float(config["env"][name]) for name in REWARD_FIELDS}
    return config | {"training_rewards": rewards, "drqn": drqn | schedule}


def build_model(config: dict[str, Any], seed: int) -> Any:
    """A fresh DRQN of ``config`` on ``HarvestVecEnv(config['n_envs'], seed=seed)``, built as ``train`` does."""
    env = make_vec_env(config["n_envs"], seed=seed, env_kwargs=config["env"], **run_wrapping(config))
    return build_algorithm(config, env, seed)
