"""A training run's settings: the preset, a user's YAML file and command-line flags, resolved and validated.

The format (see ``presets/paper.yaml``): top-level run settings (``env_id``, ``episodes``, ``seed``,
``n_envs``, ``algo``, ...), ``env`` (``HarvestConfig`` fields) and one section per algorithm holding its
constructor's keyword arguments. Later sources override earlier ones key by key; a resolved config
written to a run directory is complete, so ``--config RUN/config.yaml`` repeats the run.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gh_harvest.algorithm_arguments import check_argument_types, constructor_arguments
from gh_harvest.config import REWARD_FIELDS, SHAPING_REWARDS, ConfigError, HarvestConfig
from gh_harvest.devices import check_device
from gh_harvest.env_ids import env_kwargs
from gh_harvest.errors import UserError
from gh_harvest.layout import NAMED_LAYOUTS, Layout
from gh_harvest.overrides import merge
from gh_harvest.plain_types import is_finite_number
from gh_harvest.schedules import learning_rate
from gh_harvest.seeds import MAX_SEED
from gh_harvest.validation_goal import GOAL_FIGURES
from gh_harvest.yaml_files import check_names, kind_of, read_yaml

PRESETS_DIR = Path(__file__).parent / "presets"
DEFAULT_PRESET = "fast"  # what gh-harvest train trains without --preset
# What DRQN trains without --preset on a variant: the default recipe with the goal and settings it needs there.
VARIANT_PRESETS = {
    "GreenhouseHarvest-Static-v0": "frontier-goal",
    "GreenhouseHarvest-Ripening-v0": "ripening",
    "GreenhouseHarvest-MultiFruit-v0": "multifruit",
    "GreenhouseHarvest-Rows-v0": "rows",
}
ALGORITHMS = ("drqn", "recurrent-ppo", "dqn")
RUN_KEYS = {
    "env_id": str,
    "episodes": int,
    "seed": int,
    "n_envs": int,
    "algo": str,
    "device": str,
    "eval_episodes": int,
    "checkpoint_every": int,
    "frame_stack": int,
    "previous_action_reward": bool,
    "visit_targets": bool,
    "validate_every": int,
    "validate_from": int,
    "validation_episodes": int,
}
# Missing from older run directories; the values mean off.
OPTIONAL_RUN_KEYS: dict[str, Any] = {
    "validation_max_collisions": None,
    "home_targets": False,
    "validation_goal": None,
    "training_rewards": {},
    "curriculum": [],
}
# What a curriculum stage's env may not change: the view, the actions, a fixed map (its size with it).
STAGE_FIXED_ENV = ("view_radius", "pick_action", "layout")
# What --resume may change of a stopped run; the rest would train another network or greenhouse.
RESUMABLE_KEYS = ("episodes", "device", "eval_episodes", "checkpoint_every")
_DEFAULT_POLICIES = {"drqn": "LstmQPolicy", "recurrent-ppo": "MlpLstmPolicy", "dqn": "MlpPolicy"}


def default_preset(algo: str | None, env_id: str | None = None) -> str:
    """The preset a run of ``algo`` on ``env_id`` starts from without ``--preset``: the baselines' settings are the
    paper's; DRQN's the default recipe, or the variant's (``VARIANT_PRESETS``)."""
    if algo not in (None, "drqn"):
        return "paper"
    return VARIANT_PRESETS.get(env_id or "", DEFAULT_PRESET)


def presets() -> list[str]:
    """Names of the shipped presets."""
    return sorted(path.stem for path in PRESETS_DIR.glob("*.yaml"))


def load_preset(name: str) -> dict[str, Any]:
    """A shipped preset by name (``paper``, ``odometry``, ``visits``); ``extends: NAME`` in one puts it on top of
    another."""
    # A shipped name only: not ../x or another path.
    if name not in presets():
        raise UserError(f"unknown preset {name!r}; available presets: {', '.join(presets())}")
    data = read_yaml(PRESETS_DIR / f"{name}.yaml")
    base = data.pop("extends", None)
    return merge(load_preset(base), data) if base else data


