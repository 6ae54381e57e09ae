"""The search space: a YAML file of Optuna distributions, each naming the training-config entry it sets."""

from __future__ import annotations

import copy
import inspect
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from decimal import MAX_EMAX, MIN_EMIN, Context, Decimal, localcontext
from pathlib import Path
from typing import Any

from gh_harvest.algorithm_arguments import check_argument_types, constructor_hints
from gh_harvest.config import REWARD_FIELDS
from gh_harvest.errors import UserError
from gh_harvest.overrides import NotAMapping, set_path
from gh_harvest.plain_types import is_finite_number
from gh_harvest.yaml_files import load_yaml_file, text_number_hint

DEFAULT_SPACE = "space.yaml"
TRAINING_REWARDS = "training_rewards"  # the config's section of what the learner is paid
_KEYS = {
    "float": {"target", "relative_to", "type", "low", "high", "log", "step"},
    "int": {"target", "type", "low", "high", "log", "step"},
    "categorical": {"target", "type", "choices"},
}


@dataclass(frozen=True)
class Parameter:
    """One searched value: an Optuna suggestion written to ``target`` (times ``relative_to``'s base value)."""

    name: str
    target: str
    kind: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple[Any, ...] = ()
    relative_to: str | None = None

    @property
    def labels(self) -> tuple[Any, ...]:
        """A categorical parameter's choices as Optuna stores them: lists and mappings as their JSON text."""
        return tuple(choice_label(choice) for choice in self.choices)

    def suggest(self, trial: Any) -> Any:
        """Ask ``trial`` (an ``optuna.Trial``) for this parameter's value."""
        if self.kind == "categorical":
            label = trial.suggest_categorical(self.name, list(self.labels))
            return self.choices[self.labels.index(label)]
        if self.kind == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high), step=int(self.step or 1), log=self.log)
        return trial.suggest_float(self.name, self.low, self.high, step=self.step, log=self.log)

    def contains(self, value: Any) -> bool:
        """Whether ``value`` is a point of this parameter's distribution."""
        if self.kind == "categorical":
            return value in self.choices
        if not is_finite_number(value):
            return False
        if self.kind == "int" and value != int(value):
            return False
        if self.step is not None and not _on_grid(self.low, value, self.step):
            return False  # off the grid Optuna samples on
        return self.low - 1e-12 * abs(self.low) <= value <= self.high + 1e-12 * abs(self.high)


