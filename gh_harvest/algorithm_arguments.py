"""What an algorithm's section of a run config may hold: its constructor's keyword arguments, and for the plain
ones (numbers, true/false, text, null) the kind its type hints allow."""

from __future__ import annotations

import inspect
import types
import typing
from typing import Any

from gh_harvest.algorithms import algorithm_class
from gh_harvest.config import HarvestConfig
from gh_harvest.errors import UserError
from gh_harvest.yaml_files import text_number_hint

# Constructor arguments the run itself supplies.
_RUN_SUPPLIED = {"self", "env", "seed", "device", "tensorboard_log", "verbose", "_init_setup_model"}
_KIND_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string", type(None): "null"}


def constructor_arguments(algo: str) -> list[str]:
    """The keyword arguments an algorithm section may set."""
    parameters = inspect.signature(algorithm_class(algo).__init__).parameters
    return sorted(name for name in parameters if name not in _RUN_SUPPLIED)


def constructor_hints(algo: str) -> dict[str, Any]:
    """The type hints of an algorithm's constructor arguments, or of ``HarvestConfig``'s for ``"env"`` (empty where
    they cannot be read)."""
    if algo == "env":
        return typing.get_type_hints(HarvestConfig)
    try:
        return typing.get_type_hints(algorithm_class(algo).__init__)
    except (NameError, TypeError):
        return {}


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


def _is_kind(value: Any, kind: type) -> bool:
    if kind is bool or isinstance(value, bool):
        return kind is bool and isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float))
    return value is None if kind is type(None) else isinstance(value, kind)
