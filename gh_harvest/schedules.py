"""A config's ``learning_rate``: a number, or rl-baselines3-zoo's linear schedules ``lin_<start>[_<end>]``."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from stable_baselines3.common.utils import LinearSchedule

from gh_harvest.errors import UserError
from gh_harvest.yaml_files import text_number_hint


def learning_rate(value: Any) -> float | Callable[[float], float]:
    """A section's ``learning_rate``: a number, or rl-baselines3-zoo's ``lin_<start>`` (linear from start to 0).

    ``lin_<start>_<end>`` ends at ``end`` instead of 0 (annealing without stopping). DRQN counts the schedule's
    progress in episodes when it trains for a number of episodes (as ``train`` does).
    """
    if isinstance(value, str) and value.startswith("lin_"):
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
