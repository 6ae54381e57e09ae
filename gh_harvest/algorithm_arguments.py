"""What an algorithm's section of a run config may hold: its constructor's keyword arguments, and for the plain
ones (numbers, true/false, text, null) the kind its type hints allow."""

from __future__ import annotations

import inspect
import typing
from typing import Any

from gh_harvest.algorithms import algorithm_class
from gh_harvest.config import HarvestConfig
from gh_harvest.errors import UserError
from gh_harvest.plain_types import kind_mismatch, plain_kinds
from gh_harvest.yaml_files import text_number_hint

# Constructor arguments the run itself supplies.
_RUN_SUPPLIED = {"self", "env", "seed", "device", "tensorboard_log", "verbose", "_init_setup_model"}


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
        expected = kind_mismatch(hints.get(key), value)
        if expected is None:
            continue
        kinds = plain_kinds(hints.get(key))
        hint_text = text_number_hint(value, integer=float not in kinds) if float in kinds or int in kinds else ""
        raise UserError(f"{algo}.{key} must be {expected}, got {value!r}{hint_text}")
