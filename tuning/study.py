"""Creating or joining a study: sampler, pruner, trial 0 (the base config) and the settings all workers share."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from typing import Any

import optuna
from optuna.trial import FrozenTrial

from gh_harvest.errors import UserError
from tuning.storage import BASE_TRIAL_ATTR, TABLE_I_TRIAL_ATTR

SAMPLERS = ("tpe", "random")
PRUNERS = ("median", "halving", "none")
SETTINGS_ATTR = "settings"
# Recorded only by newer studies: older ones are not checked on them.
SETTINGS_ADDED_LATER = ("sampler", "pruner")


def make_sampler(name: str, seed: int) -> Any:
    """``--sampler``: TPE (with the constant liar, for parallel workers) or random; trial n is seeded
    ``trial_sampler_seed(seed, n)``."""
    if name == "tpe":
        return TrialSeededSampler(
            lambda s: optuna.samplers.TPESampler(n_startup_trials=5, constant_liar=True, seed=s), seed
        )
    if name == "random":
        return TrialSeededSampler(lambda s: optuna.samplers.RandomSampler(seed=s), seed)
    raise UserError(f"--sampler must be one of {', '.join(SAMPLERS)}, got {name!r}")


def make_pruner(name: str) -> Any:
    """``--pruner``: median (after 3 trials), successive halving, or none."""
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=0)
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(reduction_factor=3)
    if name == "none":
        return optuna.pruners.NopPruner()
    raise UserError(f"--pruner must be one of {', '.join(PRUNERS)}, got {name!r}")


_STUDY_SEED_SPREAD = 0x9E3779B9  # Knuth's: 2**32 over the golden ratio, odd


def trial_sampler_seed(seed: int, number: int) -> int:
    """The sampler seed of trial ``number`` in a study seeded ``seed``: ``number`` itself for seed 0.

    Studies of seeds 0, 1, 2, ... start their trials' seeds about 2.65e9 apart modulo 2**32, so they draw apart
    (``seed + number`` would give study s + 1 the points of study s one trial later).
    """
    return (seed * _STUDY_SEED_SPREAD + number) % 2**32  # numpy's seeds are 32-bit


class TrialSeededSampler(optuna.samplers.BaseSampler):
    """A fresh sampler per trial, built by ``factory(trial_sampler_seed(seed, trial.number))``.

    One seed per study would make two workers that start together sample identical parameters;
    the trial number, unique in the storage, keeps workers apart and a single worker reproducible,
    with any ``--n-jobs``: the trials of one worker's threads share this sampler, so its table of
    per-trial samplers is guarded by a lock, and ``reseed_rng`` (which Optuna calls before every
    trial when ``n_jobs > 1``, to keep threads apart) does nothing, since the trial numbers already do.
    """

    def __init__(self, factory: Callable[[int], optuna.samplers.BaseSampler], seed: int):
        self._factory = factory
        self._seed = seed
        self._samplers: dict[int, optuna.samplers.BaseSampler] = {}
        self._lock = threading.Lock()

    def _for(self, trial: FrozenTrial) -> optuna.samplers.BaseSampler:
        with self._lock:
            sampler = self._samplers.get(trial.number)
            if sampler is None:
                seed = trial_sampler_seed(self._seed, trial.number)
                sampler = self._samplers[trial.number] = self._factory(seed)
            return sampler

    def infer_relative_search_space(self, study: optuna.Study, trial: FrozenTrial) -> dict[str, Any]:
        return self._for(trial).infer_relative_search_space(study, trial)

    def sample_relative(self, study: optuna.Study, trial: FrozenTrial, search_space: dict[str, Any]) -> dict[str, Any]:
        return self._for(trial).sample_relative(study, trial, search_space)

    def sample_independent(self, study: optuna.Study, trial: FrozenTrial, param_name: str, distribution: Any) -> Any:
        return self._for(trial).sample_independent(study, trial, param_name, distribution)

    def before_trial(self, study: optuna.Study, trial: FrozenTrial) -> None:
        self._for(trial).before_trial(study, trial)

    def after_trial(self, study: optuna.Study, trial: FrozenTrial, state: Any, values: Any) -> None:
        self._for(trial).after_trial(study, trial, state, values)
        with self._lock:
            self._samplers.pop(trial.number, None)

    def reseed_rng(self) -> None:
        """Nothing: trial n's sampler seed is ``trial_sampler_seed(seed, n)`` however many threads run trials."""


def create_or_join(
    storage: Any,
    study_name: str,
    settings: dict[str, Any],
    base_params: dict[str, Any],
    sampler: Any,
    pruner: Any,
    settle_seconds: float = 10.0,
    table_i_params: dict[str, Any] | None = None,
) -> tuple[Any, bool]:
    """Open study ``study_name`` (maximised), creating it if new; returns ``(study, created)``.

    The worker that creates the study (the storage's unique study name settles races) records
    ``settings`` and enqueues trial 0 with ``base_params``, then trial 1 with ``table_i_params`` (when given and
    different). A joining worker must bring the same settings: trials trained on other budgets or spaces would
    not be comparable. A study found without settings is waited on for ``settle_seconds`` (its creator may be
    about to record them) before it is refused.
    """
    try:
        study = optuna.create_study(
            storage=storage, study_name=study_name, direction="maximize", sampler=sampler, pruner=pruner
        )
    except optuna.exceptions.DuplicatedStudyError:
        study = None
    if study is not None:
        study.set_user_attr(SETTINGS_ATTR, _plain(settings))
        study.enqueue_trial(base_params, user_attrs={BASE_TRIAL_ATTR: True})
        if table_i_params is not None and table_i_params != base_params:
            study.enqueue_trial(table_i_params, user_attrs={TABLE_I_TRIAL_ATTR: True})
        return study, True
    study = optuna.load_study(storage=storage, study_name=study_name, sampler=sampler, pruner=pruner)
    _wait_for_settings(study, settle_seconds)
    _check_settings(study, settings)
    return study, False


def _wait_for_settings(study: Any, seconds: float) -> None:
    """Give a worker that has just created the study (on another machine, say) time to record its settings.

    Creating the study and recording the settings are two storage writes; a worker joining between them
    would otherwise take the study for one gh-harvest tune did not make.
    """
    deadline = time.monotonic() + seconds
    while SETTINGS_ATTR not in study.user_attrs and time.monotonic() < deadline:
        time.sleep(0.2)


def _plain(value: Any) -> Any:
    """``value`` as the storage returns it (JSON round trip), so settings compare equal across workers."""
    return json.loads(json.dumps(value))


def _check_settings(study: Any, settings: dict[str, Any]) -> None:
    recorded = study.user_attrs.get(SETTINGS_ATTR)
    if recorded is None or study.direction != optuna.study.StudyDirection.MAXIMIZE:
        raise UserError(
            f"study {study.study_name!r} was not made by gh-harvest tune; pick another --study-name (and --out)"
        )
    mine = _plain(settings)
    keys = (set(recorded) | set(mine)) - {key for key in SETTINGS_ADDED_LATER if key not in recorded}
    differing = sorted(key for key in keys if recorded.get(key) != mine.get(key))
    if differing:
        shown = ", ".join(f"{k} (study: {_short(recorded.get(k))}, here: {_short(mine.get(k))})" for k in differing)
        raise UserError(
            f"study {study.study_name!r} was started with other settings: {shown}; "
            "rerun with the study's settings, or choose a new --study-name and a new --out"
        )


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."
