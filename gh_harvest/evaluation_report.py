"""What an evaluation reports: its figures (``EvaluationResult``) as table cells, a Markdown table, a JSON record."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gh_harvest import __version__
from gh_harvest.seeds import EVAL_SEED_START

METRICS = {
    "success_rate": "success",
    "mean_return": "mean return",
    "min_return": "min",
    "max_return": "max",
    "collisions_per_episode": "collisions/ep",
    "steps_per_success": "steps/success",
    "fruits_per_100_steps": "fruits/100 steps",
}


@dataclass(frozen=True)
class EvaluationResult:
    """Summary of ``episodes`` held-out episodes, and the per-episode figures behind it.

    ``fruits_per_100_steps`` counts fruits delivered to the base (a successful episode delivers its
    load; a failed one delivers nothing) per 100 steps over all episodes. ``steps_per_success`` is
    the mean length of the successful episodes (None if there was none). ``fruits_collected`` is the
    number of fruits picked up in each episode, delivered or not (what ``reward_fruit`` pays for; empty
    for a result made without it).
    """

    episodes: int
    success_rate: float
    mean_return: float
    min_return: float
    max_return: float
    collisions_per_episode: float
    steps_per_success: float | None
    fruits_per_100_steps: float
    returns: tuple[float, ...]
    successes: tuple[bool, ...]
    steps: tuple[int, ...]
    collisions: tuple[int, ...]
    fruits_collected: tuple[int, ...] = ()

    @classmethod
    def from_episodes(
        cls,
        returns: np.ndarray,
        successes: np.ndarray,
        steps: np.ndarray,
        collisions: np.ndarray,
        delivered: np.ndarray,
        collected: np.ndarray | None = None,
    ) -> EvaluationResult:
        """Summarise per-episode arrays (``collected``: fruits picked up per episode, if counted)."""
        return cls(
            episodes=len(returns),
            success_rate=float(successes.mean()),
            mean_return=float(returns.mean()),
            min_return=float(returns.min()),
            max_return=float(returns.max()),
            collisions_per_episode=float(collisions.mean()),
            steps_per_success=float(steps[successes].mean()) if successes.any() else None,
            fruits_per_100_steps=float(100.0 * delivered.sum() / max(1, steps.sum())),
            returns=tuple(float(v) for v in returns),
            successes=tuple(bool(v) for v in successes),
            steps=tuple(int(v) for v in steps),
            collisions=tuple(int(v) for v in collisions),
            fruits_collected=() if collected is None else tuple(int(v) for v in collected),
        )

    def summary(self) -> dict[str, Any]:
        """The headline figures (``METRICS`` keys and ``episodes``), JSON-ready."""
        return {"episodes": self.episodes, **{key: getattr(self, key) for key in METRICS}}

    def returns_under(self, rewards: dict[str, float]) -> np.ndarray:
        """Each episode's return had it been paid ``rewards`` (``reward_move``, ``reward_collision``,
        ``reward_fruit``, ``reward_goal``), recounted from what happened in it.

        ``World.step`` pays ``reward_move + reward_collision * collided + reward_fruit * collected + reward_goal *
        terminated`` per step, and an episode terminates exactly when it succeeds, so the return is linear in the
        episode's steps, collisions, fruits collected and success (tests check it against played returns).
        """
        if len(self.fruits_collected) != self.episodes:
            raise ValueError("this result has no per-episode fruit counts; play it with evaluate()")
        return (
            rewards["reward_move"] * np.asarray(self.steps, dtype=np.float64)
            + rewards["reward_collision"] * np.asarray(self.collisions, dtype=np.float64)
            + rewards["reward_fruit"] * np.asarray(self.fruits_collected, dtype=np.float64)
            + rewards["reward_goal"] * np.asarray(self.successes, dtype=np.float64)
        )

    def to_dict(self) -> dict[str, Any]:
        """Everything, per-episode figures included, JSON-ready."""
        return asdict(self) | {key: list(value) for key, value in asdict(self).items() if isinstance(value, tuple)}


def format_markdown(rows: dict[str, EvaluationResult]) -> str:
    """A Markdown table, one row per agent, of the headline figures."""
    header = "| agent | " + " | ".join(METRICS.values()) + " |"
    lines = [header, "|" + "---|" * (len(METRICS) + 1)]
    for name, result in rows.items():
        lines.append(f"| {name} | " + " | ".join(format_metric(key, getattr(result, key)) for key in METRICS) + " |")
    return "\n".join(lines) + "\n"


def format_metric(key: str, value: float | None) -> str:
    """One figure as printed in tables: percentages, returns to one decimal, the rest to two."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if key == "success_rate":
        return f"{100 * value:.1f} %"
    if key.endswith("return"):
        return f"{value:.1f}"
    return f"{value:.2f}"


def write_evaluation(
    rows: dict[str, EvaluationResult],
    json_path: Path,
    markdown_path: Path | None,
    env_id: str,
    seed: int = EVAL_SEED_START,
    layout_file: str | Path | None = None,
    layout_map: str | None = None,
    model: str | Path | None = None,
    baseline: str | None = None,
    command: str | None = None,
) -> None:
    """Write the rows as JSON (headline figures per agent, and what produced them) and as a Markdown table.

    ``seed`` is the seed start the episodes were played with (episode k: ``HarvestEnv.reset(seed=seed + k)``);
    ``layout_map`` (read from ``layout_file``) the map played every episode instead, if one was. ``model`` or
    ``baseline`` and ``command`` say what was evaluated and how. ``env_id``, ``layouts`` and ``agents`` are the
    record's keys since its first version; the others were added beside them.
    """
    episodes = next(iter(rows.values())).episodes
    if layout_map is None:
        layouts = f"HarvestEnv.reset(seed={seed} + k), k < {episodes}"
    else:
        where = f"the map {layout_file}" if layout_file is not None else "the env's layout setting"
        layouts = f"{where} every episode, reset with seed={seed} + k (its randomness), k < {episodes}"
    record: dict[str, Any] = {"env_id": env_id, "layouts": layouts, "seed_start": seed, "episodes": episodes}
    if layout_map is not None:
        record["layout"] = {"file": None if layout_file is None else str(layout_file), "map": layout_map}
    produced_by = {"model": None if model is None else str(model), "baseline": baseline, "command": command}
    record |= {key: value for key, value in produced_by.items() if value is not None}
    record["gh_harvest_version"] = __version__
    record["agents"] = {name: result.summary() for name, result in rows.items()}
    json_path.write_text(json.dumps(record, indent=2) + "\n")
    if markdown_path is not None:
        markdown_path.write_text(format_markdown(rows))
