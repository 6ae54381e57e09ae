"""The base training config a study starts from (the paper preset by default), and building its model."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from gh_harvest.config import ConfigError, HarvestConfig
from gh_harvest.errors import UserError
from gh_harvest.make import DEFAULT_ENV_ID, make_vec_env, registered_kwargs

PAPER_PRESET = "paper.yaml"
REQUIRED_KEYS = ("env", "episodes", "seed", "n_envs", "algo")


def load_base_config(path: str | Path | None) -> dict[str, Any]:
    """Read a training config (``gh-harvest train --config`` format); ``None`` reads the paper preset."""
    if path is None:
        source = f"gh_harvest/presets/{PAPER_PRESET}"
        try:
            text = resources.files("gh_harvest").joinpath("presets", PAPER_PRESET).read_text()
        except FileNotFoundError:
            raise UserError(f"the paper preset {source} is missing; pass a base config with --config") from None
    else:
        source = str(path)
        try:
            text = Path(path).read_text()
        except OSError as error:
            raise UserError(f"cannot read --config {path}: {error.strerror}") from None
    try:
        config = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise UserError(f"{source} is not valid YAML: {str(error).splitlines()[0]}") from None
    if not isinstance(config, dict):
        raise UserError(f"{source} must be a mapping with keys {', '.join(REQUIRED_KEYS)}")
    missing = [key for key in REQUIRED_KEYS if key not in config]
    if missing:
        raise UserError(f"{source} lacks {', '.join(missing)}; a training config has {', '.join(REQUIRED_KEYS)}")
    if config["algo"] != "drqn":
        raise UserError(f"gh-harvest tune studies DRQN; {source} trains algo {config['algo']!r}: set algo: drqn")
    config.setdefault("drqn", {})
    try:
        # Every greenhouse setting spelled out, so the space's targets and the trials' records are complete.
        config["env"] = HarvestConfig.from_kwargs(**env_kwargs(config)).to_dict()
    except ConfigError as error:
        raise UserError(f"{source}: env: {error}") from None
    return config


def env_kwargs(config: dict[str, Any]) -> dict[str, Any]:
    """The greenhouse settings of a config: its ``env_id``'s registered ones under its ``env`` overrides."""
    return registered_kwargs(config.get("env_id", DEFAULT_ENV_ID)) | dict(config["env"] or {})


def build_model(config: dict[str, Any], seed: int) -> Any:
    """A fresh DRQN of ``config`` on ``HarvestVecEnv(config['n_envs'], seed=seed)``."""
    from gh_harvest.drqn import DRQN

    kwargs = dict(config.get("drqn") or {})
    policy = kwargs.pop("policy", "LstmQPolicy")
    env = make_vec_env(config["n_envs"], seed=seed, env_kwargs=env_kwargs(config))
    try:
        return DRQN(policy, env, seed=seed, verbose=0, **kwargs)
    except (TypeError, ValueError) as error:
        raise UserError(f"drqn settings: {error}") from None
