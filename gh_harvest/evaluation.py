"""Evaluation on held-out greenhouses: one protocol for trained models and planners alike.

Episode ``k`` plays the layout of ``HarvestEnv.reset(seed=EVAL_SEED_START + k)``. Training seeds are
small (``seed .. seed + n_envs - 1``), so these layouts are never trained on. The episodes run in
batches through ``HarvestVecEnv`` (env ``i`` of a batch plays exactly one episode, its layout passed by
``set_options``), so a thousand episodes take a few hundred batched steps.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from gh_harvest.actions import action_names
from gh_harvest.config import HarvestConfig
from gh_harvest.controller import Controller
from gh_harvest.env import VARIANTS, HarvestEnv
from gh_harvest.errors import UserError
from gh_harvest.layout import Layout
from gh_harvest.make import DEFAULT_ENV_ID, make_vec_env
from gh_harvest.model_inputs import read_inputs, wrapping
from gh_harvest.planners import Planner

EVAL_SEED_START = 1_000_000
# Layouts for choosing among a run's snapshots (``KeepBestOnValidation``): disjoint from training and evaluation.
VALIDATION_SEED_START = 2_000_000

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


def episode_layouts(n_episodes: int, seed: int = EVAL_SEED_START, **env_kwargs: Any) -> list[Layout | None]:
    """The layout option ``evaluate`` plays episode k with (reset with ``seed + k``): the layout that reset draws,
    or None for every episode where the config has a layout of its own.

    ``GreedyEpisode(agent, episode_layouts(1, s, **kw)[0], kw, seed=s)`` replays that very episode, its random
    ripening and regrowth included.
    """
    if HarvestConfig.from_kwargs(**env_kwargs).layout is not None:
        return [None] * n_episodes
    return list(evaluation_layouts(n_episodes, seed, **env_kwargs))


def evaluation_layouts(n_episodes: int, seed: int = EVAL_SEED_START, **env_kwargs: Any) -> list[Layout]:
    """The layouts of episodes ``0 .. n_episodes - 1``: those of ``HarvestEnv.reset(seed=seed + k)``."""
    env = HarvestEnv(**env_kwargs)
    layouts = []
    for k in range(n_episodes):
        env.reset(seed=seed + k)
        layouts.append(env.layout)
    return layouts


def observation_wrapping(agent: Any, config: HarvestConfig) -> dict[str, Any]:
    """The ``make_vec_env`` wrapping ``agent`` was trained with, from its inputs record (``gh_harvest.model_inputs``)
    or, for a model saved without one, its observation space; error if none fits.

    ``{"frame_stack": k, "previous_action_reward": bool}``: k stacked observations (1 for none), and whether the
    observation carries the previous action and reward (``gh_harvest.wrappers``). An agent whose action space is
    not this greenhouse's (a model of another variant) is an error too (``check_action_space``). A planner or a
    ``Controller`` (which builds its inputs itself) plays the plain env.
    """
    check_action_space(agent, config)
    if getattr(agent, "observation_space", None) is None or isinstance(agent, Controller):
        return wrapping({"frame_stack": 1, "previous_action_reward": None})
    return wrapping(read_inputs(agent, config))


def check_action_space(agent: Any, config: HarvestConfig) -> None:
    """Error (one line) if ``agent`` has an action space and it is not this greenhouse's (planners have none)."""
    space = getattr(agent, "action_space", None)
    names = action_names(config)
    env_space = spaces.Discrete(len(names))
    if space is None or space == env_space:
        return
    n = getattr(space, "n", None)
    registered = {DEFAULT_ENV_ID: {}, **VARIANTS}
    variants = [
        env_id for env_id, kwargs in registered.items() if len(action_names(HarvestConfig.from_kwargs(**kwargs))) == n
    ]
    # Read from the library (env_kwargs) and from the command line (--env-id) alike: name both.
    if len(variants) == 1:
        hint = f"the env settings of {variants[0]} ({_env_kwargs_of(variants[0])}; --env-id {variants[0]})"
    elif variants:
        default = f", none for {DEFAULT_ENV_ID}" if DEFAULT_ENV_ID in variants else ""
        hint = (
            f"the env settings of its variant, one of {', '.join(variants)} "
            f"(env_kwargs=gh_harvest.VARIANTS[<id>]{default}; --env-id <id>)"
        )
    else:
        hint = "the env settings it was trained with (env_kwargs; its run's env, or --env-id)"
    raise UserError(
        f"the model acts in {space}, but this greenhouse's action space is {env_space} ({', '.join(names)}): "
        f"it was trained on another variant or other env settings; evaluate it with {hint}"
    )


