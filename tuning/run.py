"""One worker of a study: open or join it, run its trials, write the results under ``--out``."""

from __future__ import annotations

import contextlib
import errno
import shlex
from pathlib import Path
from typing import Any

import optuna
import torch as th
import typer
import yaml
from optuna.study import MaxTrialsCallback
from optuna.trial import FrozenTrial, TrialState

from gh_harvest.console import say
from gh_harvest.drqn import DRQN, resolve_policy
from gh_harvest.errors import UserError
from gh_harvest.machine import machine_line
from gh_harvest.seeds import MAX_SEED, VALIDATION_SEED_START
from gh_harvest.stopping import exit_status, signal_of
from gh_harvest.yaml_files import load_yaml_file
from tuning.base import build_model, load_base_config, table_i_config
from tuning.objective import Objective
from tuning.options import TUNE_RECORD, TuneOptions
from tuning.report import PRUNED_REASON_ATTR, best_trial, write_results
from tuning.space import SearchSpace, constructor_default
from tuning.storage import (
    FAIL_REASON_ATTR,
    is_database_url,
    is_recorded_storage,
    journal_path,
    local_lock,
    open_storage,
    recorded_storage,
    retry_dead_local_workers,
    storage_label,
)
from tuning.study import create_or_join, make_pruner, make_sampler

FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)
# These fail a trial, not the study; UserError: a sampled config refused.
TRIAL_ERRORS = (RuntimeError, ValueError, FloatingPointError, UserError)


def run_study(options: TuneOptions) -> None:
    """Run ``options.n_trials`` trials of its study (created if new) and write the results under ``options.out``."""
    out, storage, study_name, seeds = options.out, options.storage, options.study_name, options.seeds
    th.set_num_threads(1)
    optuna.logging.set_verbosity(optuna.logging.ERROR)  # _print_trial reports them
    base_config = load_base_config(options.config_file, options.set_items)
    space = SearchSpace.from_file(options.space_file)
    space.check_config(base_config)
    _check_record(out, study_name, storage)
    seed = base_config["seed"] if options.seed is None else options.seed
    if seed + seeds - 1 > MAX_SEED:  # numpy's seeds are 32-bit
        source = "--seed" if options.seed is not None else "the base config's seed"
        raise UserError(f"{source} {seed} + --seeds {seeds} - 1 exceeds the largest seed, {MAX_SEED}; lower it")
    try:
        policy_class = resolve_policy(base_config["drqn"].get("policy", "LstmQPolicy"), DRQN.policy_aliases)
    except ValueError as error:  # validate let only names through
        raise UserError(f"drqn.policy: {error}") from None

    def default(target: str) -> Any:
        return constructor_default(target, DRQN, policy_class)

    base_params = space.base_values(base_config, default)
    try:
        table_i_params = space.base_values(table_i_config(base_config), default)
    except UserError:  # a space that leaves Table I out: no trial of it
        table_i_params = None
    settings = {
        "base_config": base_config,
        "space": space.text,
        "episodes": options.episodes,
        "seeds": seeds,
        "n_evals": options.n_evals,
        "eval_episodes": options.eval_episodes,
        # Never the held-out layouts; older studies are refused.
        "eval_seed": VALIDATION_SEED_START,
        "seed": seed,
        # Otherwise workers draw and stop trials by other rules.
        "sampler": options.sampler,
        "pruner": options.pruner,
    }
    new_out = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UserError(f"cannot create --out {out}: {error.strerror}; choose another directory") from None
    try:
        study_storage = open_storage(storage, out, options.heartbeat)
        journal = journal_path(storage, out)
        lock_file = (journal.parent / f".{journal.name}.workers.lock") if journal else out / ".workers.lock"
        with local_lock(lock_file):
            study, created = create_or_join(
                study_storage,
                study_name,
                settings,
                base_params,
                make_sampler(options.sampler, seed),
                make_pruner(options.pruner),
                table_i_params=table_i_params,
            )
            retried = retry_dead_local_workers(study) if journal else []
    except UserError:
        if new_out:
            _remove_if_only_locks(out)  # no empty --out left behind
        raise
    _record(out, study_name, storage, settings, options.command, options.started, created)
    done_before = len(study.get_trials(deepcopy=False, states=FINISHED))
    if options.max_trials is not None and done_before >= options.max_trials:
        write_results(study, out)
        say(f"study {study_name} already has {done_before} finished trial(s) (--max-trials {options.max_trials})")
        return
    say(
        f"{'created' if created else 'joined'} study {study_name} "
        f"({done_before} finished trial(s){f', retrying {retried}' if retried else ''}); "
        f"this worker runs {_trials_to_run(options.n_trials, options.max_trials, done_before)} "
        f"of {options.episodes} episodes x {seeds} seed(s)"
    )
    if options.n_jobs > 1:
        say(
            f"--n-jobs {options.n_jobs}: trials train in threads that share numpy's and torch's random streams, so a "
            "trial's training does not repeat from its seed; for parallel trials that do, run several workers on this "
            "--out"
        )
    objective = Objective(
        base_config,
        space,
        build_model,
        options.episodes,
        seeds,
        options.n_evals,
        options.eval_episodes,
        seed,
        settings["eval_seed"],
    )
    try:
        try:
            study.optimize(
                objective,
                n_trials=options.n_trials,
                timeout=options.timeout,
                n_jobs=options.n_jobs,
                catch=TRIAL_ERRORS,
                callbacks=[_print_trial]
                + ([MaxTrialsCallback(options.max_trials, states=FINISHED)] if options.max_trials else []),
                gc_after_trial=True,
            )
        except BaseException as error:
            # Whatever stops this worker, the trials finished so far are reported, where --out takes them.
            with contextlib.suppress(OSError):
                write_results(study, out)
            refused = _os_error_in(error) if isinstance(error, AssertionError) else None
            if refused is not None:  # Optuna's tell, failing to write, raises "Should not reach." over the OSError
                raise refused from None
            raise
        write_results(study, out)
    except KeyboardInterrupt as error:  # Ctrl-C, SIGTERM or SIGHUP (gh_harvest.stopping)
        say(
            f"interrupted: finished trials are kept in the study and the interrupted one is queued again; "
            f"run the same command to resume. Results so far: {out / 'report.md'}"
        )
        raise typer.Exit(exit_status(signal_of(error))) from None
    best = best_trial(study)
    summary = f"best: trial {best.number}, objective {best.value:.1f}" if best else "no complete trial yet"
    say(f"{summary}; wrote {out / 'report.md'}" + (f" and {out / 'best.yaml'}" if best else ""))


