"""One worker's options, as ``gh-harvest tune`` takes them, and the check that ``--out`` is a tuning directory.

Importing this module is cheap: the command line builds a ``TuneOptions`` before Optuna, torch and SB3 load.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gh_harvest.errors import UserError

TUNE_RECORD = "tune.yaml"  # written by the first worker under --out


@dataclass(frozen=True)
class TuneOptions:
    """What one ``gh-harvest tune`` worker runs: the study (``storage``, ``study_name``, its sampler, pruner and
    trials), each trial's training and scoring, the base config and search space, and its provenance.

    ``seed`` None takes the base config's; ``storage`` None is a journal file under ``out``; ``set_items`` are the
    ``--set KEY=VALUE`` items over ``config_file``; ``command`` and ``started`` go to ``commands.txt``.
    """

    out: Path
    storage: str | None
    study_name: str
    sampler: str
    pruner: str
    n_trials: int
    max_trials: int | None
    timeout: float | None
    n_jobs: int
    episodes: int
    seeds: int
    n_evals: int
    eval_episodes: int
    seed: int | None
    space_file: Path | None
    config_file: Path | None
    set_items: tuple[str, ...]
    heartbeat: int
    command: str
    started: str


def check_out(out: Path, storage: str | None) -> None:
    """``--out`` must be new, empty, or a tuning directory: never a training run or other files to overwrite."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; give a directory")
    if out.is_dir() and any(out.iterdir()) and not (out / TUNE_RECORD).exists():
        if (out / "study.journal").exists() and storage is None:
            return  # its first worker stopped before writing it
        raise UserError(
            f"--out {out} holds files but no {TUNE_RECORD}: it is not a tuning directory; choose a new --out"
        )
