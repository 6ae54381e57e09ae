"""A run directory's files: refusing and emptying one, holding it for one training, and its checkpoints.

A run directory holds everything to reproduce and inspect the run (as rl-baselines3-zoo's do):
``config.yaml`` (complete, re-runnable with ``--config``), ``command.txt``, ``model.zip``,
``episodes.csv`` (one row per training episode), ``tb/`` (TensorBoard), ``checkpoints/`` (model,
replay buffer and counters every ``checkpoint_every`` episodes, and on Ctrl-C), ``curves.png`` (the
paper's Figs. 4-7) and ``evaluation.json`` / ``evaluation.md`` (held-out layouts, beside the planners).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from gh_harvest.callbacks import KeepBestOnValidation
from gh_harvest.errors import UserError
from gh_harvest.memory import format_bytes
from gh_harvest.yaml_files import read_yaml, to_yaml

EPISODE_COLUMNS = ("episode", "return", "steps", "success", "collisions", "fruits", "epsilon", "accuracy", "timesteps")
CHECKPOINTS = "checkpoints"
PROGRESS_FILE = "progress.json"
REPLAY_BUFFER = "replay_buffer.pkl"
VALIDATION_STATE = "validation_{episodes}.pt"  # the validation's choice, beside model_N.zip
TRAINED_CONFIG = "trained_config.yaml"  # what --resume must match
LOCK_FILE = ".gh-harvest-train.lock"  # refuses a second training


def check_run_dir(run_dir: Path, force: bool) -> None:
    """Refuse a run directory that holds anything already, unless it holds a run and ``force`` replaces it.

    ``force`` never deletes a directory that is not a run (no ``config.yaml``) nor the working directory or
    one above it: it replaces a run, not whatever a mistyped path points at. Call it under ``run_dir_lock``,
    which refuses a path that is not a directory and creates a new one.
    """
    if not _run_files(run_dir):
        return
    is_run = (run_dir / "config.yaml").is_file()
    if not is_run:
        raise UserError(
            f"{run_dir} holds files but no run (no config.yaml); choose a new or empty --run-dir "
            "(--force replaces only a run directory)"
        )
    if Path.cwd().resolve().is_relative_to(run_dir.resolve()):
        raise UserError(f"the run directory {run_dir} is the working directory or holds it; choose another --run-dir")
    if force:
        return
    if (run_dir / CHECKPOINTS / PROGRESS_FILE).is_file():
        hint = f"continue it with --resume {run_dir}, choose another --run-dir, or pass --force to replace it"
    else:
        hint = "it stopped before its first checkpoint, so it cannot be resumed: pass --force to replace it"
    raise UserError(f"the run directory {run_dir} already holds a run; {hint}")


def _run_files(run_dir: Path) -> list[Path]:
    """What ``run_dir`` holds, but the lock file of the training that holds it."""
    return [path for path in run_dir.iterdir() if path.name != LOCK_FILE]


def prepare_run_dir(run_dir: Path) -> None:
    """Empty the (locked) run directory of the run it held: call ``check_run_dir`` first (it refuses anything else)."""
    try:
        for path in _run_files(run_dir):  # only a run's: check_run_dir refuses others
            shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
    except OSError as error:
        raise UserError(
            f"cannot empty the run directory {run_dir}: {error.strerror}; choose another --run-dir"
        ) from None


@contextlib.contextmanager
def run_dir_lock(run_dir: Path) -> Iterator[None]:
    """Hold ``run_dir`` (created if new) for one training: another ``gh-harvest train`` into it is refused meanwhile.

    The lock is an ``flock`` on a file in the directory, so it ends with the process however that ends; the
    holder removes the file when it is done, so a run directory keeps only the run. Directories this call
    created (the run directory and any parents) that nothing was written into are removed again.
    """
    lock = run_dir / LOCK_FILE
    try:
        if run_dir.exists() and not run_dir.is_dir():
            raise UserError(f"{run_dir} exists and is not a directory; choose another --run-dir")
        created = [folder for folder in (run_dir, *run_dir.parents) if not folder.exists()]
        run_dir.mkdir(parents=True, exist_ok=True)
        handle = open(lock, "a")  # noqa: SIM115 (held open while the training runs)
    except OSError as error:
        raise UserError(
            f"cannot create the run directory {run_dir}: {error.strerror}; choose another --run-dir"
        ) from None
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            # The last holder may have removed it after our open.
            held = os.stat(lock).st_ino == os.fstat(handle.fileno()).st_ino
        except (BlockingIOError, FileNotFoundError):
            held = False
        except OSError as error:  # a file system without locks
            raise UserError(
                f"cannot lock the run directory {run_dir}: {error.strerror}; choose another --run-dir"
            ) from None
        if not held:
            raise UserError(
                f"another gh-harvest train is running in {run_dir}; wait for it to end or choose another --run-dir"
            )
        try:
            yield
        finally:
            with contextlib.suppress(OSError):  # a directory made read-only meanwhile: its error is the one to tell
                lock.unlink(missing_ok=True)
    finally:
        handle.close()
        for folder in created:  # innermost first; rmdir only empties
            with contextlib.suppress(OSError):
                folder.rmdir()


def save_checkpoint(
    model: BaseAlgorithm, run_dir: Path, episodes: int, validation: KeepBestOnValidation | None = None
) -> Path:
    """Write ``checkpoints/model_<episodes>.zip``, the replay buffer, the ``validation``'s choice so far (its kept
    weights and checks: ``validation_<episodes>.pt``) and, last, ``progress.json``, which points ``--resume`` at it.

    Every file is written whole under a ``.partial`` name first and renamed only when all are: a write that fails
    (a full disk, a directory made read-only) removes the partial files and leaves the previous checkpoint as it
    was, then raises its ``OSError``.
    """
    folder = run_dir / CHECKPOINTS
    path = folder / f"model_{episodes}.zip"
    written: list[tuple[Path, Path]] = []  # (partial, final), renamed in this order, progress.json last

    def write(final: Path, save: Callable[[Path], Any]) -> None:
        partial = final.with_name(_partial_name(final.name))
        written.append((partial, final))
        save(partial)

    def save_model(partial: Path) -> None:
        counted, model._episode_num = model._episode_num, episodes  # the count the checkpoint resumes from
        try:
            model.save(partial)
        finally:
            model._episode_num = counted

    try:
        folder.mkdir(exist_ok=True)
        write(path, save_model)
        progress = {"episodes": episodes, "timesteps": int(model.num_timesteps), "model": path.name}
        if isinstance(model, OffPolicyAlgorithm):
            write(folder / REPLAY_BUFFER, model.save_replay_buffer)
        if validation is not None:
            state = folder / VALIDATION_STATE.format(episodes=episodes)
            write(state, lambda partial: torch.save(validation.state_dict(), partial))
            progress["validation"] = state.name
            progress["goal_met"] = validation.goal_met_at is not None
        write(folder / PROGRESS_FILE, lambda partial: partial.write_text(json.dumps(progress, indent=2) + "\n"))
    except OSError:
        for partial, _ in written:
            with contextlib.suppress(OSError):
                partial.unlink(missing_ok=True)
        raise
    for partial, final in written:
        partial.replace(final)
    return path


def _partial_name(name: str) -> str:
    """The name a file is written under until it is whole: ``model_4.partial.zip`` (SB3 adds ``.zip`` to a name
    without that suffix), ``progress.json.partial``."""
    stem, dot, suffix = name.rpartition(".")
    return f"{stem}.partial.zip" if suffix == "zip" and dot else f"{name}.partial"


def check_free_space(run_dir: Path, needed: int, what: str) -> None:
    """Refuse, before training, a run directory whose disk has less room than ``needed`` bytes (``what`` says for
    what): its first checkpoint would fail there, after the training up to it."""
    try:
        free = shutil.disk_usage(run_dir).free
    except OSError:
        return
    if free < needed:
        raise UserError(
            f"the disk of {run_dir} has {format_bytes(free)} free, and {what} takes about {format_bytes(needed)}; "
            "free space there or choose a --run-dir on another disk"
        )


def write_failure(error: OSError, run_dir: Path) -> str:
    """The one line for a write into ``run_dir`` that the machine refused: the file, the cause, and how to go on
    (from the checkpoint the failed write left whole, or afresh)."""
    where = error.filename or run_dir
    cause = error.strerror or str(error)
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        fix = f"free space on the disk of {run_dir}"
    elif error.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        fix = f"make {run_dir} and what it holds writable again"
    else:
        fix = f"fix what stops writing into {run_dir}"
    try:
        progress = read_progress(run_dir)
    except (UserError, OSError):
        progress = None
    if progress is None:
        then = "then train it again (--force replaces what it wrote)"
    else:
        then = (
            f"then continue from its checkpoint at {progress['episodes']} episodes: gh-harvest train --resume {run_dir}"
        )
    return f"cannot write {where}: {cause}; {fix}, {then}"


def write_trained_config(run_dir: Path, config: dict[str, Any]) -> None:
    """Record, beside the checkpoints, the config they are trained with (``config.yaml`` may be edited later)."""
    folder = run_dir / CHECKPOINTS
    folder.mkdir(exist_ok=True)
    (folder / TRAINED_CONFIG).write_text(to_yaml(config))


def read_trained_config(run_dir: Path) -> dict[str, Any] | None:
    """The config the run's checkpoints were trained with; None for a run from before it was recorded."""
    path = run_dir / CHECKPOINTS / TRAINED_CONFIG
    if not path.is_file():
        return None
    return read_yaml(path)


