"""``KeepBestOnValidation``: SB3's ``EvalCallback(best_model_save_path)`` idea, on validation greenhouses.

A greedy Q-learner's held-out success varies from one snapshot to the next, so this callback plays the model
every ``every`` training episodes on validation layouts (episode k plays
``HarvestEnv.reset(seed=VALIDATION_SEED_START + k)``: never trained on, and disjoint from the evaluation layouts,
so choosing on them leaves the held-out figures unbiased) and, when training ends, puts back the weights that
scored best. Its evaluation time is part of the training time.

With ``max_collisions``, the choice is constrained: snapshots whose validation collisions per episode stay
within it rank above all others (once epsilon is 0, a greedy policy's collisions can rise while its return
still does), then by the metric.
"""

from __future__ import annotations

import copy
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Self

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from gh_harvest.config import HarvestConfig
from gh_harvest.evaluation import evaluate
from gh_harvest.planners import FrontierPlanner
from gh_harvest.seeds import VALIDATION_SEED_START
from gh_harvest.validation_goal import (
    GOAL_FIGURES,
    RETURN_VS_FRONTIER,
    VALIDATION_METRICS,
    meets_goal,
    return_vs_frontier,
)


def validation_rank(summary: dict[str, Any], metric: str, max_collisions: float | None) -> tuple[bool, float]:
    """How a validated snapshot ranks (higher is better): within ``max_collisions`` (when set) first, then ``metric``.

    :param summary: ``EvaluationResult.summary()`` of its validation.
    """
    within = max_collisions is None or summary["collisions_per_episode"] <= max_collisions
    return within, float(summary[metric])


def training_env_kwargs(venv: Any) -> dict[str, Any] | None:
    """The ``HarvestConfig`` settings of a training env; None for an env that is not a greenhouse.

    ``venv`` is a ``HarvestVecEnv`` under any ``VecEnvWrapper`` s, or a vec env of ``HarvestEnv`` s (read from its
    first env).
    """
    if venv is None:
        return None
    base = venv.unwrapped
    config = getattr(base, "config", None)
    if not isinstance(config, HarvestConfig):
        try:
            config = base.get_attr("config", indices=[0])[0]
        except AttributeError:  # no env of it has one: not a greenhouse
            return None
    return config.to_dict() if isinstance(config, HarvestConfig) else None


