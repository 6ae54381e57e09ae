"""The objective of a trial: train its config on K seeds, score the greedy agent on validation layouts.

Why this score: a trial's own shaped return cannot be compared across trials (a trial that scales
its rewards up would win), so every trial is scored on the same validation layouts (episode k plays
``HarvestEnv.reset(seed=VALIDATION_SEED_START + k)``, disjoint from the training seeds and from the
held-out layouts that ``gh-harvest evaluate`` reports, so the study never selects on those) with the
fixed rewards of the base config (Table I): the mean return there counts delivered fruit, the
completed harvest, collisions and steps in the paper's own units, where success rate alone ties
between agents that succeed equally often at very different cost.

The agent plays those episodes with the rewards it trained with (an agent with
``previous_action_reward`` reads each reward as an input), and each episode's return is then
recounted with the base config's rewards from what happened in it: the greenhouse pays
``reward_move`` per step, ``reward_collision`` per collision, ``reward_fruit`` per fruit picked up and
``reward_goal`` for the completed harvest (``gh_harvest.world``), so the two agree exactly.

Intermediate values: seed k's evaluation after e of the trial's E episodes is reported at step
``k * E + e``. Every trial trains the same seeds on the same schedule, so a pruner compares like
with like at each step, and a bad trial is usually stopped during its first seed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import optuna
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from gh_harvest.config import REWARD_FIELDS  # a trial plays with its rewards, scored with the base's
from gh_harvest.console import say
from gh_harvest.evaluation import evaluate
from gh_harvest.evaluation_report import EvaluationResult
from gh_harvest.seeds import VALIDATION_SEED_START
from tuning.report import CONFIG_ATTR, METRICS_ATTR, PRUNED_REASON_ATTR, SEEDS_ATTR
from tuning.space import SearchSpace
from tuning.storage import FAIL_REASON_ATTR, WORKER_ATTR, enqueue_retry, worker_id

PER_SEED_ATTR = "per_seed"
SCORED_METRICS = ("mean_return", "success_rate", "collisions_per_episode", "fruits_per_100_steps", "steps_per_success")


class Diverged(Exception):
    """Training produced non-finite weights (a NaN or infinite loss)."""


class Objective:
    """Callable for ``study.optimize``: one trial trains ``seeds`` agents for ``episodes`` episodes each.

    :param base_config: the training config the space modifies (the default recipe by default).
    :param space: the search space.
    :param build_model: ``build_model(config, seed) -> model`` (an SB3 algorithm with ``learn(total_episodes=)``).
    :param episodes: training episodes per seed.
    :param seeds: training seeds per trial (``seed .. seed + seeds - 1``, the same for every trial).
    :param n_evals: evaluations per seed (the last one scores the seed).
    :param eval_episodes: validation layouts per evaluation.
    :param seed: the first training seed.
    :param eval_seed: episode k of an evaluation plays ``HarvestEnv.reset(seed=eval_seed + k)``.
    """

    def __init__(
        self,
        base_config: Mapping[str, Any],
        space: SearchSpace,
        build_model: Callable[[dict[str, Any], int], Any],
        episodes: int,
        seeds: int = 1,
        n_evals: int = 4,
        eval_episodes: int = 100,
        seed: int = 0,
        eval_seed: int = VALIDATION_SEED_START,
    ):
        self.base_config = dict(base_config)
        self.space = space
        self.build_model = build_model
        self.episodes = episodes
        self.seeds = seeds
        self.eval_at = sorted({max(1, round(episodes * (i + 1) / n_evals)) for i in range(n_evals)})
        self.eval_episodes = eval_episodes
        self.seed = seed
        self.eval_seed = eval_seed
        # Its rewards score every trial.
        self.eval_env = dict(self.base_config["env"])
        self.score_rewards = {key: self.eval_env[key] for key in REWARD_FIELDS}

    def play_env(self, config: Mapping[str, Any]) -> dict[str, Any]:
        """The env a trial's agent is evaluated in: the base config's greenhouse with the trial's own rewards."""
        return self.eval_env | {key: config["env"][key] for key in REWARD_FIELDS}

    def score(self, result: EvaluationResult) -> dict[str, Any]:
        """``SCORED_METRICS`` of an evaluation, its mean return recounted with the base config's rewards."""
        scored = {key: getattr(result, key) for key in SCORED_METRICS}
        return scored | {"mean_return": float(np.mean(result.returns_under(self.score_rewards)))}

    def __call__(self, trial: optuna.Trial) -> float:
        trial.set_user_attr(WORKER_ATTR, worker_id())
        try:
            return self._run(trial)
        except KeyboardInterrupt:
            # Queued again: a rerun resumes it.
            trial.set_user_attr(FAIL_REASON_ATTR, "interrupted (Ctrl-C)")
            enqueue_retry(trial.study, trial)
            raise
        except optuna.TrialPruned:
            raise
        except Exception as error:
            trial.set_user_attr(FAIL_REASON_ATTR, _one_line(error))
            raise

    def _run(self, trial: optuna.Trial) -> float:
        values = self.space.suggest(trial)
        config = self.space.apply(self.base_config, values)
        config["episodes"] = self.episodes
        config["seed"] = self.seed  # best.yaml trains it again
        seeds = [self.seed + k for k in range(self.seeds)]
        trial.set_user_attr(CONFIG_ATTR, config)
        trial.set_user_attr(SEEDS_ATTR, seeds)
        play_env = self.play_env(config)
        started = time.perf_counter()
        per_seed = []
        for k, seed in enumerate(seeds):
            model = self.build_model(config | {"seed": seed}, seed)
            callback = TrialEvalCallback(trial, self, step_offset=k * self.episodes, seed=seed, env_kwargs=play_env)
            # Episodes end within max_steps: the cap never binds.
            step_cap = (self.episodes + config["n_envs"]) * config["env"]["max_steps"]
            try:
                model.learn(total_timesteps=step_cap, callback=callback, total_episodes=self.episodes)
            except Diverged as error:
                callback.prune_reason = f"diverged: {error}"
            except (RuntimeError, FloatingPointError, OverflowError) as error:
                # Adam may overflow before the weights turn NaN.
                if not _is_numeric_blowup(error, model):
                    raise
                callback.prune_reason = f"diverged at seed {seed}: {_one_line(error)}"
            if callback.prune_reason is None and callback.pending:
                raise RuntimeError(f"training stopped after {model._episode_num} of {self.episodes} episodes")
            if callback.prune_reason is not None:
                trial.set_user_attr(PRUNED_REASON_ATTR, callback.prune_reason)
                raise optuna.TrialPruned(callback.prune_reason)
            per_seed.append(callback.last)
        metrics = {
            key: _mean([result[key] for result in per_seed if result[key] is not None]) for key in SCORED_METRICS
        }
        trial.set_user_attr(PER_SEED_ATTR, per_seed)
        trial.set_user_attr(METRICS_ATTR, metrics | {"seconds": round(time.perf_counter() - started, 1)})
        return metrics["mean_return"]