def read_progress(run_dir: Path) -> dict[str, Any] | None:
    """The newest checkpoint's counters (``progress.json``), None if there is no checkpoint; error if damaged."""
    path = run_dir / CHECKPOINTS / PROGRESS_FILE
    if not path.is_file():
        return None
    try:
        progress = json.loads(path.read_text())
        validation = progress.get("validation")  # older checkpoints have none
        progress = {"episodes": int(progress["episodes"]), "timesteps": int(progress["timesteps"]),
                    "model": str(progress["model"]), "validation": validation and str(validation),
                    "goal_met": bool(progress.get("goal_met", False))}  # fmt: skip
    except (ValueError, TypeError, KeyError, AttributeError, OSError) as error:
        raise UserError(
            f"the checkpoint record {path} is damaged ({type(error).__name__}); the run cannot be resumed from it: "
            "start a new run (--force replaces this one)"
        ) from None
    return progress


def checkpoint_model(run_dir: Path, progress: dict[str, Any]) -> Path:
    """The model file of the checkpoint ``progress`` records, which must be there."""
    path = run_dir / CHECKPOINTS / progress["model"]
    if not path.is_file():
        raise UserError(
            f"the checkpoint's model {path} is missing; the run cannot go on from it: start a new run "
            "(--force replaces this one)"
        )
    return path


def truncate_episode_log(path: Path, episodes: int) -> None:
    """Drop episode rows logged after the checkpoint (their steps are replayed by the continuation)."""
    lines = path.read_text().splitlines(keepends=True) if path.is_file() else [",".join(EPISODE_COLUMNS) + "\n"]
    path.write_text("".join(lines[: episodes + 1]))
