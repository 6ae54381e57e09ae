"""Training runs: build the algorithm from a resolved config, train for N episodes, keep a run directory.

A run directory holds everything to reproduce and inspect the run (as rl-baselines3-zoo's do):
``config.yaml`` (complete, re-runnable with ``--config``), ``command.txt``, ``model.zip``,
``episodes.csv`` (one row per training episode), ``tb/`` (TensorBoard), ``checkpoints/`` (model,
replay buffer and counters every ``checkpoint_every`` episodes, and on Ctrl-C), ``curves.png`` (the
paper's Figs. 4-7) and ``evaluation.json`` / ``evaluation.md`` (held-out layouts, beside the planners).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import json
import os
import pickle
import shutil
import signal
import threading
import time
import zipfile
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import get_device

from gh_harvest.callbacks import KeepBestOnValidation
from gh_harvest.config import HarvestConfig
from gh_harvest.curves import plot_curves
from gh_harvest.drqn.drqn import ARGUMENT_RANGES, check_arguments, wrap_env_in_its_layout
from gh_harvest.errors import UserError
from gh_harvest.evaluation import EVAL_SEED_START, VALIDATION_SEED_START, EvaluationResult, evaluate, format_markdown
from gh_harvest.make import make_vec_env
from gh_harvest.planners import FrontierPlanner, OraclePlanner
from gh_harvest.run_config import learning_rate, to_yaml
from gh_harvest.wrappers import extra_inputs

EPISODE_COLUMNS = ("episode", "return", "steps", "success", "collisions", "fruits", "epsilon", "accuracy", "timesteps")
CHECKPOINTS = "checkpoints"
PROGRESS_FILE = "progress.json"
REPLAY_BUFFER = "replay_buffer.pkl"
VALIDATION_STATE = "validation_{episodes}.pt"  # KeepBestOnValidation's choice so far, beside model_<episodes>.zip
LOCK_FILE = ".gh-harvest-train.lock"  # held by the training in the directory, so that a second one is refused


class EpisodicDQN(DQN):
    """SB3's DQN whose epsilon decays over training episodes instead of env steps (the paper counts episodes).

    ``total_episodes`` (set by the run) is the training length; with it unset this is plain DQN.
    """

    total_episodes: int | None = None
    # The env's (H, W, C) window, as DRQN: SB3 would transpose a wider one (5x5x3) but not a 3x3x3 one.
    _wrap_env = staticmethod(wrap_env_in_its_layout)

    def _on_step(self) -> None:
        super()._on_step()
        if self.total_episodes:
            self.exploration_rate = self.exploration_schedule(1.0 - min(1.0, self._episode_num / self.total_episodes))


class WindowRecurrentPPO(RecurrentPPO):
    """sb3-contrib's ``RecurrentPPO`` on the env's own (H, W, C) window at every view radius, as DRQN and dqn."""

    _wrap_env = staticmethod(wrap_env_in_its_layout)


# SB3's DQN and sb3-contrib's RecurrentPPO check few of their numbers: out of range, they train nonsense or fail
# inside learn, after the run directory is written (RecurrentPPO's batch_size 1 gives NaN logits, n_steps 0 an
# UnboundLocalError). The settings they share with DRQN mean the same, so they are checked alike.
_SHARED = (
    "learning_rate",
    "buffer_size",
    "learning_starts",
    "tau",
    "gamma",
    "train_freq",
    "gradient_steps",
    "target_update_interval",
    "exploration_initial_eps",
    "exploration_final_eps",
    "stats_window_size",
)
SB3_ARGUMENT_RANGES: dict[str, dict[str, tuple[Callable[[Any], bool], str]]] = {
    "dqn": {name: ARGUMENT_RANGES[name] for name in _SHARED}
    | {
        "batch_size": (lambda v: v >= 1, "a positive number of transitions"),
        "exploration_fraction": (lambda v: 0 < v <= 1, "in (0, 1]: the share of training epsilon falls over"),
    },
    "recurrent-ppo": {name: ARGUMENT_RANGES[name] for name in ("learning_rate", "gamma", "stats_window_size")}
    | {
        "n_steps": (lambda v: v >= 1, "a positive number of steps per env and rollout"),
        "batch_size": (lambda v: v >= 2, "2 or more steps (advantages are normalised over each batch)"),
        "n_epochs": (lambda v: v >= 1, "a positive number of passes over each rollout"),
        "gae_lambda": (lambda v: 0 <= v <= 1, "between 0 and 1"),
    },
}


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """The class that trains ``algo`` (``drqn``, ``recurrent-ppo`` or ``dqn``)."""
    if algo == "drqn":
        from gh_harvest.drqn import DRQN

        return DRQN
    classes: dict[str, type[BaseAlgorithm]] = {"recurrent-ppo": WindowRecurrentPPO, "dqn": EpisodicDQN}
    if algo not in classes:
        raise UserError(f"unknown algorithm {algo!r}; choose one of drqn, recurrent-ppo, dqn")
    return classes[algo]


def detect_algorithm(model_path: str | Path) -> str:
    """Which of the three algorithms saved ``model_path``, read from the zip's ``data`` record."""
    path = Path(model_path)
    try:
        found = path.is_file()
    except OSError as error:  # a name too long, say: the file system refuses to look it up
        raise UserError(f"cannot look up the model {path}: {error.strerror}; pass the model.zip of a run") from None
    if not found:
        raise UserError(f"no model file at {path}; pass the model.zip of a run (e.g. runs/NAME/model.zip)")
    data = saved_model_data(path)
    if data is None:
        raise UserError(f"{path} is not a Stable-Baselines3 model zip (corrupt or foreign); pass a run's model.zip")
    policy_module = str((data.get("policy_class") or {}).get("__module__", ""))
    if "seq_len" in data and "burn_in" in data:
        return "drqn"
    if "gae_lambda" in data and policy_module.startswith("sb3_contrib.common.recurrent"):
        return "recurrent-ppo"
    if "exploration_schedule" in data and policy_module.startswith("stable_baselines3.dqn"):
        return "dqn"
    raise UserError(f"{path} holds a model of none of drqn, recurrent-ppo, dqn (policy from {policy_module!r})")


