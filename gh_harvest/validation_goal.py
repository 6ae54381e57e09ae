"""The figures a validation ranks snapshots by and a goal bounds, and whether a validation meets a goal."""

from __future__ import annotations

from typing import Any

# The ``EvaluationResult`` figures where higher is better and that every validation has (never None).
VALIDATION_METRICS = ("mean_return", "success_rate", "fruits_per_100_steps")
# What a goal bounds from above; it bounds VALIDATION_METRICS from below.
GOAL_UPPER_BOUNDS = ("collisions_per_episode", "steps_per_success")
# The validation's mean return over the frontier planner's on the same layouts: a goal for any greenhouse.
RETURN_VS_FRONTIER = "return_vs_frontier"
GOAL_FIGURES = (*VALIDATION_METRICS, RETURN_VS_FRONTIER, *GOAL_UPPER_BOUNDS)


def return_vs_frontier(mean_return: float, frontier_return: float) -> float | None:
    """``mean_return`` as a fraction of the frontier planner's; None where the planner's is not positive."""
    return mean_return / frontier_return if frontier_return > 0 else None


def meets_goal(summary: dict[str, Any], goal: dict[str, float]) -> bool:
    """Whether a validation's figures (``EvaluationResult.summary()``, with ``return_vs_frontier`` where the goal
    bounds it) reach every bound of ``goal``."""
    for metric, bound in goal.items():
        value = summary.get(metric)
        if value is None or (value > bound if metric in GOAL_UPPER_BOUNDS else value < bound):
            return False
    return True
