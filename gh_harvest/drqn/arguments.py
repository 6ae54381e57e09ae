"""The allowed values of DRQN's numeric arguments, checked when it is built (SB3's DQN and RecurrentPPO share them).

Out of range, a value would pass the constructor and fail inside ``learn`` (``batch_size`` 0, ``train_freq`` 0) or
train nonsense silently (``gamma`` 5).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

# name: (test, meaning); NaN fails every test
ARGUMENT_RANGES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "learning_rate": (lambda v: 0 < v < math.inf, "a positive finite number, or a schedule"),
    "buffer_size": (lambda v: v >= 1, "a positive number of transitions"),
    "learning_starts": (lambda v: v >= 0, "0 or more env steps"),
    "batch_size": (lambda v: v >= 1, "a positive number of windows"),
    "tau": (lambda v: 0 < v <= 1, "in (0, 1]: the share of the way the target network moves (1: a copy)"),
    "gamma": (lambda v: 0 <= v <= 1, "a discount factor between 0 and 1"),
    "train_freq": (lambda v: v >= 1, "a positive number of steps or episodes"),
    # SB3: -1 = as many as collected, 0 = none
    "gradient_steps": (lambda v: v >= -1, "0 or more, or -1 (as many as env steps collected)"),
    "target_update_interval": (lambda v: v >= 1, "a positive number of env steps"),
    "exploration_initial_eps": (lambda v: 0 <= v <= 1, "a probability between 0 and 1"),
    "exploration_final_eps": (lambda v: 0 <= v <= 1, "a probability between 0 and 1"),
    "exploration_fraction": (lambda v: 0 <= v <= 1, "between 0 and 1: the share of training epsilon falls over"),
    "n_steps": (lambda v: v >= 1, "a positive number of rewards before the bootstrap"),
    "reward_scale": (lambda v: 0 < v < math.inf, "a positive finite number"),
    "max_grad_norm": (lambda v: v > 0, "a positive number (.inf: no clipping)"),
    "action_count_loss": (lambda v: 0 <= v < math.inf, "a finite weight >= 0"),
    "auxiliary_loss": (lambda v: 0 <= v < math.inf, "a finite weight >= 0"),
    "auxiliary_targets": (lambda v: v >= 0, "0 or more entries"),
    "priority_exponent": (lambda v: 0 <= v < math.inf, "a finite exponent >= 0 (0: uniform replay)"),
    "importance_exponent": (lambda v: 0 <= v <= 1, "between 0 and 1 (1: unbiased importance weights)"),
    "stats_window_size": (lambda v: v >= 1, "a positive number of episodes"),
    # torch.set_num_threads takes an int only
    "n_torch_threads": (
        lambda v: isinstance(v, numbers.Integral) and v >= 1,
        "a positive integer number of threads, or None (YAML: null; torch's own setting)",
    ),
}


def check_arguments(
    arguments: dict[str, Any], ranges: dict[str, tuple[Callable[[Any], bool], str]] = ARGUMENT_RANGES
) -> None:
    """Raise ``ValueError`` for a numeric argument outside ``ranges`` (DRQN's ``ARGUMENT_RANGES`` by default).

    Only numbers are tested (a schedule, ``None`` or a ``(n, unit)`` train_freq's unit pass): the type checks are
    SB3's and the config loader's.
    """
    for name, (allowed, meaning) in ranges.items():
        value = arguments.get(name)
        if name == "train_freq" and isinstance(value, tuple) and value:
            value = value[0]
        if isinstance(value, numbers.Real) and not isinstance(value, bool) and not allowed(value):
            raise ValueError(f"{name} must be {meaning}, got {value!r}")