def saved_model_data(model_path: str | Path) -> dict[str, Any] | None:
    """The ``data`` record (SB3's JSON of the model's settings) of a model zip; None if there is no readable one."""
    try:
        with zipfile.ZipFile(model_path) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError):
        return None
    return data if isinstance(data, dict) else None


def load_model(model_path: str | Path, device: str = "cpu", env: Any = None) -> BaseAlgorithm:
    """Load a model of any of the three algorithms, with one-line errors for unreadable ones."""
    algo = detect_algorithm(model_path)
    try:
        return algorithm_class(algo).load(model_path, env=env, device=device)
    except (ValueError, KeyError, RuntimeError, EOFError, zipfile.BadZipFile, pickle.PickleError) as error:
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise UserError(f"cannot load {algo} model {model_path}: {message}") from None


@dataclass
class RunResult:
    """What a finished (or stopped) run left behind."""

    run_dir: Path
    episodes: int
    timesteps: int
    seconds: float
    interrupted: bool
    evaluation: dict[str, EvaluationResult] | None
    evaluated_only: bool = False  # a resume that wrote the evaluation of a run stopped during it, training nothing
    ended_from_checkpoint: bool = False  # ... and, first, the end files of a run killed before it wrote them


class EpisodeMonitor(BaseCallback):
    """Counts finished episodes, stops at the budget, logs each episode, checkpoints, and reports progress.

    SB3 counts off-policy episodes only after the callback and never counts on-policy ones, so this
    callback keeps the run's own count and writes it to ``model._episode_num`` when saving.
    """

    window: ClassVar[int] = 100

    def __init__(
        self,
        total_episodes: int,
        episodes_done: int,
        run_dir: Path,
        checkpoint_every: int,
        on_progress: Callable[[dict[str, Any]], None] | None = None,
        validation: KeepBestOnValidation | None = None,
    ):
        super().__init__()
        self.validation = validation  # its choice so far is checkpointed with the model
        self.total_episodes = total_episodes
        self.episodes = episodes_done
        self.run_dir = run_dir
        self.checkpoint_every = checkpoint_every
        self.on_progress = on_progress
        self.returns: np.ndarray | None = None
        self.recent: deque[tuple[float, bool]] = deque(maxlen=self.window)
        self.accuracy = float("nan")
        self._csv = None
        self._writer: Any = None
        self._started = time.perf_counter()
        self._start_steps = 0
        self._last_report = 0.0

    def _on_training_start(self) -> None:
        self.returns = np.zeros(self.training_env.num_envs)
        self._csv = open(self.run_dir / "episodes.csv", "a", newline="")  # noqa: SIM115 (closed at training end)
        self._writer = csv.writer(self._csv)
        self._start_steps = self.num_timesteps
        self._started = time.perf_counter()
        if hasattr(self.model, "_episodes_at_learn_start"):
            # DRQN decays epsilon over episodes since its learn() began; a resumed run continues the schedule.
            self.model._episodes_at_learn_start = 0

    def _on_step(self) -> bool:
        rewards, dones, infos = self.locals["rewards"], self.locals["dones"], self.locals["infos"]
        self.returns += rewards
        accuracy = self.logger.name_to_value.get("train/accuracy")
        if accuracy is not None:
            self.accuracy = float(accuracy)
        epsilon = float(getattr(self.model, "exploration_rate", float("nan")))
        for i in np.flatnonzero(dones).tolist():
            if self.episodes >= self.total_episodes:
                break  # others ending on the budget's last step: not part of the run, which stops here
            info = infos[i]
            self.episodes += 1
            success = bool(info.get("is_success", False))
            self.recent.append((float(self.returns[i]), success))
            self._writer.writerow(
                [self.episodes, f"{self.returns[i]:.1f}", info.get("steps", ""), int(success),
                 info.get("collisions", ""), info.get("fruits_collected", ""), f"{epsilon:.4f}",
                 f"{self.accuracy:.4f}", self.num_timesteps]
            )  # fmt: skip
            self.returns[i] = 0.0
            if self.episodes % self.checkpoint_every == 0:
                self.checkpoint()
                self.report()
        if time.perf_counter() - self._last_report > 0.2:
            self.report()
        return self.episodes < self.total_episodes

    def report(self) -> None:
        """Send the current figures to ``on_progress``."""
        self._last_report = time.perf_counter()
        if self.on_progress is not None:
            self.on_progress(self.status())

    def _on_training_end(self) -> None:
        self.close()

    def close(self) -> None:
        """Close the episode log (SB3 skips ``on_training_end`` when learning is interrupted)."""
        if self._csv is not None:
            self._csv.close()
            self._csv = None

    def status(self) -> dict[str, Any]:
        """Progress figures over the last ``window`` episodes."""
        returns = [r for r, _ in self.recent]
        elapsed = max(1e-9, time.perf_counter() - self._started)
        return {
            "episodes": self.episodes,
            "total_episodes": self.total_episodes,
            "epsilon": float(getattr(self.model, "exploration_rate", float("nan"))),
            "mean": float(np.mean(returns)) if returns else float("nan"),
            "max": float(np.max(returns)) if returns else float("nan"),
            "min": float(np.min(returns)) if returns else float("nan"),
            "success": float(np.mean([s for _, s in self.recent])) if self.recent else float("nan"),
            "steps_per_s": (self.num_timesteps - self._start_steps) / elapsed,
        }

    def checkpoint(self) -> Path:
        """Save the model, the replay buffer and the counters; the newest checkpoint is the one ``--resume`` takes."""
        if self._csv is not None:
            self._csv.flush()
        # Written whole: a Ctrl-C meanwhile stops the run once the checkpoint is (it was lost inside the saving).
        with interrupts_deferred() as pressed:
            path = save_checkpoint(self.model, self.run_dir, self.episodes, self.validation)
        if pressed:
            raise KeyboardInterrupt
        return path