class TrialEvalCallback(BaseCallback):
    """Evaluates the model at the objective's episode counts, reports to the trial, stops when pruned or diverged.

    ``env_kwargs``: the env the model plays its evaluations in (``Objective.play_env``; the base config's
    greenhouse by default); its returns are scored with the base config's rewards (``Objective.score``).
    """

    def __init__(
        self,
        trial: optuna.Trial,
        objective: Objective,
        step_offset: int,
        seed: int,
        check_every: int = 500,
        env_kwargs: Mapping[str, Any] | None = None,
    ):
        super().__init__()
        self.trial = trial
        self.objective = objective
        self.step_offset = step_offset
        self.seed = seed
        self.env_kwargs = dict(objective.eval_env if env_kwargs is None else env_kwargs)
        self.check_every = check_every
        self.pending = list(objective.eval_at)
        self.last: dict[str, Any] | None = None
        self.prune_reason: str | None = None

    def _on_step(self) -> bool:
        if self.n_calls % self.check_every == 0:
            check_finite(self.model, self.model._episode_num, self.seed)
        return self._evaluate_due()

    def _on_rollout_end(self) -> None:
        # No on_step follows the last episode.
        self._evaluate_due()

    def _evaluate_due(self) -> bool:
        """Evaluate at each episode count reached; False once the trial should stop."""
        while self.prune_reason is None and self.pending and self.model._episode_num >= self.pending[0]:
            episodes = self.pending.pop(0)
            check_finite(self.model, episodes, self.seed)
            result = evaluate(
                self.model, self.objective.eval_episodes, seed=self.objective.eval_seed, env_kwargs=self.env_kwargs
            )
            scored = self.objective.score(result)
            self.last = {"seed": self.seed, "episodes": episodes} | scored
            self.trial.report(scored["mean_return"], self.step_offset + episodes)
            say(
                f"trial {self.trial.number}, seed {self.seed}: {episodes:,} of {self.objective.episodes:,} episodes, "
                f"validation return {scored['mean_return']:.1f}, success {scored['success_rate']:.1%}"
            )
            if self.trial.should_prune():
                self.prune_reason = (
                    f"pruned at seed {self.seed}, episode {episodes}: mean return {scored['mean_return']:.1f}"
                )
        return self.prune_reason is None


def check_finite(model: Any, episodes: int, seed: int) -> None:
    """Raise ``Diverged`` if any network weight is NaN or infinite (what a NaN loss leaves behind)."""
    with th.no_grad():
        for name, parameter in model.policy.named_parameters():
            if not th.isfinite(parameter).all():
                loss = model.logger.name_to_value.get("train/loss", math.nan)
                raise Diverged(f"non-finite weights in {name} at episode {episodes} of seed {seed} (last loss {loss})")


def _is_numeric_blowup(error: BaseException, model: Any) -> bool:
    message = str(error).lower()
    if "overflow" in message or "nan" in message.split() or "inf" in message.split():
        return True
    try:
        check_finite(model, model._episode_num, -1)
    except Diverged:
        return True
    return False


def _one_line(error: BaseException) -> str:
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {lines[0]}" if lines else type(error).__name__


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None
