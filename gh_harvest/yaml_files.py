"""Settings files in YAML: reading one with one-line errors, checking its keys are names, writing one back, and
spelling numbers so that YAML 1.1 reads them as numbers."""

from __future__ import annotations

import contextlib
import datetime
import math
from pathlib import Path
from typing import Any

import yaml

from gh_harvest.errors import UserError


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


def kind_of(value: Any) -> str:
    """``value``'s kind in YAML's words, for error messages."""
    if value is None or isinstance(value, bool):
        return "null" if value is None else "true/false"
    return {list: "a list", str: "a string", int: "a number", float: "a number"}.get(type(value), type(value).__name__)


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


class _BlockTextDumper(yaml.SafeDumper):
    """``yaml.SafeDumper`` writing text of several lines (a greenhouse map) as a ``|`` block, one row per line."""


def _represent_text(dumper: yaml.SafeDumper, text: str) -> yaml.Node:
    style = "|" if "\n" in text else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", text, style=style)


_BlockTextDumper.add_representer(str, _represent_text)


def to_yaml(config: dict[str, Any]) -> str:
    """The config as YAML, in the preset's key order."""
    return yaml.dump(config, Dumper=_BlockTextDumper, sort_keys=False)
