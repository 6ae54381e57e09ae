"""A training run's settings: the preset, a user's YAML file and command-line flags, resolved and validated.

The format (see ``presets/paper.yaml``): top-level run settings (``env_id``, ``episodes``, ``seed``,
``n_envs``, ``algo``, ...), ``env`` (``HarvestConfig`` fields) and one section per algorithm holding its
constructor's keyword arguments. Later sources override earlier ones key by key; a resolved config
written to a run directory is complete, so ``--config RUN/config.yaml`` repeats the run.
"""

from __future__ import annotations

import contextlib
import copy
import datetime
import inspect
import math
import types
import typing
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml

from gh_harvest.config import ConfigError, HarvestConfig
from gh_harvest.errors import UserError
from gh_harvest.make import DEFAULT_ENV_ID, registered_kwargs

MAX_SEED = 2**32 - 1  # numpy's and SB3's seeding takes 32 bits

PRESETS_DIR = Path(__file__).parent / "presets"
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
# Settings a run directory written before they existed lacks, with the value that means "off" (``with_defaults``).
OPTIONAL_RUN_KEYS: dict[str, Any] = {"validation_max_collisions": None, "home_targets": False}
# Constructor arguments the run itself supplies.
_RUN_SUPPLIED = {"self", "env", "seed", "device", "tensorboard_log", "verbose", "_init_setup_model"}


def presets() -> list[str]:
    """Names of the shipped presets."""
    return sorted(path.stem for path in PRESETS_DIR.glob("*.yaml"))


def load_preset(name: str) -> dict[str, Any]:
    """A shipped preset by name (``paper``, ``odometry``, ``visits``); ``extends: NAME`` in one puts it on top of
    another."""
    # A name from the presets folder only: ``../x`` or an absolute path would read some other YAML file.
    if name not in presets():
        raise UserError(f"unknown preset {name!r}; available presets: {', '.join(presets())}")
    data = read_yaml(PRESETS_DIR / f"{name}.yaml")
    base = data.pop("extends", None)
    return merge(load_preset(base), data) if base else data