def save_checkpoint(
    model: BaseAlgorithm, run_dir: Path, episodes: int, validation: KeepBestOnValidation | None = None
) -> Path:
    """Write ``checkpoints/model_<episodes>.zip``, the replay buffer, the ``validation``'s choice so far (its kept
    weights and checks: ``validation_<episodes>.pt``) and, last and atomically, ``progress.json``."""
    folder = run_dir / CHECKPOINTS
    folder.mkdir(exist_ok=True)
    counted = model._episode_num
    model._episode_num = episodes
    path = folder / f"model_{episodes}.zip"
    try:
        model.save(path)
    finally:
        model._episode_num = counted
    buffer = None
    if isinstance(model, OffPolicyAlgorithm):
        buffer = folder / REPLAY_BUFFER
        partial = folder / (REPLAY_BUFFER + ".partial")
        model.save_replay_buffer(partial)
        partial.replace(buffer)
    progress = {"episodes": episodes, "timesteps": int(model.num_timesteps), "model": path.name}
    if validation is not None:
        state = folder / VALIDATION_STATE.format(episodes=episodes)
        partial = folder / (state.name + ".partial")
        torch.save(validation.state_dict(), partial)
        partial.replace(state)
        progress["validation"] = state.name
    partial = folder / (PROGRESS_FILE + ".partial")
    partial.write_text(json.dumps(progress, indent=2) + "\n")
    partial.replace(folder / PROGRESS_FILE)
    return path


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
        for path in _run_files(run_dir):  # a run, replaced with --force: check_run_dir refuses any other contents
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
            # The holder before us may have removed the file between our open and our lock: then ours is stale.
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
            lock.unlink(missing_ok=True)
    finally:
        handle.close()
        for folder in created:  # the run directory first, then its parents; rmdir removes only an empty one
            with contextlib.suppress(OSError):
                folder.rmdir()


