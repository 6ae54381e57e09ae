"""The plain kinds a type hint allows (an int, float, bool, str, or None) and whether a value is of one: the checks
of a config's settings and of the settings a saved model's zip records."""

from __future__ import annotations

import math
import types
import typing
from typing import Any

_KIND_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string", type(None): "null"}


def plain_kinds(hint: Any) -> tuple[type, ...]:
    """The kinds ``hint`` allows if all of them are plain (``int | None``: int and NoneType), else none."""
    kinds = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    return kinds if kinds and all(kind in _KIND_NAMES for kind in kinds) else ()


def kind_mismatch(hint: Any, value: Any) -> str | None:
    """What ``value`` should be (``"an integer or null"``) if it is of none of the plain kinds ``hint`` allows;
    None if it is of one, or if ``hint`` allows kinds that are not plain (a schedule, a tuple: left to the code)."""
    kinds = plain_kinds(hint)
    if not kinds or any(_is_kind(value, kind) for kind in kinds):
        return None
    return " or ".join(_KIND_NAMES[kind] for kind in kinds)


def is_finite_number(value: Any) -> bool:
    """Whether ``value`` is an int or float (not a bool), neither infinite nor NaN."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_kind(value: Any, kind: type) -> bool:
    if kind is bool or isinstance(value, bool):
        return kind is bool and isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float))
    return value is None if kind is type(None) else isinstance(value, kind)