def with_defaults(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` with each optional run setting it lacks at its default: what an older run directory meant."""
    return {**OPTIONAL_RUN_KEYS, **config}


def changed_settings(trained: dict[str, Any], config: dict[str, Any]) -> list[str]:
    """The settings (dotted keys, with both values) in which ``config`` differs from the ``trained`` one, but those a
    resume may change (``RESUMABLE_KEYS``)."""
    before, after = _flat(with_defaults(trained)), _flat(with_defaults(config))
    missing = "(none)"
    return [
        f"{key} (trained {before.get(key, missing)!r}, now {after.get(key, missing)!r})"
        for key in sorted(set(before) | set(after))
        if key not in RESUMABLE_KEYS and before.get(key, missing) != after.get(key, missing)
    ]


def _flat(config: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"env": {"capacity": 2}}`` as ``{"env.capacity": 2}``; an empty section stays one value."""
    flat: dict[str, Any] = {}
    for key, value in config.items():
        if isinstance(value, dict) and value:
            flat |= _flat(value, f"{prefix}{key}.")
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def resolve(
    preset: str | None = None,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The preset, then the config file, then ``settings`` (``--set``), then the non-None ``overrides`` (flags),
    validated. Without a preset, the algorithm they name (drqn if none) picks it (``default_preset``)."""
    given = read_yaml(config_file) if config_file is not None else {}
    if settings:
        check_names(settings, "--set")
    if preset is None:
        layers = (overrides or {}, settings or {}, given)
        algo, env_id = (next((layer[key] for layer in layers if layer.get(key) is not None), None)
                        for key in ("algo", "env_id"))  # fmt: skip
        preset = default_preset(algo, env_id)
    config = merge(load_preset(preset), given)
    if settings:
        config = merge(config, settings)
    config = with_defaults(merge(config, {key: value for key, value in (overrides or {}).items() if value is not None}))
    validate(config)
    # Every field, the given ones as written (a layout's name stays; a map file becomes its map).
    given = env_kwargs(config)
    harvest = HarvestConfig.from_kwargs(**given)
    layout = given.get("layout")
    if layout is not None and layout not in NAMED_LAYOUTS and layout != harvest.layout:
        # A map file's path, relative to where the run started, or a file that may change: the map itself is
        # recorded, so that the run repeats, and its model is evaluated, from anywhere on the same greenhouse.
        given["layout"] = Layout.from_string(harvest.layout).to_string()
    config["env"] = {**harvest.to_dict(), **given}
    return config


def validate(config: dict[str, Any]) -> None:
    """Raise ``UserError`` naming the valid choices for any unknown key or bad value."""
    config = with_defaults(config)  # as for an older run directory
    check_names(config, "the config")
    # Before any section is read with .get.
    sections = {"env": "HarvestConfig settings", **{algo: "constructor arguments" for algo in ALGORITHMS}}
    for section, holds in sections.items():
        value = config.get(section, {})
        if not isinstance(value, dict):
            raise UserError(f"{section} must be a mapping of {holds}, not {kind_of(value)}")
    valid = sorted([*RUN_KEYS, *OPTIONAL_RUN_KEYS, "env", *ALGORITHMS])
    unknown = sorted(set(config) - set(valid))
    if unknown:
        raise UserError(f"unknown setting(s) {', '.join(unknown)}; valid top-level settings: {', '.join(valid)}")
    for key, kind in RUN_KEYS.items():
        if key not in config:
            raise UserError(f"the setting {key!r} is missing; add it to the config file")
        value = config[key]
        if kind is bool and not isinstance(value, bool):
            raise UserError(f"{key} must be true or false, got {value!r}")
        if kind is not bool and (isinstance(value, bool) or not isinstance(value, kind)):
            raise UserError(f"{key} must be {'an integer' if kind is int else 'a string'}, got {value!r}")
    for key in ("episodes", "n_envs", "eval_episodes", "checkpoint_every", "frame_stack", "validation_episodes"):
        if config[key] < 1:
            raise UserError(f"{key} must be a positive integer, got {config[key]}")
    for key in ("validate_every", "validate_from"):
        if config[key] < 0:
            raise UserError(f"{key} must be 0 or more episodes, got {config[key]}")
    if config["seed"] < 0:
        raise UserError(f"seed must be 0 or more (numpy and gymnasium take no negative seeds), got {config['seed']}")
    if config["seed"] > MAX_SEED:
        raise UserError(f"seed must be between 0 and {MAX_SEED}, got {config['seed']}")
    check_device(config["device"])
    limit = config["validation_max_collisions"]
    if limit is not None and not (is_finite_number(limit) and limit >= 0):  # JSON (validation.json) has no NaN or inf
        raise UserError(f"validation_max_collisions must be a finite number >= 0 or null (no limit), got {limit!r}")
    check_validation_goal(config)
    check_training_rewards(config["training_rewards"])
    if config["algo"] not in ALGORITHMS:
        raise UserError(f"unknown algorithm {config['algo']!r}; choose one of {', '.join(ALGORITHMS)}")
    if config["previous_action_reward"] and config["algo"] == "dqn":
        raise UserError("previous_action_reward is for the recurrent algorithms (drqn, recurrent-ppo), not dqn")
    if config["visit_targets"] and config["algo"] != "drqn":
        raise UserError("visit_targets feeds drqn's auxiliary_loss; set it for algo drqn only")
    home_targets = config["home_targets"]
    if not isinstance(home_targets, bool):
        raise UserError(f"home_targets must be true or false, got {home_targets!r}")
    if home_targets and not config["visit_targets"]:
        raise UserError("home_targets adds to the visit targets; set visit_targets: true too")
    auxiliary_loss = (config.get("drqn") or {}).get("auxiliary_loss", 0)
    if config["algo"] == "drqn" and auxiliary_loss and not config["visit_targets"]:
        raise UserError("drqn's auxiliary_loss needs visit_targets: true (VecVisitTargets then gives its targets)")
    try:
        HarvestConfig.from_kwargs(**env_kwargs(config))
    except ConfigError as error:
        raise UserError(f"env: {error}") from None
    for algo in ALGORITHMS:
        check_algorithm_section(algo, config.get(algo, {}))
    check_curriculum(config)


def check_algorithm_section(algo: str, section: dict[str, Any]) -> None:
    """An algorithm's section: its constructor's arguments, of the types they take."""
    if "learning_rate" in section:
        learning_rate(section["learning_rate"])
    valid_args = constructor_arguments(algo)
    unknown = sorted(set(section) - set(valid_args))
    if unknown:
        raise UserError(
            f"unknown {algo} setting(s) {', '.join(unknown)}; valid {algo} settings: {', '.join(valid_args)}"
        )
    check_argument_types(algo, section)
    policy = section.get("policy", _DEFAULT_POLICIES[algo])
    if not (isinstance(policy, type) or (isinstance(policy, str) and policy.strip())):
        raise UserError(f"{algo}.policy must be a policy's name (e.g. {_DEFAULT_POLICIES[algo]}), got {policy!r}")


def check_validation_goal(config: dict[str, Any]) -> None:
    """``validation_goal``: null, or a mapping of validation figures to finite bounds, with validation on."""
    goal = config["validation_goal"]
    if goal is None:
        return
    figures = GOAL_FIGURES
    if not isinstance(goal, dict) or not goal:
        raise UserError(f"validation_goal must be a mapping of figures to bounds ({', '.join(figures)}) or null")
    _check_numbers("validation_goal", goal, figures, "figure")
    if not config["validate_every"]:
        raise UserError("validation_goal is checked at each validation: set validate_every to a number of episodes")


def check_curriculum(config: dict[str, Any]) -> None:
    """``curriculum``: a list of stages, each a positive number of episodes on valid greenhouse settings, and
    settings of the run's algorithm over its own, all of a network the run's can take the weights of."""
    stages, algo = config["curriculum"], config["algo"]
    if not isinstance(stages, list):
        raise UserError(f"curriculum must be a list of stages ({{episodes: N, env: {{...}}}}), got {stages!r}")
    for k, stage in enumerate(stages):
        where = f"curriculum stage {k + 1}"
        if not isinstance(stage, dict) or "episodes" not in stage or set(stage) - {"episodes", "env", algo}:
            raise UserError(f"{where} must be a mapping of episodes, env and {algo} settings, got {stage!r}")
        episodes = stage["episodes"]
        if not (is_finite_number(episodes) and isinstance(episodes, int)) or episodes < 1:
            raise UserError(f"{where}: episodes must be a whole number >= 1, got {episodes!r}")
        for key in ("env", algo):
            if not isinstance(stage.get(key, {}), dict):
                raise UserError(f"{where}: {key} must be a mapping of settings, got {stage[key]!r}")
        # The run takes over the stage's weights: the same network, the same view and actions.
        fixed = sorted({*STAGE_FIXED_ENV, *(("height", "width") if env_kwargs(config).get("layout") else ())}
                       & set(stage.get("env") or {}))  # fmt: skip
        fixed += sorted({"policy", "policy_kwargs"} & set(stage.get(algo) or {}))
        if fixed:
            raise UserError(f"{where} may not set {', '.join(fixed)}: the run trains on from the stage's network")
        staged = stage_config(config, stage)
        try:
            HarvestConfig.from_kwargs(**staged["env"])
        except ConfigError as error:
            raise UserError(f"{where}: {error}") from None
        check_algorithm_section(algo, staged[algo])


def stage_config(config: dict[str, Any], stage: dict[str, Any]) -> dict[str, Any]:
    """The run config a curriculum stage trains: its ``env`` and algorithm settings over the run's."""
    algo = config["algo"]
    return config | {
        "env": {**env_kwargs(config), **(stage.get("env") or {})},
        algo: merge(config.get(algo) or {}, stage.get(algo) or {}),
        "episodes": stage["episodes"],
    }


def check_training_rewards(rewards: Any) -> None:
    """``training_rewards``: a mapping of ``REWARD_FIELDS`` and ``SHAPING_REWARDS`` to finite numbers (empty: the
    task's own)."""
    if not isinstance(rewards, dict):
        names = ", ".join((*REWARD_FIELDS, *SHAPING_REWARDS))
        raise UserError(f"training_rewards must be a mapping of {names} to numbers, got {rewards!r}")
    _check_numbers("training_rewards", rewards, (*REWARD_FIELDS, *SHAPING_REWARDS), "reward")


def _check_numbers(key: str, mapping: dict[str, Any], names: Sequence[str], noun: str) -> None:
    """Refuse an entry of ``mapping`` (the run setting ``key``) not among ``names``, or not a finite number."""
    for name, value in mapping.items():
        if name not in names:
            raise UserError(f"{key}: unknown {noun} {name!r}; choose among {', '.join(names)}")
        if not is_finite_number(value):
            raise UserError(f"{key}: {name} must be a finite number, got {value!r}")