def train(
    config: dict[str, Any],
    run_dir: Path,
    command: str,
    force: bool = False,
    resume: bool = False,
    on_progress: Callable[[dict[str, Any]], None] | None = None,
    on_evaluation: Callable[[str, int], None] | None = None,
) -> RunResult:
    """Train ``config["algo"]`` for ``config["episodes"]`` episodes in ``run_dir`` and evaluate it.

    With ``resume`` the run continues from the newest checkpoint in ``run_dir`` (its config as written
    there): counters, replay data and the episode log carry on.
    """
    torch.set_num_threads(1)
    with run_dir_lock(run_dir):
        if resume and end_pending(run_dir, config):
            return finish_run(config, run_dir, command, on_evaluation)
        return _train(config, run_dir, command, force, resume, on_progress, on_evaluation)


def _record_resume(config: dict[str, Any], run_dir: Path, command: str, episodes_done: int | None = None) -> None:
    """The resumed run's config (a longer --episodes is now its length) and command; with ``episodes_done``, the
    checkpoint the training continued from and its seed, which config.yaml does not hold."""
    (run_dir / "config.yaml").write_text(to_yaml(config))
    with open(run_dir / "command.txt", "a") as file:
        if episodes_done is not None:
            seed = continuation_seed(config, episodes_done)
            file.write(f"# continued from the checkpoint at {episodes_done} episodes, seeded {seed}\n")
        file.write(command + "\n")


def end_pending(run_dir: Path, config: dict[str, Any]) -> bool:
    """Whether the run in ``run_dir`` trained all its episodes but was stopped before its end was written: its
    evaluation (a Ctrl-C during it), or its model.zip and the rest (killed after its last checkpoint)."""
    progress = _read_progress(run_dir)
    if progress is None or progress["episodes"] < config["episodes"]:
        return False
    # model.zip is the end of this stretch of training, not of an earlier one that a longer --episodes extended.
    ended = saved_episodes(run_dir / "model.zip") == progress["episodes"]
    return not ended or not (run_dir / "evaluation.json").is_file()


def saved_episodes(model_path: Path) -> int | None:
    """The episode count a saved model was trained for (its ``_episode_num``), None if there is no readable one."""
    try:
        return int((saved_model_data(model_path) or {})["_episode_num"])
    except (KeyError, ValueError, TypeError):
        return None


