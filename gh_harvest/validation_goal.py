"""The figures a validation ranks snapshots by and a goal bounds, and whether a validation meets a goal."""

from __future__ import annotations

from typing import Any

# The ``EvaluationResult`` figures where higher is better and that every validation has (never None).
VALIDATION_METRICS = ("mean_return", "success_rate", "fruits_per_100_steps")
# What a goal bounds from above; it bounds VALIDATION_METRICS from below.
GOAL_UPPER_BOUNDS = ("collisions_per_episode", "steps_per_success")


def meets_goal(summary: dict[str, Any], goal: dict[str, float]) -> bool:
    """Whether a validation's figures (``EvaluationResult.summary()``) reach every bound of ``goal``."""
    for metric, bound in goal.items():
        value = summary[metric]
        if value is None or (value > bound if metric in GOAL_UPPER_BOUNDS else value < bound):
            return False
    return True