def _env_kwargs_of(env_id: str) -> str:
    """How the library spells a registered env's settings, for error messages."""
    return "no env_kwargs" if env_id == DEFAULT_ENV_ID else f"env_kwargs=gh_harvest.VARIANTS[{env_id!r}]"


def _check_count(what: str, value: Any) -> None:
    """A ``UserError`` unless ``value`` is a positive int (a bool is none)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise UserError(f"{what} must be a positive integer, got {value!r}")


def evaluate(
    agent: Any,
    n_episodes: int = 1000,
    seed: int = EVAL_SEED_START,
    env_kwargs: dict[str, Any] | None = None,
    deterministic: bool = True,
    batch_size: int = 1000,
    on_episodes: Callable[[int], None] | None = None,
) -> EvaluationResult:
    """Play ``n_episodes`` held-out episodes with ``agent`` and summarise them.

    ``agent`` is anything with ``predict(observation, state, episode_start, deterministic)``: an SB3
    model (recurrent ones carry their state), a ``Controller`` (``gh_harvest.Agent``, ``deploy.OnnxAgent``:
    ``act(observation, reward)`` on the plain env), a ``Planner`` (bound to each batch's env: a ``FrontierPlanner``
    built without a config plays by its rules, one built for others is refused). ``env_kwargs`` are ``HarvestConfig``
    fields (a ``layout`` in them plays that one map every episode). ``on_episodes(n)`` is called as
    ``n`` more episodes finish (for progress bars). ``batch_size``: how many episodes play at once, at most.
    """
    _check_count("the number of evaluation episodes", n_episodes)
    _check_count("the evaluation batch_size (episodes played at once)", batch_size)
    env_kwargs = dict(env_kwargs or {})
    config = HarvestConfig.from_kwargs(**env_kwargs)
    wrapping = observation_wrapping(agent, config)
    layouts = episode_layouts(n_episodes, seed, **env_kwargs)

    returns = np.zeros(n_episodes)
    successes = np.zeros(n_episodes, dtype=bool)
    steps = np.zeros(n_episodes, dtype=np.int64)
    collisions = np.zeros(n_episodes, dtype=np.int64)
    delivered = np.zeros(n_episodes, dtype=np.int64)
    collected = np.zeros(n_episodes, dtype=np.int64)
    for first in range(0, n_episodes, batch_size):
        n = min(batch_size, n_episodes - first)
        venv = make_vec_env(n, seed=seed + first, env_kwargs=env_kwargs, **wrapping)
        if config.layout is None:
            venv.set_options([{"layout": layout} for layout in layouts[first : first + n]])
        if isinstance(agent, Planner):
            agent.bind(venv.unwrapped)
        episode = slice(first, first + n)
        _play_batch(agent, venv, deterministic, returns[episode], successes[episode], steps[episode],
                    collisions[episode], delivered[episode], collected[episode], on_episodes)  # fmt: skip
        venv.close()
    return EvaluationResult.from_episodes(returns, successes, steps, collisions, delivered, collected)


def _play_batch(
    agent: Any,
    venv: Any,
    deterministic: bool,
    returns: np.ndarray,
    successes: np.ndarray,
    steps: np.ndarray,
    collisions: np.ndarray,
    delivered: np.ndarray,
    collected: np.ndarray,
    on_episodes: Callable[[int], None] | None,
) -> None:
    """Step every env of ``venv`` until each has finished its first episode, filling the per-episode arrays."""
    n = venv.num_envs
    observation = venv.reset()
    state = None
    episode_start = np.ones(n, dtype=bool)
    running = np.ones(n, dtype=bool)
    reward = np.zeros(n, dtype=np.float32)
    if isinstance(agent, Controller):
        agent.reset()
    while running.any():
        if isinstance(agent, Planner):
            actions, state = agent.predict(observation, state, episode_start, deterministic, active=running)
        elif isinstance(agent, Controller):  # greedy always: a controller is what goes on the robot
            actions = agent.act(observation, reward)
        else:
            actions, state = agent.predict(observation, state=state, episode_start=episode_start,
                                           deterministic=deterministic)  # fmt: skip
        observation, reward, done, infos = venv.step(actions)
        if isinstance(agent, Controller) and done.any():
            agent.reset(np.flatnonzero(done))
        returns[running] += reward[running]
        finished = np.flatnonzero(done & running)
        for i in finished.tolist():
            info = infos[i]
            successes[i] = info["is_success"]
            steps[i] = info["steps"]
            collisions[i] = info["collisions"]
            delivered[i] = info["fruits_collected"] if info["is_success"] else 0
            collected[i] = info["fruits_collected"]
        running[finished] = False
        episode_start = done
        if on_episodes is not None and len(finished):
            on_episodes(len(finished))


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
    from gh_harvest import __version__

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