def finish_run(
    config: dict[str, Any], run_dir: Path, command: str, on_evaluation: Callable[[str, int], None] | None = None
) -> RunResult:
    """Write what the end of a run that trained all its episodes did not (``end_pending``), training nothing: its
    model.zip, curves and validation record from its last checkpoint if it had not saved them, then its evaluation."""
    progress = _read_progress(run_dir)
    assert progress is not None
    if config["episodes"] < progress["episodes"]:
        raise UserError(
            f"{run_dir} has trained {progress['episodes']} episodes, more than --episodes {config['episodes']}; "
            "drop --episodes to write its evaluation, or pass a larger one to extend it"
        )
    episodes, timesteps = progress["episodes"], progress["timesteps"]
    ended_from_checkpoint = saved_episodes(run_dir / "model.zip") != episodes
    if ended_from_checkpoint:
        model, keep_best = _end_from_checkpoint(config, run_dir, progress)
        _record_resume(config, run_dir, command)
        with interrupts_deferred() as pressed:
            write_run_end(model, config, run_dir, keep_best)
        if pressed:
            return RunResult(run_dir, episodes, timesteps, 0.0, interrupted=True, evaluation=None, evaluated_only=True,
                             ended_from_checkpoint=True)  # fmt: skip
    else:
        model = load_model(run_dir / "model.zip", device=config["device"])
        _record_resume(config, run_dir, command)
    try:
        evaluation = evaluate_run(model, config, run_dir, on_evaluation)
    except KeyboardInterrupt:
        evaluation = None
    return RunResult(run_dir, episodes, timesteps, 0.0, interrupted=evaluation is None, evaluation=evaluation,
                     evaluated_only=True, ended_from_checkpoint=ended_from_checkpoint)  # fmt: skip


def _end_from_checkpoint(
    config: dict[str, Any], run_dir: Path, progress: dict[str, Any]
) -> tuple[BaseAlgorithm, KeepBestOnValidation | None]:
    """The model a run killed after its last checkpoint would have saved (the checkpoint's, with the weights its
    validation kept) and that validation's record."""
    keep_best = _load_validation(config, run_dir, progress)
    if keep_best is not None and progress["validation"] is None:
        raise UserError(
            f"{run_dir} trained all {progress['episodes']} of its episodes but stopped before it saved its model.zip "
            "(killed?), and its checkpoint is too old to hold the snapshot validation kept; pass --episodes N with "
            f"N > {progress['episodes']} to train on to a new end, or --force a new run"
        )
    model = load_model(_checkpoint_model(run_dir, progress), device=config["device"])
    if keep_best is not None:
        keep_best.end_stopped_training(model, progress["timesteps"])
    model._episode_num = progress["episodes"]
    return model, keep_best


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[list[int]]:
    """Hold off Ctrl-C (SIGINT) until the block ends; the list it yields says whether one came meanwhile.

    The end of a run writes files that a Ctrl-C halfway through would leave partial or missing (a model.zip
    without curves, a checkpoint cut short). Outside the main thread, where signals cannot be handled, it does
    nothing.
    """
    pressed: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield pressed
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(signum))
    try:
        yield pressed
    finally:
        signal.signal(signal.SIGINT, previous)


