"""Settings over settings: merging mappings key by key, and ``--set KEY=VALUE`` items as a mapping to merge."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import yaml

from gh_harvest.errors import UserError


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