class SearchSpace:
    """The parameters of a study, read from a YAML file (``tuning/space.yaml`` by default).

    Parameters are ``name: {target, type, ...}``: ``type`` is ``float`` (``low``, ``high``,
    optional ``log``, ``step``, ``relative_to``), ``int`` (``low``, ``high``, optional ``log``,
    ``step``) or ``categorical`` (``choices``). ``target`` is a dotted path into the training
    config; ``relative_to`` makes the value a multiple of another, fixed, config entry.
    """

    def __init__(self, params: list[Parameter], text: str, source: str):
        self.params = tuple(params)
        self.text = text
        self.source = source

    @classmethod
    def from_file(cls, path: str | Path | None = None) -> SearchSpace:
        """Read and validate a space file; ``None`` reads the default ``tuning/space.yaml``."""
        source = f"tuning/{DEFAULT_SPACE}" if path is None else str(path)
        file = Path(__file__).parent / DEFAULT_SPACE if path is None else Path(path)
        data = load_yaml_file(file, "the search space")
        text = file.read_text(encoding="utf-8")  # the study records it for its workers
        if not isinstance(data, dict) or not isinstance(data.get("params"), dict) or not data["params"]:
            raise UserError(f"{source} must hold a mapping 'params' of name: {{target, type, ...}}")
        for name in data["params"]:
            if not isinstance(name, str) or not name:
                # YAML reads unquoted 1, true, null as no string.
                raise UserError(f"{source}: parameter name {name!r} must be a non-empty string; quote it")
        params = [_parse_parameter(source, name, spec) for name, spec in data["params"].items()]
        _check_targets(source, params)
        return cls(params, text, source)

    def suggest(self, trial: Any) -> dict[str, Any]:
        """Sample every parameter from ``trial``."""
        return {p.name: p.suggest(trial) for p in self.params}

    def apply(self, config: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
        """A copy of the training ``config`` with each parameter's value written to its target."""
        result = copy.deepcopy(dict(config))
        for p in self.params:
            value = values[p.name]
            if p.relative_to is not None:
                value = float(value * get_path(config, p.relative_to))
            set_path(result, p.target, value)
        return result

    def base_values(self, config: Mapping[str, Any], default: Callable[[str], Any]) -> dict[str, Any]:
        """The Optuna parameters that reproduce ``config`` (trial 0); ``default(target)`` fills unset targets.

        Raises ``UserError`` when a base value lies outside its parameter's range: trial 0 must be
        a point of the space, or the study's comparison with the base config would be meaningless.
        """
        values = {}
        for p in self.params:
            try:
                value = get_path(config, p.target)
            except KeyError:
                value = default(p.target)
            if p.kind != "categorical" and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise UserError(
                    f"{self.source}: {p.name} searches numbers, but the base config's {p.target} is {value!r}; set it "
                    f"to a number in the base config (--set {p.target}=...) or search a space without {p.name}"
                )
            if p.relative_to is not None:
                value = value / get_path(config, p.relative_to)
            if not p.contains(value):
                allowed = list(p.choices) if p.kind == "categorical" else f"[{p.low}, {p.high}]"
                remedy = "widen the range"
                if p.step is not None:
                    allowed, remedy = f"{allowed} in steps of {p.step}", "widen the range or move low so it is a step"
                raise UserError(
                    f"{self.source}: {p.name} = {value!r} in the base config is outside {allowed}; "
                    f"{remedy} (trial 0 replays the base config)"
                )
            values[p.name] = choice_label(value) if p.kind == "categorical" else value
        return values

    def check_config(self, config: Mapping[str, Any]) -> None:
        """Reject targets that cannot apply to ``config`` (another algorithm's section, a zero base).

        The values of a plain setting (``<algo>.x`` or ``env.x``, typed int, float, bool or str: categorical
        choices, and the kind an int or float parameter draws) are checked against its type here, and an
        ``env.*`` target must be a greenhouse setting; a value the type allows but the algorithm or the
        greenhouse refuses (an unknown ``exploration_decay``, a negative ``max_steps``) fails only the trials that
        draw it.
        """
        sections = {"env", TRAINING_REWARDS, config.get("algo")}
        env_settings = constructor_hints("env")
        for p in self.params:
            section, _, key = p.target.partition(".")
            if section not in sections:
                raise UserError(
                    f"{self.source}: {p.name} targets {p.target} but the base config trains algo "
                    f"{config.get('algo')!r}; target env.*, {TRAINING_REWARDS}.* or {config.get('algo')}.*"
                )
            if section == "env" and key not in env_settings:
                raise UserError(
                    f"{self.source}: {p.name} targets {p.target}, which is no greenhouse setting; valid: "
                    f"{', '.join(sorted(env_settings))}"
                )
            if section == TRAINING_REWARDS and key not in REWARD_FIELDS:
                raise UserError(
                    f"{self.source}: {p.name} targets {p.target}, which is no reward of a step; valid: "
                    f"{', '.join(REWARD_FIELDS)}"
                )
            try:  # as apply() will set it
                set_path(copy.deepcopy(dict(config)), p.target, None)
            except NotAMapping as error:
                value = get_path(config, error.parent)
                shown = "null" if value is None else repr(value)  # as the YAML says it
                raise UserError(
                    f"{self.source}: {p.name} targets {p.target}, but the base config's {error.parent} is {shown}, "
                    f"not a mapping; give it one ({error.parent}: {{}}) or search a space without {p.name}"
                ) from None
            if section == TRAINING_REWARDS:
                pass  # floats, as REWARD_FIELDS
            elif p.kind == "categorical" and "." not in key:
                for choice in p.choices:
                    try:
                        check_argument_types(section, {key: choice})
                    except UserError as error:
                        raise UserError(f"{self.source}: {p.name}: choice {choice!r}: {error}") from None
            elif "." not in key:
                # What trials draw: ints or floats; relative values are floats.
                drawn = int(p.low) if p.kind == "int" and p.relative_to is None else float(p.low)  # type: ignore[arg-type]
                try:
                    check_argument_types(section, {key: drawn})
                except UserError as error:
                    how = (
                        f"relative to {p.relative_to} writes floats"
                        if p.relative_to
                        else f"type {p.kind} draws {drawn!r}"
                    )
                    raise UserError(f"{self.source}: {p.name}: {how}, but {error}") from None
            if p.relative_to is not None:
                try:
                    base = get_path(config, p.relative_to)
                except KeyError:
                    raise UserError(f"{self.source}: {p.name}: the base config has no {p.relative_to}") from None
                if not isinstance(base, (int, float)) or base == 0:
                    raise UserError(f"{self.source}: {p.name}: relative_to {p.relative_to} must be a non-zero number")


def _parse_parameter(source: str, name: str, spec: Any) -> Parameter:
    where = f"{source}: parameter {name}"
    if not isinstance(spec, dict):
        raise UserError(f"{where} must be a mapping {{target, type, ...}}")
    kind = spec.get("type")
    if kind not in _KEYS:
        raise UserError(f"{where}: type must be one of {', '.join(_KEYS)}, got {kind!r}")
    unknown = sorted(set(spec) - _KEYS[kind])
    if unknown:
        raise UserError(f"{where}: unknown key(s) {', '.join(unknown)}; valid keys: {', '.join(sorted(_KEYS[kind]))}")
    target = spec.get("target")
    if not isinstance(target, str) or not target:
        raise UserError(f"{where}: target must be a dotted config path such as env.reward_goal")
    if kind == "categorical":
        choices = spec.get("choices")
        if (
            not isinstance(choices, list)
            or not choices
            or len(set(map(repr, map(choice_label, choices)))) != len(choices)
        ):
            raise UserError(f"{where}: choices must be a non-empty list of distinct values")
        return Parameter(name, target, kind, choices=tuple(choices))
    low, high = spec.get("low"), spec.get("high")
    for key, value in (("low", low), ("high", high)):
        if not is_finite_number(value):
            hint = text_number_hint(value, integer=kind == "int")
            raise UserError(f"{where}: {key} must be a finite number, got {value!r}{hint}")
        if kind == "int" and not isinstance(value, int):
            raise UserError(f"{where}: {key} must be an integer for type int, got {value!r}")
    if low > high:
        raise UserError(f"{where}: low ({low}) must not exceed high ({high})")
    log = spec.get("log", False)
    if not isinstance(log, bool) or (log and low <= 0):
        raise UserError(f"{where}: log must be true or false, and true needs low > 0")
    step = spec.get("step")
    if step is not None:
        if log or isinstance(step, bool) or not isinstance(step, (int, float)) or not math.isfinite(step) or step <= 0:
            hint = text_number_hint(step, integer=kind == "int")
            raise UserError(f"{where}: step must be a positive number and cannot be combined with log{hint}")
        if kind == "int" and not isinstance(step, int):
            raise UserError(f"{where}: step must be an integer for type int, got {step!r}")
        with localcontext(_EXACT):
            d_low, d_step = _decimal(low), _decimal(step)
            steps, rest = divmod(_decimal(high) - d_low, d_step)
            top = f"{(steps * d_step + d_low).normalize():f}"  # the default context would round it
        if steps >= _OPTUNA_MAX_STEPS:  # beyond Optuna's 28-digit division
            raise UserError(
                f"{where}: high - low spans {steps:.3e} steps of {step}, more than Optuna counts; use a larger step"
            )
        # Optuna would cut high, leaving trial 0 outside.
        if rest != 0:
            raise UserError(
                f"{where}: high - low ({high} - {low}) must be a whole number of steps of {step}, as Optuna "
                f"requires; set high to {top} or change step"
            )
    return Parameter(name, target, kind, float(low), float(high), log, step, relative_to=spec.get("relative_to"))


# Any float's shortest spelling (28 digits fail a 1.0e-30 step).
_EXACT = Context(prec=1000, Emax=MAX_EMAX, Emin=MIN_EMIN)
_OPTUNA_MAX_STEPS = Decimal(10) ** 28  # Optuna divides with 28 digits


def _decimal(x: float) -> Decimal:
    return Decimal(str(x))  # as written: 0.2, as Optuna reads it


def _on_grid(low: float, value: float, step: float) -> bool:
    """Whether ``value`` is ``low`` plus a whole number of ``step``s, in decimal as Optuna counts (0.3 + 3 x 0.2 is
    0.9, not 0.8999999999999999)."""
    with localcontext(_EXACT):
        return (_decimal(value) - _decimal(low)) % _decimal(step) == 0


def _check_targets(source: str, params: list[Parameter]) -> None:
    targets = [p.target for p in params]
    duplicated = sorted({t for t in targets if targets.count(t) > 1})
    if duplicated:
        raise UserError(f"{source}: several parameters set {', '.join(duplicated)}; keep one")
    for p in params:
        if p.relative_to is not None and p.relative_to in targets:
            raise UserError(f"{source}: {p.name} is relative to {p.relative_to}, which is searched too; fix it")


def choice_label(choice: Any) -> Any:
    """How Optuna holds a categorical choice: as is if it can (None, bool, int, float, str), else its JSON text.

    Optuna's categorical distributions take only those primitive types; a layer list such as ``[64, 64]`` is
    searched as the string ``"[64, 64]"`` and written to the config as the list.
    """
    if choice is None or isinstance(choice, (bool, int, float, str)):
        return choice
    return json.dumps(choice, sort_keys=True)


def get_path(config: Mapping[str, Any], path: str) -> Any:
    """``config["a"]["b"]`` for ``path = "a.b"``; ``KeyError`` if any part is missing."""
    node: Any = config
    for key in path.split("."):
        if not isinstance(node, Mapping) or key not in node:
            raise KeyError(path)
        node = node[key]
    return node


def constructor_default(target: str, algo_class: type, policy_class: type) -> Any:
    """The value of a ``target`` the base config leaves unset: its constructor's default.

    ``<algo>.x`` is ``algo_class(x=...)``'s default, ``<algo>.policy_kwargs.x`` that of ``policy_class(x=...)``.
    (``env.*`` targets are always set: the base config spells out every greenhouse setting.)
    """
    section, _, rest = target.partition(".")
    if section == "env":
        raise UserError(f"{target} is not a greenhouse setting (a HarvestConfig field)")
    owner = algo_class
    if rest.startswith("policy_kwargs."):
        owner, rest = policy_class, rest.removeprefix("policy_kwargs.")
    parameter = inspect.signature(owner).parameters.get(rest)
    if parameter is None or parameter.default is inspect.Parameter.empty:
        raise UserError(f"{target}: the base config does not set it and {owner.__name__} has no such keyword default")
    return parameter.default