def _train(
    config: dict[str, Any],
    run_dir: Path,
    command: str,
    force: bool,
    resume: bool,
    on_progress: Callable[[dict[str, Any]], None] | None,
    on_evaluation: Callable[[str, int], None] | None,
) -> RunResult:
    algo, total = config["algo"], config["episodes"]
    wrapping = run_wrapping(config)
    if resume:
        model, progress = _resume(config, run_dir, wrapping)
        episodes_done = progress["episodes"]
        keep_best = _load_validation(config, run_dir, progress)
        _record_resume(config, run_dir, command, episodes_done)
    else:
        check_run_dir(run_dir, force)
        # Built before an old run is replaced: a config that cannot be built leaves that run as it was.
        venv = _make_venv(config, config["seed"], wrapping)
        model = build_algorithm(config, venv, config["seed"], tensorboard_log=str(run_dir / "tb"))
        prepare_run_dir(run_dir)
        (run_dir / "config.yaml").write_text(to_yaml(config))
        (run_dir / "command.txt").write_text(command + "\n")
        (run_dir / "episodes.csv").write_text(",".join(EPISODE_COLUMNS) + "\n")
        episodes_done = 0
        keep_best = KeepBestOnValidation.from_run_config(config) if config["validate_every"] else None
    if algo == "dqn":
        model.total_episodes = total

    monitor = EpisodeMonitor(total, episodes_done, run_dir, config["checkpoint_every"], on_progress, keep_best)
    # Validation first: a checkpoint due on the same step as a check then holds that check.
    callbacks: list[BaseCallback] = [monitor] if keep_best is None else [keep_best, monitor]
    # A step cap that never binds first: every episode ends within max_steps, and when the budget's last one
    # ends each other env may be up to max_steps into an episode of its own. The monitor stops at the budget.
    step_cap = (total - episodes_done + config["n_envs"]) * config["env"].get("max_steps", 200)
    learn_kwargs: dict[str, Any] = {"total_episodes": total} if algo == "drqn" else {}
    started, interrupted = time.perf_counter(), False
    try:
        model.learn(step_cap, callback=callbacks, reset_num_timesteps=not resume, tb_log_name=algo, **learn_kwargs)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        monitor.close()
    if not interrupted:
        monitor.report()
    seconds = time.perf_counter() - started
    finished = monitor.episodes >= total  # every episode trained (a Ctrl-C at the very end too)
    with interrupts_deferred() as pressed:
        # The checkpoint continues the run: its last weights, not the kept snapshot that model.zip holds.
        with keep_best.last_weights() if keep_best is not None else contextlib.nullcontext():
            save_checkpoint(model, run_dir, monitor.episodes, keep_best)
        model._episode_num = monitor.episodes
        if finished:
            write_run_end(model, config, run_dir, keep_best)
    interrupted = interrupted or bool(pressed)
    evaluation = None
    if finished and not interrupted:
        try:
            evaluation = evaluate_run(model, config, run_dir, on_evaluation)
        except KeyboardInterrupt:  # the model is saved: --resume writes the evaluation (finish_run)
            interrupted = True
    return RunResult(run_dir, monitor.episodes, int(model.num_timesteps), seconds, interrupted, evaluation)


def write_run_end(
    model: BaseAlgorithm, config: dict[str, Any], run_dir: Path, keep_best: KeepBestOnValidation | None
) -> None:
    """The finished run's validation record, curves and ``model.zip`` (written last and whole: it marks the end)."""
    for stale in ("evaluation.json", "evaluation.md"):  # of the shorter run a longer --episodes extended
        (run_dir / stale).unlink(missing_ok=True)
    if keep_best is not None:
        kept = {"kept_episodes": keep_best.best_episodes or 0, "metric": keep_best.metric,
                "max_collisions": keep_best.max_collisions}  # fmt: skip
        record = {**kept, "seed_start": VALIDATION_SEED_START, "checks": keep_best.history}
        (run_dir / "validation.json").write_text(json.dumps(record, indent=2) + "\n")
    algo = config["algo"]
    title = f"{algo} on {config['env_id']}"
    plot_curves(run_dir / "episodes.csv", run_dir / "curves.png", title, logs_accuracy=algo == "drqn")
    partial = run_dir / "model.partial.zip"
    model.save(partial)
    partial.replace(run_dir / "model.zip")


def _make_venv(config: dict[str, Any], seed: int, wrapping: dict[str, Any]) -> Any:
    """The run's ``n_envs`` training greenhouses, with a one-line error when memory cannot hold them."""
    try:
        return make_vec_env(config["n_envs"], seed=seed, env_kwargs=config["env"], **wrapping)
    except MemoryError:
        raise UserError(f"not enough memory for {config['n_envs']:,} greenhouses; lower --n-envs") from None


def run_wrapping(config: dict[str, Any]) -> dict[str, Any]:
    """``make_vec_env``'s wrapping for a run, from its config: frame stacking for dqn, the previous action and reward
    if asked (``evaluation.observation_wrapping`` reads the same back from a trained model's observation space)."""
    return {
        "frame_stack": config["frame_stack"] if config["algo"] == "dqn" else 1,
        "previous_action_reward": config["previous_action_reward"],
        "visit_targets": config["visit_targets"],
        "home_targets": config["home_targets"],
    }


