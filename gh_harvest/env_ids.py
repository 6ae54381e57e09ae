"""The registered greenhouse env ids: which exist, the ``HarvestConfig`` settings each was registered with, and the
env a run config or a saved model plays."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from gh_harvest.config import HarvestConfig
from gh_harvest.errors import UserError
from gh_harvest.saved_data import saved_model_data
from gh_harvest.yaml_files import kind_of, read_yaml

DEFAULT_ENV_ID = "GreenhouseHarvest-v0"


def registered_kwargs(env_id: str) -> dict[str, Any]:
    """The ``HarvestConfig`` keyword arguments an env id was registered with."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        ids = sorted(name for name in gym.registry if name.startswith("GreenhouseHarvest"))
        raise UserError(f"unknown env id {env_id!r}; registered greenhouse ids: {', '.join(ids)}") from None
    entry = spec.entry_point if isinstance(spec.entry_point, str) else ""
    if not entry.startswith("gh_harvest."):
        raise UserError(f"env id {env_id!r} is not a greenhouse environment of gh_harvest (entry point {entry!r})")
    return dict(spec.kwargs)


def greenhouse_env_ids() -> list[str]:
    """The registered greenhouse env ids, sorted: the ones ``registered_kwargs`` accepts (gh_harvest's own, and any
    variant registered on its entry point)."""
    return sorted(name for name, spec in gym.registry.items() if str(spec.entry_point).startswith("gh_harvest."))


def check_env_id(env_id: Any, source: str, hint: str = "") -> None:
    """Error (one line, naming the valid ids) unless ``env_id`` is a registered greenhouse env id.

    A run config's ``env_id`` is never played otherwise (its ``env`` section is), so a bad one would only be
    copied into the evaluation record.
    """
    valid = greenhouse_env_ids()
    if not isinstance(env_id, str) or env_id not in valid:
        raise UserError(
            f"{source} {env_id!r} is not a registered greenhouse env; valid env ids: {', '.join(valid)}{hint}"
        )


def env_kwargs(config: dict[str, Any]) -> dict[str, Any]:
    """A run config's ``HarvestConfig`` keyword arguments: its env id's registered ones under its ``env`` section."""
    return {**registered_kwargs(config["env_id"]), **(config.get("env") or {})}


def model_env(model_path: str | Path | None, env_id: str | None = None) -> tuple[str, dict[str, Any]]:
    """The env id and ``HarvestConfig`` settings to play a model in: ``env_id``'s registered ones when given,
    else those of the run directory's ``config.yaml`` beside the model, else those the zip recorded it trained on
    (``zip_env``), else the default env's."""
    saved = Path(model_path).parent / "config.yaml" if model_path is not None else None
    if env_id is None and saved is not None and saved.is_file():
        config = read_yaml(saved)
        if not isinstance(config.get("env") or {}, dict):
            raise UserError(f"{saved}: env must be a mapping of HarvestConfig settings, not {kind_of(config['env'])}")
        saved_id = config.get("env_id", DEFAULT_ENV_ID)
        check_env_id(saved_id, f"{saved}: env_id", "; fix it there or pass --env-id")
        return saved_id, dict(config.get("env") or {})
    recorded = zip_env(model_path) if env_id is None and model_path is not None else None
    if recorded is not None:
        return recorded
    env_id = DEFAULT_ENV_ID if env_id is None else env_id  # '' names no env: not the default one
    check_env_id(env_id, "--env-id")
    return env_id, registered_kwargs(env_id)


def zip_env(model_path: str | Path) -> tuple[str, dict[str, Any]] | None:
    """The greenhouse a model zip recorded it trained on (its ``inputs``, ``gh_harvest.model_inputs``): the
    registered id whose settings it matches (else the default id) and those settings; None for a zip that recorded
    none, or a file that is no readable zip (loading it says what is wrong)."""
    data = saved_model_data(model_path) or {}
    inputs = data.get("inputs")
    env = inputs.get("env") if isinstance(inputs, dict) else None
    try:
        trained = HarvestConfig.from_kwargs(**env).to_dict() if isinstance(env, dict) else None
    except (TypeError, ValueError):  # ConfigError is a ValueError
        return None
    if trained is None:
        return None
    for env_id in greenhouse_env_ids():
        if HarvestConfig.from_kwargs(**registered_kwargs(env_id)).to_dict() == trained:
            return env_id, env
    return DEFAULT_ENV_ID, env
