"""A config's ``learning_rate``: a number, or rl-baselines3-zoo's linear schedules ``lin_<start>[_<end>]``."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

from stable_baselines3.common.utils import LinearSchedule

from gh_harvest.errors import UserError
from gh_harvest.plain_types import is_finite_number
from gh_harvest.yaml_files import text_number_hint

_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")  # 0.001, 1e-3, 3.: no "_", inf or nan


def learning_rate(value: Any) -> float | Callable[[float], float]:
    """A section's ``learning_rate``: a number, or rl-baselines3-zoo's ``lin_<start>`` (linear from start to 0).

    ``lin_<start>_<end>`` ends at ``end`` instead of 0 (annealing without stopping). DRQN counts the schedule's
    progress in episodes when it trains for a number of episodes (as ``train`` does).
    """
    if isinstance(value, str) and value.startswith("lin_"):
        # Split on every "_" and read each part strictly: Python's float takes "_" as a digit separator, so
        # lin_0.001_0.002_3 would end at 0.0023.
        ends = value[len("lin_") :].split("_")
        if 1 <= len(ends) <= 2 and all(_DECIMAL.fullmatch(end) for end in ends):
            start, end = float(ends[0]), float(ends[1]) if len(ends) == 2 else 0.0
            if 0 < start < math.inf and 0 <= end < math.inf:  # a negative rate would climb the loss
                return LinearSchedule(start, end, 1.0)
    elif is_finite_number(value):
        return float(value)
    raise UserError(
        "learning_rate must be a finite number, lin_<start> (linear decay to 0) or lin_<start>_<end> (start > 0, "
        "end >= 0, each a plain decimal such as 0.001 or 1.0e-3), e.g. lin_0.001; "
        f"got {value!r}{text_number_hint(value)}"
    )