def build_algorithm(config: dict[str, Any], venv: Any, seed: int, tensorboard_log: str | None = None) -> BaseAlgorithm:
    """A fresh ``config["algo"]`` model on ``venv`` from the config's section for it (``train`` and ``tune``)."""
    algo = config["algo"]
    kwargs = dict(config.get(algo) or {})
    policy = kwargs.pop("policy")
    if "learning_rate" in kwargs:
        kwargs["learning_rate"] = learning_rate(kwargs["learning_rate"])
    if isinstance(kwargs.get("train_freq"), list):  # YAML has no tuples: [4, episode] is SB3's (4, "episode")
        frequency = kwargs["train_freq"] = tuple(kwargs["train_freq"])
        if len(frequency) != 2 or isinstance(frequency[0], bool) or not isinstance(frequency[0], int):
            raise UserError(f"{algo}.train_freq must be a number of steps or [N, step] / [N, episode], got {frequency}")
        if frequency[1] not in ("step", "episode"):
            raise UserError(f"{algo}.train_freq counts step or episode, got {frequency[1]!r}")
        if frequency[1] == "episode" and venv.num_envs > 1:  # SB3's DQN finds out only in learn
            raise UserError(f"{algo}.train_freq counts episodes, which needs n_envs 1; count it in steps instead")
    if algo == "recurrent-ppo" and kwargs.get("normalize_advantage", True):
        rollout, batch = kwargs.get("n_steps", 128) * venv.num_envs, kwargs.get("batch_size", 128)
        if isinstance(rollout, int) and isinstance(batch, int) and batch > 0 and rollout % batch == 1:
            # The rollout's last minibatch would hold one step, whose advantage normalises to NaN.
            raise UserError(
                f"recurrent-ppo: n_steps x n_envs = {rollout} leaves a last minibatch of one step for batch_size "
                f"{batch} (its advantage normalises to NaN); choose a batch_size that divides it"
            )
    if algo == "drqn" and config["previous_action_reward"]:
        # The wrapper's one-hot action and reward go to the LSTM directly, as in R2D2.
        policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
        policy_kwargs.setdefault("lstm_only_inputs", extra_inputs(venv.action_space))
        kwargs["policy_kwargs"] = policy_kwargs
    if algo == "drqn" and config["visit_targets"]:
        kwargs.setdefault("auxiliary_targets", venv.n_targets)  # VecVisitTargets', under any wrapper above it
    try:
        check_arguments(kwargs, SB3_ARGUMENT_RANGES.get(algo, {}))
        return algorithm_class(algo)(
            policy, venv, seed=seed, device=config["device"], tensorboard_log=tensorboard_log, **kwargs
        )
    except (TypeError, ValueError, KeyError, AssertionError) as error:  # SB3 asserts some of its settings
        raise UserError(f"cannot build {algo} from the config's {algo} section: {error}") from None


def _read_progress(run_dir: Path) -> dict[str, Any] | None:
    """The newest checkpoint's counters (``progress.json``), None if there is no checkpoint; error if damaged."""
    path = run_dir / CHECKPOINTS / PROGRESS_FILE
    if not path.is_file():
        return None
    try:
        progress = json.loads(path.read_text())
        validation = progress.get("validation")  # checkpoints before it was kept have none
        progress = {"episodes": int(progress["episodes"]), "timesteps": int(progress["timesteps"]),
                    "model": str(progress["model"]), "validation": validation and str(validation)}  # fmt: skip
    except (ValueError, TypeError, KeyError, AttributeError, OSError) as error:
        raise UserError(
            f"the checkpoint record {path} is damaged ({type(error).__name__}); the run cannot be resumed from it: "
            "start a new run (--force replaces this one)"
        ) from None
    return progress


def _checkpoint_model(run_dir: Path, progress: dict[str, Any]) -> Path:
    """The model file of the checkpoint ``progress`` records, which must be there."""
    path = run_dir / CHECKPOINTS / progress["model"]
    if not path.is_file():
        raise UserError(
            f"the checkpoint's model {path} is missing; the run cannot go on from it: start a new run "
            "(--force replaces this one)"
        )
    return path


def _load_validation(config: dict[str, Any], run_dir: Path, progress: dict[str, Any]) -> KeepBestOnValidation | None:
    """The run's ``KeepBestOnValidation`` (None if it validates nothing), carrying on the choice its checkpoint kept."""
    if not config["validate_every"]:
        return None
    keep_best = KeepBestOnValidation.from_run_config(config, progress["episodes"])
    if progress["validation"] is None:  # an older checkpoint: the choice starts again among the snapshots to come
        return keep_best
    path = run_dir / CHECKPOINTS / progress["validation"]
    try:
        state = torch.load(path, map_location=get_device(config["device"]), weights_only=True)  # "auto" too
        keep_best.load_state_dict(state)
    except (OSError, RuntimeError, pickle.UnpicklingError, EOFError, KeyError, TypeError, ValueError) as error:
        raise UserError(
            f"the validation record {path} is damaged ({type(error).__name__}); the run cannot be resumed from "
            "it: start a new run (--force replaces this one)"
        ) from None
    return keep_best


