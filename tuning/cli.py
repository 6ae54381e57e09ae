"""``gh-harvest tune``: an Optuna study of the rewards the learner is paid and the epsilon schedule, against Table I.

Importing this module is cheap (Optuna, torch and SB3 load when the command runs), so the CLI starts fast. It is
the ``tune`` command of the ``gh_harvest.commands`` entry-point group.
"""

from __future__ import annotations

import math
import shlex
import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from gh_harvest.errors import UserError
from gh_harvest.seeds import MAX_SEED
from tuning.options import TuneOptions, check_out


def tune(
    n_trials: Annotated[int, typer.Option(help="Trials this worker runs (other workers add their own).")] = 20,
    max_trials: Annotated[
        int | None, typer.Option(help="Stop every worker once the study has this many finished trials.")
    ] = None,
    timeout: Annotated[
        float | None, typer.Option(help="Stop starting trials after this many seconds (this worker).")
    ] = None,
    episodes: Annotated[int, typer.Option(help="Training episodes per trial and seed.")] = 500,
    seeds: Annotated[int, typer.Option(help="Training seeds per trial; the objective is their mean.")] = 1,
    sampler: Annotated[str, typer.Option(help="tpe or random.")] = "tpe",
    pruner: Annotated[str, typer.Option(help="median, halving or none.")] = "median",
    storage: Annotated[
        str | None,
        typer.Option(help="A journal file (default OUT/study.journal) or a database URL (postgresql://...)."),
    ] = None,
    study_name: Annotated[str, typer.Option(help="Workers with the same storage and name share the study.")] = "drqn",
    out: Annotated[Path, typer.Option(help="Directory for the journal, best.yaml, report.md and plots.")] = Path(
        "runs/tune"
    ),
    n_jobs: Annotated[int, typer.Option(help="Trials run in parallel threads by this worker.")] = 1,
    space: Annotated[Path | None, typer.Option(help="Search space YAML (default: tuning/space.yaml).")] = None,
    config: Annotated[
        Path | None, typer.Option(help="Base config over the default recipe (default: the recipe).")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", metavar="KEY=VALUE", help="KEY=VALUE over --config's, repeatable, as train takes it."),
    ] = None,
    n_evals: Annotated[int, typer.Option(help="Evaluations per seed during a trial (reported to the pruner).")] = 4,
    eval_episodes: Annotated[int, typer.Option(help="Validation layouts per evaluation.")] = 100,
    seed: Annotated[
        int | None,
        typer.Option(
            help="First training seed (default: the base config's); trial n's sampler is seeded "
            "n + seed * 0x9E3779B9 mod 2^32, with any --n-jobs."
        ),
    ] = None,
    heartbeat: Annotated[
        int, typer.Option(help="Database storage: seconds between heartbeats (dead after twice that).")
    ] = 60,
) -> None:
    """Search the rewards the learner is paid (relative to r_f) and the epsilon schedule (tuning/space.yaml).

    Trial 0 replays the base config (the default recipe unless --config), trial 1 Table I's rewards and schedule
    on it; each trial trains DRQN on --seeds seeds.

    Objective: the mean return, with the base config's fixed rewards, of the greedy agent on validation layouts
    (reset(seed=2_000_000 + k): not the held-out layouts that gh-harvest evaluate reports).

    Run the same command again to resume, or elsewhere with a database --storage to add workers.
    """
    for name, value, low in (
        ("--n-trials", n_trials, 1),
        ("--episodes", episodes, 1),
        ("--seeds", seeds, 1),
        ("--n-jobs", n_jobs, 1),
        ("--n-evals", n_evals, 1),
        ("--eval-episodes", eval_episodes, 1),
        ("--heartbeat", heartbeat, 1),
    ):
        if value < low:
            raise UserError(f"{name} must be at least {low}, got {value}")
    if max_trials is not None and max_trials < 1:
        raise UserError(f"--max-trials must be at least 1, got {max_trials}")
    if timeout is not None and not 0 < timeout < math.inf:  # NaN fails both comparisons
        raise UserError(f"--timeout must be a positive number of seconds (leave it out for no limit), got {timeout}")
    if seed is not None and not 0 <= seed <= MAX_SEED:
        raise UserError(f"--seed must be between 0 and {MAX_SEED}, got {seed}")
    if n_evals > episodes:
        raise UserError(f"--n-evals ({n_evals}) cannot exceed --episodes ({episodes})")
    if not study_name.strip():
        raise UserError("--study-name must not be empty")
    check_out(out, storage)

    # Heavy imports only now: --help and bad options stay fast.
    from tuning.run import run_study, write_failure
    from tuning.study import make_pruner, make_sampler

    # Bad names fail before any file is written.
    make_sampler(sampler, 0)
    make_pruner(pruner)

    options = TuneOptions(
        out=out,
        storage=storage,
        study_name=study_name,
        sampler=sampler,
        pruner=pruner,
        n_trials=n_trials,
        max_trials=max_trials,
        timeout=timeout,
        n_jobs=n_jobs,
        episodes=episodes,
        seeds=seeds,
        n_evals=n_evals,
        eval_episodes=eval_episodes,
        seed=seed,
        space_file=space,
        config_file=config,
        set_items=tuple(set_ or ()),
        heartbeat=heartbeat,
        command=shlex.join(["gh-harvest", *sys.argv[1:]]),  # as train records its command
        started=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    )
    try:
        run_study(options)
    except OSError as error:  # the machine refused a write: --out made read-only, a full disk
        raise UserError(write_failure(error, out)) from None