def _os_error_in(error: BaseException) -> OSError | None:
    """The ``OSError`` (a write the machine refused) that ``error`` was raised while handling, if any."""
    seen: BaseException | None = error
    while seen is not None:
        if isinstance(seen, OSError):
            return seen
        seen = seen.__cause__ or seen.__context__
    return None


def write_failure(error: OSError, out: Path) -> str:
    """The one line for a write of the study that the machine refused (its journal, report or lock files)."""
    fix = "free space on its disk" if error.errno in (errno.ENOSPC, errno.EDQUOT) else f"make {out} writable again"
    return (
        f"cannot write {error.filename or out}: {error.strerror or error}; {fix}, then run the same command to resume "
        "(the finished trials are in the study; the one that was running is run again)"
    )


def _trials_to_run(n_trials: int, max_trials: int | None, done_before: int) -> str:
    """What the start message says this worker runs: its --n-trials, or fewer where --max-trials stops it first."""
    if max_trials is None or n_trials <= max_trials - done_before:
        return f"{n_trials} trial(s)"
    return f"up to {max_trials - done_before} trial(s) (--max-trials {max_trials})"


def _check_record(out: Path, study_name: str, storage: str | None) -> None:
    """Refuse an ``--out`` whose ``tune.yaml`` names another study, or is damaged (before anything is written)."""
    record = out / TUNE_RECORD
    if not record.exists():
        return
    # Deleting it is safe only where the journal is --out's own.
    remedy = (
        "restore it, or delete it and rerun (the study is in the journal here; the record is written again)"
        if storage is None
        else "restore it, or choose a new --out (the study itself is in --storage)"
    )
    recorded = load_yaml_file(record, f"--out {out}'s record", remedy)
    if not isinstance(recorded, dict) or "study_name" not in recorded:
        raise UserError(f"--out {out}'s record {record} is damaged: no mapping with a study_name; {remedy}")
    if recorded["study_name"] != study_name:
        raise UserError(
            f"--out {out} belongs to study {recorded['study_name']!r}; use another --out for {study_name!r}"
        )
    # Same name, other storage: another study's results.
    where = recorded.get("storage")
    if isinstance(where, str) and not is_recorded_storage(where, storage, out):
        if is_recorded_storage(where, None, out):
            where, same = storage_label(None, out), "leave out --storage"
        elif is_database_url(where):
            same = "give the --storage URL it was started with (with its password, where it has one)"
        else:
            same = f"give --storage {shlex.quote(where)}"
        raise UserError(
            f"--out {out} holds the results of study {study_name!r} in {where}, not in "
            f"{storage_label(storage, out)}; {same} to go on with it, or choose another --out"
        )


def _print_trial(study: optuna.Study, trial: FrozenTrial) -> None:
    if trial.state == TrialState.COMPLETE:
        note = f"objective {trial.value:.1f}"
    elif trial.state == TrialState.PRUNED:
        note = trial.user_attrs.get(PRUNED_REASON_ATTR, "pruned")
    else:
        note = trial.user_attrs.get(FAIL_REASON_ATTR, "failed")
    say(f"trial {trial.number} {trial.state.name.lower()}: {note}")


def _record(
    out: Path,
    study_name: str,
    storage: str | None,
    settings: dict[str, Any],
    command: str,
    started: str,
    created: bool,
) -> None:
    """``tune.yaml`` (what the study is, written by its first worker here) and ``commands.txt`` (every worker)."""
    record = out / TUNE_RECORD
    if not record.exists():
        header = {"study_name": study_name, "storage": recorded_storage(storage, out), "command": command}
        record.write_text(yaml.safe_dump(header | settings, sort_keys=False), encoding="utf-8")
    with open(out / "commands.txt", "a", encoding="utf-8") as handle:
        # A trial's arithmetic is its worker's machine's.
        handle.write(f"# on {machine_line()}\n{started} {'created' if created else 'joined'}: {command}\n")


def _remove_if_only_locks(out: Path) -> None:
    """Delete ``out`` if it holds nothing but the workers' lock files (what a failed start may have written)."""
    files = list(out.iterdir())
    if all(path.is_file() and path.name.endswith(".workers.lock") for path in files):
        for path in files:
            path.unlink()
        out.rmdir()