def continuation_seed(config: dict[str, Any], episodes_done: int) -> int:
    """The seed of a run's continuation from a checkpoint at ``episodes_done`` episodes (its env state was not
    saved): past the ``n_envs`` seeds the run started with, and unique per checkpoint, so its envs never replay
    the run's first layouts; still far below the evaluation seeds."""
    return config["seed"] + config["n_envs"] + episodes_done


def _resume(config: dict[str, Any], run_dir: Path, wrapping: dict[str, Any]) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """The model of the run's newest checkpoint, with its replay data, on fresh training envs; and that checkpoint's
    record (``progress.json``)."""
    progress = _read_progress(run_dir)
    if progress is None:
        missing = run_dir / CHECKPOINTS / PROGRESS_FILE
        raise UserError(f"{run_dir} has no checkpoint to resume ({missing} is missing); start a new run instead")
    episodes_done = progress["episodes"]
    if episodes_done >= config["episodes"]:  # and its end was written (``end_pending``)
        raise UserError(
            f"{run_dir} has trained all {episodes_done} of its episodes; pass --episodes N with N > "
            f"{episodes_done} to extend it"
        )
    seed = continuation_seed(config, episodes_done)
    venv = _make_venv(config, seed, wrapping)
    model = load_model(_checkpoint_model(run_dir, progress), device=config["device"], env=venv)
    # SB3's load reseeds the env (and torch's and numpy's generators) with the run's seed, which would replay the
    # run's first layouts and exploration draws: the continuation takes its own seed instead.
    model.set_random_seed(seed)
    model.tensorboard_log = str(run_dir / "tb")
    model._episode_num = episodes_done
    buffer = run_dir / CHECKPOINTS / REPLAY_BUFFER
    if isinstance(model, OffPolicyAlgorithm) and buffer.is_file():
        try:
            model.load_replay_buffer(buffer)  # SB3's, or DRQN's for its sequence buffer
        except TypeError as error:  # DRQN's: a buffer of another kind
            raise UserError(f"{error}; delete it to resume with an empty one") from None
        except (pickle.PickleError, EOFError, ValueError, AttributeError, AssertionError) as error:
            raise UserError(
                f"the replay buffer {buffer} is damaged ({type(error).__name__}); delete it to resume with an empty "
                "one, or start a new run (--force replaces this one)"
            ) from None
    _truncate_episode_log(run_dir / "episodes.csv", episodes_done)
    return model, progress


def _truncate_episode_log(path: Path, episodes: int) -> None:
    """Drop episode rows logged after the checkpoint (their steps are replayed by the continuation)."""
    lines = path.read_text().splitlines(keepends=True) if path.is_file() else [",".join(EPISODE_COLUMNS) + "\n"]
    path.write_text("".join(lines[: episodes + 1]))


def evaluate_run(
    model: BaseAlgorithm,
    config: dict[str, Any],
    run_dir: Path | None = None,
    on_evaluation: Callable[[str, int], None] | None = None,
) -> dict[str, EvaluationResult]:
    """The model beside the frontier and oracle planners on the same held-out layouts; written to ``run_dir``."""
    episodes = config["eval_episodes"]
    frontier = FrontierPlanner(HarvestConfig.from_kwargs(**config["env"]))
    agents = {config["algo"]: model, "frontier": frontier, "oracle": OraclePlanner()}
    rows = {}
    for name, agent in agents.items():
        progress = (lambda n, name=name: on_evaluation(name, n)) if on_evaluation else None
        rows[name] = evaluate(agent, episodes, env_kwargs=config["env"], on_episodes=progress)
    if run_dir is not None:
        write_evaluation(rows, run_dir / "evaluation.json", run_dir / "evaluation.md", config["env_id"])
    return rows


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