class KeepBestOnValidation(BaseCallback):
    """Validate every ``every`` episodes from ``start`` on; restore the best weights at the end of training.

    :param every: training episodes between validations.
    :param n_episodes: validation layouts per check.
    :param env_kwargs: the ``HarvestConfig`` settings to validate on: the training env's. None: those of the
        training env, read when training starts from its ``HarvestVecEnv`` (under any SB3 wrappers) or the
        ``HarvestEnv`` s of a ``DummyVecEnv``; the default greenhouse if it is neither (and before training).
    :param start: validate from this episode count on, at ``start`` and every ``every`` episodes after it (at
        ``every`` if ``start`` is smaller); earlier weights are rarely the best.
    :param metric: ``EvaluationResult`` field to maximise; ``mean_return`` weighs success, speed and collisions.
    :param max_collisions: if set, snapshots with at most this many collisions per validation episode are preferred.
    :param episodes_done: episodes the run trained before this ``learn`` (a resumed run): counts are run-wide.
    :param stop_at: stop training at the first check whose figures reach all of these bounds, e.g.
        ``{"success_rate": 0.96, "collisions_per_episode": 0.02}``: at least for ``VALIDATION_METRICS``, at most
        for ``GOAL_UPPER_BOUNDS``. A ``return_vs_frontier`` bound is on the mean return over the frontier
        planner's on the same layouts (played once, at the first check). None: train to the end.
    """

    def __init__(
        self,
        every: int,
        n_episodes: int = 200,
        env_kwargs: dict[str, Any] | None = None,
        start: int = 0,
        metric: str = "mean_return",
        max_collisions: float | None = None,
        episodes_done: int = 0,
        stop_at: dict[str, float] | None = None,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        if every < 1 or n_episodes < 1:
            raise ValueError(f"every and n_episodes must be positive, got {every} and {n_episodes}")
        if max_collisions is not None and max_collisions < 0:
            raise ValueError(f"max_collisions must be >= 0 or None, got {max_collisions}")
        if metric not in VALIDATION_METRICS:
            raise ValueError(
                f"metric must be one of {', '.join(VALIDATION_METRICS)} (higher is better), got {metric!r}"
            )
        self.every, self.n_episodes, self.metric = every, n_episodes, metric
        self.max_collisions = max_collisions
        unknown = set(stop_at or {}) - set(GOAL_FIGURES)
        if unknown:
            raise ValueError(f"stop_at bounds {', '.join(sorted(unknown))}: not validation figures")
        self.stop_at = dict(stop_at or {})
        self.goal_met_at: int | None = None  # episodes at the check that met stop_at
        self.frontier_return: float | None = None  # the planner's on the validation layouts, once asked
        self.env_kwargs = dict(env_kwargs or {})
        self._env_kwargs_given = env_kwargs is not None
        self.first_check = max(start, every)
        self.episodes = episodes_done
        self.next_check = self._due_after(episodes_done)
        self._checked_at_timesteps: int | None = None
        self.best_rank: tuple[bool, float] = (False, -np.inf)
        self.best_episodes: int | None = None
        self.best_weights: dict[str, Any] | None = None
        self.final_weights: dict[str, Any] | None = None
        self.history: list[dict[str, Any]] = []
        self.seconds = 0.0

    @classmethod
    def from_run_config(cls, config: dict[str, Any], episodes_done: int = 0) -> Self:
        """The callback a run config asks for, for a run ``episodes_done`` episodes in.

        It reads ``validate_every``, ``validate_from``, ``validation_episodes``, ``validation_max_collisions``
        (None: no limit) and ``validation_goal``, and validates on the config's ``env`` settings.
        """
        return cls(
            config["validate_every"],
            config["validation_episodes"],
            config["env"],
            config["validate_from"],
            max_collisions=config["validation_max_collisions"],
            episodes_done=episodes_done,
            stop_at=config.get("validation_goal"),
        )

    def _init_callback(self) -> None:
        if not self._env_kwargs_given:
            # Spaces match: a wrong greenhouse runs silently
            self.env_kwargs = training_env_kwargs(self.training_env) or {}

    def _due_after(self, episodes: int) -> int:
        """The first check count above ``episodes``: ``first_check``, then every ``every`` episodes after it."""
        if episodes < self.first_check:
            return self.first_check
        return self.first_check + ((episodes - self.first_check) // self.every + 1) * self.every

    @property
    def best_score(self) -> float:
        """The kept snapshot's validation ``metric`` (-inf before the first validation)."""
        return self.best_rank[1]

    def _on_step(self) -> bool:
        self.episodes += int(np.sum(self.locals["dones"]))
        if self.episodes >= self.next_check:
            self.next_check = self._due_after(self.episodes)  # once, however many checks one step passed
            self.validate()
        return self.goal_met_at is None

    def validate(self) -> float:
        """Play the validation layouts now; keep the weights if they beat the best so far. Returns the score."""
        started = time.perf_counter()
        result = evaluate(self.model, self.n_episodes, seed=VALIDATION_SEED_START, env_kwargs=self.env_kwargs)
        summary = result.summary()
        if RETURN_VS_FRONTIER in self.stop_at:
            summary[RETURN_VS_FRONTIER] = return_vs_frontier(summary["mean_return"], self.frontier_mean_return())
        rank = validation_rank(summary, self.metric, self.max_collisions)
        score = rank[1]
        self.history.append({**summary, "training_episodes": self.episodes})
        if self.stop_at and meets_goal(summary, self.stop_at):
            self.goal_met_at = self.episodes
        self._checked_at_timesteps = self.num_timesteps
        self._log(summary)
        if rank > self.best_rank:
            self.best_rank, self.best_episodes = rank, self.episodes
            self.best_weights = copy.deepcopy(self.model.policy.state_dict())
        self.seconds += time.perf_counter() - started
        if self.verbose:
            print(f"validation at {self.episodes} episodes: {self.metric} {score:.1f} (best {self.best_score:.1f})")
        return score

    def frontier_mean_return(self) -> float:
        """The frontier planner's mean return on the validation layouts (played on the first call)."""
        if self.frontier_return is None:
            planner = FrontierPlanner(HarvestConfig(**self.env_kwargs))
            result = evaluate(planner, self.n_episodes, seed=VALIDATION_SEED_START, env_kwargs=self.env_kwargs)
            self.frontier_return = float(result.summary()["mean_return"])
            if self.frontier_return <= 0:
                warnings.warn(
                    f"the frontier planner's mean return on the validation layouts is {self.frontier_return:.1f}: "
                    "a return_vs_frontier goal is never met there; bound mean_return instead",
                    stacklevel=2,
                )
        return self.frontier_return

    def _log(self, summary: dict[str, Any]) -> None:
        """The check's figures as ``validation/*`` in SB3's logger (TensorBoard), as EvalCallback logs ``eval/*``."""
        try:
            logger = self.model.logger
        except AttributeError:  # a loaded model has no logger
            return
        for key, value in summary.items():
            if key != "episodes" and value is not None:
                logger.record(f"validation/{key}", value)
        logger.record("validation/training_episodes", self.episodes)
        logger.dump(self.num_timesteps)

    def state_dict(self) -> dict[str, Any]:
        """What a checkpoint keeps of the choice so far (the kept weights, the checks), for ``load_state_dict``."""
        return {
            "checked_at_timesteps": self._checked_at_timesteps,
            "best_rank": list(self.best_rank),
            "best_episodes": self.best_episodes,
            "best_weights": self.best_weights,
            "history": self.history,
            "seconds": self.seconds,
            "goal_met_at": self.goal_met_at,
            "frontier_return": self.frontier_return,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Carry on a choice that ``state_dict`` saved: a resumed run still chooses among the snapshots before it.

        The episode count stays the one this callback was built with (the checkpoint's: this callback counts a
        whole step's episodes before a checkpoint inside that step is written). The next check is the first
        one after the last made, so a check that a Ctrl-C stopped is made as the resumed training starts.
        """
        self._checked_at_timesteps = state["checked_at_timesteps"]
        within, score = state["best_rank"]
        self.best_rank, self.best_episodes = (bool(within), float(score)), state["best_episodes"]
        self.best_weights, self.history = state["best_weights"], list(state["history"])
        self.seconds = float(state["seconds"])
        self.goal_met_at = state.get("goal_met_at")  # absent in older checkpoints
        self.frontier_return = state.get("frontier_return")
        self.next_check = self._due_after(self.history[-1]["training_episodes"]) if self.history else self.first_check

    def _on_training_start(self) -> None:
        if self.episodes >= self.next_check:  # a resumed run's stopped check
            self.next_check = self._due_after(self.episodes)
            self.num_timesteps = self.model.num_timesteps
            self.validate()

    def end_stopped_training(self, model: Any, timesteps: int) -> None:
        """End a stopped training: the final check unless it was made, then the kept weights into ``model``.

        For a run killed after its last checkpoint, whose ``model`` holds the final weights, at ``timesteps``; as at
        the end of ``learn``.
        """
        self.model, self.num_timesteps = model, timesteps
        self._on_training_end()

    @contextmanager
    def last_weights(self) -> Iterator[None]:
        """Within: the model holds the weights training ended with; after: the kept ones again.

        For checkpointing or reporting the last weights. A no-op before training ended (the model still holds its
        last weights then).
        """
        if self.final_weights is None or self.best_weights is None:
            yield
            return
        self.model.policy.load_state_dict(self.final_weights)
        try:
            yield
        finally:
            self.model.policy.load_state_dict(self.best_weights)

    def _on_training_end(self) -> None:
        if self._checked_at_timesteps != self.num_timesteps:
            self.validate()  # unless the last check played these
        self.final_weights = copy.deepcopy(self.model.policy.state_dict())  # for reporting the last snapshot too
        if self.best_weights is not None:
            self.model.policy.load_state_dict(self.best_weights)