def load_yaml_file(path: str | Path, what: str, remedy: str | None = None) -> Any:
    """The YAML document in the file ``path``, or a one-line ``UserError`` if it cannot be read, is not UTF-8 or
    is not YAML; ``what`` names the file in it ("the config file"), ``remedy`` says what to do (else the fix)."""
    try:
        return yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise UserError(f"cannot read {what} {path}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise UserError(f"{what} {path} is not UTF-8 text; {remedy or 'save it as UTF-8 YAML'}") from None
    except yaml.YAMLError as error:
        where = getattr(error, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise UserError(f"{what} {path} is not valid YAML{line}; {remedy or 'fix its syntax'}") from None


def read_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML mapping from a file, with a one-line error for a missing or malformed file.

    Its keys and those of its sections (mappings) must be setting names (strings).
    """
    path = Path(path)
    data = load_yaml_file(path, "the config file")
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UserError(f"the config file {path} must hold a mapping of settings, not a {type(data).__name__}")
    check_names(data, f"the config file {path}")
    return data


def check_names(config: dict[Any, Any], where: str, inside: str = "") -> None:
    """Raise ``UserError`` for a key of ``config``, or of a mapping at any depth in it, that is not a string.

    YAML reads a key such as ``1``, ``on`` or ``null`` as a number, true/false or null: as a setting's name it would
    fail later with a TypeError (sorting, ``**kwargs``) instead of an error that names it.
    """
    for key, value in config.items():
        _check_name(key, where, f" in {inside}" if inside else "")
        if isinstance(value, dict):
            check_names(value, where, f"{inside}.{key}" if inside else str(key))


def _check_name(key: Any, where: str, inside: str) -> None:
    if isinstance(key, str):
        return
    hint = ""
    if isinstance(key, bool):
        kind, hint = "true/false", " (quote a name that YAML reads as true/false: 'on', 'off', 'yes', 'no')"
    elif key is None:
        kind, hint = "null", " (quote a name that YAML reads as null: 'null', '~')"
    elif isinstance(key, (int, float)):
        kind = "a number"
    elif isinstance(key, datetime.date):  # a datetime too
        kind = "a date"
    else:
        kind = f"a {type(key).__name__}"
    shown = key.isoformat() if isinstance(key, datetime.date) else repr(key)
    raise UserError(
        f"{where}: the key {shown}{inside} is {kind} to YAML, not a setting name; write a setting's name{hint}"
    )


def with_defaults(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` with each optional run setting it lacks at its default: what an older run directory meant."""
    return {**OPTIONAL_RUN_KEYS, **config}


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` on top; sections (mappings) merge key by key."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


class NotAMapping(TypeError):
    """``set_path`` found a value where its path needs a mapping; ``parent`` is that part of the path."""

    def __init__(self, parent: str):
        super().__init__(f"{parent} is not a mapping of settings")
        self.parent = parent


def set_path(config: dict[str, Any], path: str, value: Any) -> None:
    """Set ``config["a"]["b"] = value`` for ``path = "a.b"``, creating missing mappings (``NotAMapping`` where a part
    of the path holds a value)."""
    *parents, last = path.split(".")
    node = config
    for depth, key in enumerate(parents):
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise NotAMapping(".".join(parents[: depth + 1]))
    node[last] = value


def parse_settings(items: Sequence[str]) -> dict[str, Any]:
    """``--set KEY=VALUE`` items as one mapping to merge into a config: a dotted KEY reaches into the sections
    (``drqn.policy_kwargs.lstm_hidden_size=96``) and VALUE is read as YAML, as in a config file."""
    settings: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        path = key.split(".")
        if not sep or not all(path):
            raise UserError(f"--set takes KEY=VALUE with a dotted KEY (e.g. drqn.learning_rate=3.0e-4), got {item!r}")
        if not text.strip():
            raise UserError(f"--set {key}= has no value; write KEY=VALUE (null for none, '' for empty text)")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise UserError(f"--set {key}: {text!r} is not a YAML value; quote it to pass text") from None
        try:
            set_path(settings, key, value)
        except NotAMapping as error:
            raise UserError(f"--set {key}: an earlier --set gave {error.parent} a value") from None
    return settings


def resolve(
    preset: str = "paper",
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The preset, then the config file, then ``settings`` (``--set``), then the non-None ``overrides`` (flags),
    validated."""
    config = load_preset(preset)
    if config_file is not None:
        config = merge(config, read_yaml(config_file))
    if settings:
        check_names(settings, "--set")
        config = merge(config, settings)
    config = with_defaults(merge(config, {key: value for key, value in (overrides or {}).items() if value is not None}))
    validate(config)
    # Fully resolved: every HarvestConfig field, with the registered and given settings as written
    # (a named layout stays its name rather than the map it expands to).
    given = env_kwargs(config)
    config["env"] = {**HarvestConfig.from_kwargs(**given).to_dict(), **given}
    return config


def validate(config: dict[str, Any]) -> None:
    """Raise ``UserError`` naming the valid choices for any unknown key or bad value."""
    config = with_defaults(config)  # an absent optional setting is its default, as for an older run directory
    check_names(config, "the config")
    # Before any section is read (``.get`` on a list would fail): each is a mapping or absent.
    sections = {"env": "HarvestConfig settings", **{algo: "constructor arguments" for algo in ALGORITHMS}}
    for section, holds in sections.items():
        value = config.get(section, {})
        if not isinstance(value, dict):
            raise UserError(f"{section} must be a mapping of {holds}, not {_kind_of(value)}")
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
    if limit is not None and (
        isinstance(limit, bool) or not isinstance(limit, (int, float)) or not math.isfinite(limit) or limit < 0
    ):  # finite: validation.json records it, and JSON has no NaN or infinity
        raise UserError(f"validation_max_collisions must be a finite number >= 0 or null (no limit), got {limit!r}")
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
        section = config.get(algo, {})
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


_DEFAULT_POLICIES = {"drqn": "LstmQPolicy", "recurrent-ppo": "MlpLstmPolicy", "dqn": "MlpPolicy"}


def check_device(device: str) -> None:
    """Refuse a device torch cannot use here: ``cpu`` and ``auto`` always pass, ``cuda[:N]`` and ``mps`` need one.

    SB3 would fall back to the CPU for a missing GPU while the run's config.yaml says ``cuda``; a run asks for
    the device it gets (``--device cpu`` reruns a GPU run's config here).
    """
    import torch  # only when asked: the rest of validation needs no torch

    if device == "auto":
        return
    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError):
        raise UserError(f"device must be a torch device such as cpu, cuda or cuda:0, got {device!r}") from None
    if parsed.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0 or (parsed.index or 0) >= count:
            have = f"{count} CUDA device(s)" if count else "no CUDA device (a CPU build of torch, or no GPU)"
            raise UserError(
                f"device {device!r} is not available: torch here sees {have}; use --device cpu, or on a GPU "
                "machine install a CUDA build of torch (see the README)"
            )
    elif parsed.type == "mps" and not torch.backends.mps.is_available():
        raise UserError(f"device {device!r} is not available here (no Apple GPU); use --device cpu")
    elif parsed.type not in ("cpu", "cuda", "mps"):
        raise UserError(f"device must be cpu, cuda, cuda:N or mps, got {device!r}")


_KIND_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string", type(None): "null"}


def check_argument_types(algo: str, section: dict[str, Any]) -> None:
    """Each plain argument (an int, float, bool or str, or None where allowed) of the right kind, as YAML gives it;
    ``algo`` names an algorithm's section, or ``"env"`` (``HarvestConfig``'s settings).

    Arguments of other kinds (schedules, tuples, dicts) are left to the constructor.
    """
    hints = constructor_hints(algo)
    for key, value in section.items():
        hint = hints.get(key)
        kinds = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
        if not kinds or not all(kind in _KIND_NAMES for kind in kinds) or any(_is_kind(value, k) for k in kinds):
            continue
        expected = " or ".join(_KIND_NAMES[kind] for kind in kinds)
        hint_text = text_number_hint(value, integer=float not in kinds) if float in kinds or int in kinds else ""
        raise UserError(f"{algo}.{key} must be {expected}, got {value!r}{hint_text}")


def _kind_of(value: Any) -> str:
    """``value``'s kind in YAML's words, for error messages."""
    if value is None or isinstance(value, bool):
        return "null" if value is None else "true/false"
    return {list: "a list", str: "a string", int: "a number", float: "a number"}.get(type(value), type(value).__name__)


def _is_kind(value: Any, kind: type) -> bool:
    if kind is bool or isinstance(value, bool):
        return kind is bool and isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float))
    return value is None if kind is type(None) else isinstance(value, kind)


def learning_rate(value: Any) -> float | Callable[[float], float]:
    """A section's ``learning_rate``: a number, or rl-baselines3-zoo's ``lin_<start>`` (linear from start to 0).

    ``lin_<start>_<end>`` ends at ``end`` instead of 0 (annealing without stopping). DRQN counts the schedule's
    progress in episodes when it trains for a number of episodes (as ``train`` does).
    """
    if isinstance(value, str) and value.startswith("lin_"):
        from stable_baselines3.common.utils import LinearSchedule  # imports torch: only when asked

        start, _, end = value[len("lin_") :].partition("_")
        try:
            ends = float(start), float(end) if end else 0.0
        except ValueError:
            ends = (math.nan,)
        if all(math.isfinite(x) for x in ends):
            return LinearSchedule(*ends, 1.0)
    elif isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    raise UserError(
        "learning_rate must be a finite number, lin_<start> (linear decay to 0) or lin_<start>_<end>, e.g. lin_0.001; "
        f"got {value!r}{text_number_hint(value)}"
    )


def text_number_hint(value: Any, integer: bool = False) -> str:
    """For a string that spells a finite number (YAML 1.1 reads ``1e-4`` as text), how to write it as a number;
    with ``integer``, only for a whole number, spelt as an integer (``1e5``: write 100000)."""
    if isinstance(value, str):
        with contextlib.suppress(ValueError):
            number = float(value)
            if math.isfinite(number) and not (integer and not number.is_integer()):
                return f" (YAML reads a number such as {value} as text: write {yaml_number(number, integer)})"
    return ""


def yaml_number(number: float, integer: bool = False) -> str:
    """``number`` spelt so that YAML 1.1 reads it as one: an exponent needs a dot and a sign (``1.0e-05``, not
    Python's ``1e-05``)."""
    if integer:
        return str(int(number))
    spelt = repr(float(number))
    mantissa, e, exponent = spelt.partition("e")
    if e and "." not in mantissa:
        spelt = f"{mantissa}.0e{exponent}"  # repr's exponent always carries its sign
    return spelt


def model_env(model_path: str | Path | None, env_id: str | None = None) -> tuple[str, dict[str, Any]]:
    """The env id and ``HarvestConfig`` settings to play a model in: ``env_id``'s registered ones when given,
    else those of the run directory's ``config.yaml`` beside the model, else the default env's."""
    saved = Path(model_path).parent / "config.yaml" if model_path is not None else None
    if env_id is None and saved is not None and saved.is_file():
        config = read_yaml(saved)
        if not isinstance(config.get("env") or {}, dict):
            raise UserError(f"{saved}: env must be a mapping of HarvestConfig settings, not {_kind_of(config['env'])}")
        saved_id = config.get("env_id", DEFAULT_ENV_ID)
        check_env_id(saved_id, f"{saved}: env_id", "; fix it there or pass --env-id")
        return saved_id, dict(config.get("env") or {})
    env_id = DEFAULT_ENV_ID if env_id is None else env_id  # '' names no env: not the default one
    check_env_id(env_id, "--env-id")
    return env_id, registered_kwargs(env_id)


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
    """The ``HarvestConfig`` keyword arguments: the env id's registered ones under the ``env`` section."""
    return {**registered_kwargs(config["env_id"]), **(config.get("env") or {})}


def constructor_arguments(algo: str) -> list[str]:
    """The keyword arguments an algorithm section may set."""
    from gh_harvest.algorithms import algorithm_class  # the algorithms import torch: only when asked

    parameters = inspect.signature(algorithm_class(algo).__init__).parameters
    return sorted(name for name in parameters if name not in _RUN_SUPPLIED)


def constructor_hints(algo: str) -> dict[str, Any]:
    """The type hints of an algorithm's constructor arguments, or of ``HarvestConfig``'s for ``"env"`` (empty where
    they cannot be read)."""
    from gh_harvest.algorithms import algorithm_class

    if algo == "env":
        return typing.get_type_hints(HarvestConfig)
    try:
        return typing.get_type_hints(algorithm_class(algo).__init__)
    except (NameError, TypeError):
        return {}


def to_yaml(config: dict[str, Any]) -> str:
    """The config as YAML, in the preset's key order."""
    return yaml.safe_dump(config, sort_keys=False)
