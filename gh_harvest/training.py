"""Training runs: train ``config["algo"]`` for N episodes in a run directory, resume it, end it, evaluate it.

The run directory's files and checkpoints are ``gh_harvest.run_dir``'s; the algorithms and their building from a
config, ``gh_harvest.algorithms``'.
"""

from __future__ import annotations

import contextlib
import csv
import json
import pickle
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import get_device

from gh_harvest.algorithms import (
    build_algorithm,
    check_greenhouses_memory,
    check_run_memory,
    config_memory,
    load_model,
    run_wrapping,
    saved_episodes,
)
from gh_harvest.callbacks import KeepBestOnValidation
from gh_harvest.config import REWARD_FIELDS, HarvestConfig
from gh_harvest.curriculum import train_curriculum
from gh_harvest.curves import plot_curves
from gh_harvest.errors import UserError
from gh_harvest.evaluation import evaluate
from gh_harvest.evaluation_report import EvaluationResult, write_evaluation
from gh_harvest.machine import machine_line
from gh_harvest.make import make_vec_env
from gh_harvest.planners import FrontierPlanner, OraclePlanner
from gh_harvest.run_config import changed_settings
from gh_harvest.run_dir import (
    CHECKPOINTS,
    EPISODE_COLUMNS,
    PROGRESS_FILE,
    REPLAY_BUFFER,
    TRAINED_CONFIG,
    check_free_space,
    check_run_dir,
    checkpoint_model,
    prepare_run_dir,
    read_progress,
    read_trained_config,
    run_dir_lock,
    save_checkpoint,
    truncate_episode_log,
    write_failure,
    write_trained_config,
)
from gh_harvest.seeds import VALIDATION_SEED_START
from gh_harvest.stopping import interrupts_deferred, raise_deferred, signal_of
from gh_harvest.yaml_files import to_yaml


@dataclass
class RunResult:
    """What a finished (or stopped) run left behind.

    ``evaluated_only``: a resume that trained nothing and wrote the evaluation of a run stopped during it;
    ``ended_from_checkpoint``: before that, it wrote the end files of a run killed before writing them.
    """

    run_dir: Path
    episodes: int
    timesteps: int
    seconds: float
    interrupted: bool
    evaluation: dict[str, EvaluationResult] | None
    evaluated_only: bool = False
    goal_met: bool = False  # stopped at its validation_goal
    stop_signal: int = signal.SIGINT  # SIGINT, SIGTERM or SIGHUP, when interrupted
    ended_from_checkpoint: bool = False


class EpisodeMonitor(BaseCallback):
    """Counts finished episodes, stops at the budget, logs each episode, checkpoints, and reports progress.

    SB3 counts off-policy episodes only after the callback and never counts on-policy ones, so this
    callback keeps the run's own count and writes it to ``model._episode_num`` when saving. With
    ``task_rewards`` (a run paid ``training_rewards``), an episode's logged return is recounted at those rewards
    from its steps, collisions, fruits and success: the log shows the task's return, not the learner's pay.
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
        task_rewards: dict[str, float] | None = None,
    ):
        super().__init__()
        self.validation = validation  # checkpointed with the model
        self.task_rewards = task_rewards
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

    def _on_step(self) -> bool:
        rewards, dones, infos = self.locals["rewards"], self.locals["dones"], self.locals["infos"]
        self.returns += rewards
        accuracy = self.logger.name_to_value.get("train/accuracy")
        if accuracy is not None:
            self.accuracy = float(accuracy)
        epsilon = float(getattr(self.model, "exploration_rate", float("nan")))
        for i in np.flatnonzero(dones).tolist():
            if self.episodes >= self.total_episodes:
                break  # others ending on this step: past the budget
            info = infos[i]
            self.episodes += 1
            success = bool(info.get("is_success", False))
            if self.task_rewards is not None:
                self.returns[i] = task_return(info, self.task_rewards)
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
        # A Ctrl-C waits for a whole checkpoint.
        with interrupts_deferred() as pressed:
            path = save_checkpoint(self.model, self.run_dir, self.episodes, self.validation)
        raise_deferred(pressed)
        return path


def task_return(info: dict[str, Any], rewards: dict[str, float]) -> float:
    """An episode's return at ``rewards`` (``REWARD_FIELDS``), from its end info: the world pays every step its move,
    each collision, fruit and the delivery, and nothing else."""
    return (
        rewards["reward_move"] * info["steps"]
        + rewards["reward_collision"] * info["collisions"]
        + rewards["reward_fruit"] * info["fruits_collected"]
        + rewards["reward_goal"] * bool(info["is_success"])
    )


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
    try:
        with run_dir_lock(run_dir), _writer_thread_errors_raised_in_main():
            if resume:
                check_trained_config(config, run_dir)
            if resume and end_pending(run_dir, config):
                return finish_run(config, run_dir, command, on_evaluation)
            return _train(config, run_dir, command, force, resume, on_progress, on_evaluation)
    except OSError as error:  # the machine refused a write: a full disk, a directory made read-only
        raise UserError(write_failure(error, run_dir)) from None


@contextlib.contextmanager
def _writer_thread_errors_raised_in_main() -> Iterator[None]:
    """Keep TensorBoard's writer thread from printing a traceback when its write fails (a full disk): the writer
    raises the same error in the main thread at its next write, where ``train`` reports it in one line."""
    previous = threading.excepthook

    def hook(args: threading.ExceptHookArgs) -> None:
        if not (isinstance(args.exc_value, OSError) and type(args.thread).__name__ == "_AsyncWriterThread"):
            previous(args)

    threading.excepthook = hook
    try:
        yield
    finally:
        threading.excepthook = previous


def check_trained_config(config: dict[str, Any], run_dir: Path) -> None:
    """Refuse to resume the run in ``run_dir`` with a config that differs from the one its checkpoints were trained
    with, but in what a resume may change (``RESUMABLE_KEYS``): its model would keep its network while the
    continuation trained on another greenhouse, and config.yaml would describe neither."""
    trained = read_trained_config(run_dir)
    changed = [] if trained is None else changed_settings(trained, config)  # None: a run from before it was kept
    if changed:
        shown = "; ".join(changed[:4]) + (f"; and {len(changed) - 4} more" if len(changed) > 4 else "")
        raise UserError(
            f"the config of {run_dir} no longer matches the one its checkpoints were trained with "
            f"({run_dir / CHECKPOINTS / TRAINED_CONFIG}): {shown}; undo the edit to resume it, or train a new run "
            f"with it: gh-harvest train --config {run_dir / 'config.yaml'} --run-dir NEW"
        )


def _record_resume(config: dict[str, Any], run_dir: Path, command: str, episodes_done: int | None = None) -> None:
    """The resumed run's config (a longer --episodes is now its length) and command; with ``episodes_done``, the
    checkpoint the training continued from and its seed, which config.yaml does not hold."""
    (run_dir / "config.yaml").write_text(to_yaml(config))
    if read_trained_config(run_dir) is None:  # a run from before it was kept: checked from this resume on
        write_trained_config(run_dir, config)
    with open(run_dir / "command.txt", "a") as file:
        if episodes_done is not None:
            seed = continuation_seed(config, episodes_done)
            file.write(f"# continued from the checkpoint at {episodes_done} episodes, seeded {seed}\n")
        file.write(_command_record(command))


def _command_record(command: str) -> str:
    """``command``'s lines in command.txt: the machine it runs on (a comment; it decides the arithmetic), then it."""
    return f"# on {machine_line()}\n{command}\n"


def end_pending(run_dir: Path, config: dict[str, Any]) -> bool:
    """Whether the run in ``run_dir`` trained all its episodes but was stopped before its end was written: its
    evaluation (a Ctrl-C during it), or its model.zip and the rest (killed after its last checkpoint)."""
    progress = read_progress(run_dir)
    if progress is None or (progress["episodes"] < config["episodes"] and not progress["goal_met"]):
        return False
    # Not the model.zip of a shorter run that --episodes extended.
    ended = saved_episodes(run_dir / "model.zip") == progress["episodes"]
    return not ended or not (run_dir / "evaluation.json").is_file()


def finish_run(
    config: dict[str, Any], run_dir: Path, command: str, on_evaluation: Callable[[str, int], None] | None = None
) -> RunResult:
    """Write what the end of a run that trained all its episodes did not (``end_pending``), training nothing: its
    model.zip, curves and validation record from its last checkpoint if it had not saved them, then its evaluation."""
    progress = read_progress(run_dir)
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
                             ended_from_checkpoint=True, stop_signal=pressed[0])  # fmt: skip
    else:
        model = load_model(run_dir / "model.zip", device=config["device"])
        _record_resume(config, run_dir, command)
    stop_signal = signal.SIGINT
    try:
        evaluation = evaluate_run(model, config, run_dir, on_evaluation)
    except KeyboardInterrupt as error:
        evaluation, stop_signal = None, signal_of(error)
    return RunResult(run_dir, episodes, timesteps, 0.0, interrupted=evaluation is None, evaluation=evaluation,
                     evaluated_only=True, ended_from_checkpoint=ended_from_checkpoint,
                     stop_signal=stop_signal)  # fmt: skip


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
    model = load_model(checkpoint_model(run_dir, progress), device=config["device"])
    if keep_best is not None:
        keep_best.end_stopped_training(model, progress["timesteps"])
    model._episode_num = progress["episodes"]
    return model, keep_best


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
        # Built before the old run goes: a bad config leaves it whole.
        venv = _make_venv(config, config["seed"], wrapping)
        model = build_algorithm(config, venv, config["seed"], tensorboard_log=str(run_dir / "tb"))
        check_free_space(run_dir, _checkpoint_bytes(config, model), "a checkpoint of this run")
        prepare_run_dir(run_dir)
        (run_dir / "config.yaml").write_text(to_yaml(config))
        write_trained_config(run_dir, config)
        (run_dir / "command.txt").write_text(_command_record(command))
        (run_dir / "episodes.csv").write_text(",".join(EPISODE_COLUMNS) + "\n")
        episodes_done = 0
        keep_best = KeepBestOnValidation.from_run_config(config) if config["validate_every"] else None
    if algo == "dqn":
        model.total_episodes = total

    task_rewards = {name: config["env"][name] for name in REWARD_FIELDS} if config["training_rewards"] else None
    monitor = EpisodeMonitor(
        total, episodes_done, run_dir, config["checkpoint_every"], on_progress, keep_best, task_rewards
    )
    # Validation first: a checkpoint on its step holds the check.
    callbacks: list[BaseCallback] = [monitor] if keep_best is None else [keep_best, monitor]
    # Never binds: episodes end within max_steps; the monitor stops.
    step_cap = (total - episodes_done + config["n_envs"]) * config["env"].get("max_steps", 200)
    # A resumed DRQN schedule counts the episodes done.
    learn_kwargs: dict[str, Any] = {"total_episodes": total - episodes_done} if algo == "drqn" else {}
    started, interrupted, stop_signal = time.perf_counter(), False, signal.SIGINT
    curriculum_steps = _start_from_curriculum(model, config) if config["curriculum"] and not resume else 0
    try:
        model.learn(step_cap, callback=callbacks, reset_num_timesteps=not resume, tb_log_name=algo, **learn_kwargs)
    except KeyboardInterrupt as error:  # Ctrl-C, or SIGTERM / SIGHUP under stopping.stop_signals_interrupt
        interrupted, stop_signal = True, signal_of(error)
    finally:
        monitor.close()
    if not interrupted:
        monitor.report()
    seconds = time.perf_counter() - started
    goal_met = keep_best is not None and keep_best.goal_met_at is not None
    finished = monitor.episodes >= total or goal_met  # a Ctrl-C at the very end too
    with interrupts_deferred() as pressed:
        # The last weights, not model.zip's kept snapshot.
        with keep_best.last_weights() if keep_best is not None else contextlib.nullcontext():
            save_checkpoint(model, run_dir, monitor.episodes, keep_best)
        model._episode_num = monitor.episodes
        if finished:
            write_run_end(model, config, run_dir, keep_best)
            write_training_record(run_dir, monitor.episodes, int(model.num_timesteps), seconds, keep_best,
                                  curriculum_steps)  # fmt: skip
    if pressed and not interrupted:
        interrupted, stop_signal = True, pressed[0]
    evaluation = None
    if finished and not interrupted:
        try:
            evaluation = evaluate_run(model, config, run_dir, on_evaluation)
        except KeyboardInterrupt as error:  # the model is saved: --resume writes the evaluation (finish_run)
            interrupted, stop_signal = True, signal_of(error)
    return RunResult(run_dir, monitor.episodes, int(model.num_timesteps), seconds, interrupted, evaluation,
                     goal_met=goal_met, stop_signal=stop_signal)  # fmt: skip


def _start_from_curriculum(model: BaseAlgorithm, config: dict[str, Any]) -> int:
    """Train the run's curriculum and start ``model`` from its last stage's weights; the stages' env steps."""
    try:
        weights, timesteps = train_curriculum(config, config["seed"])
    except KeyboardInterrupt:
        raise UserError(
            "stopped during the run's curriculum, before its first checkpoint: nothing to resume; train it again "
            "with --force"
        ) from None
    assert weights is not None
    model.policy.load_state_dict(weights)
    return timesteps


def write_training_record(
    run_dir: Path,
    episodes: int,
    timesteps: int,
    seconds: float,
    keep_best: KeepBestOnValidation | None,
    curriculum_timesteps: int = 0,
) -> None:
    """``training.json``: how long this stretch of training took (validation and any curriculum included), and how
    it stopped."""
    record = {
        "episodes": episodes,
        "timesteps": timesteps,
        "seconds": round(seconds, 2),
        "goal_met_at_episodes": None if keep_best is None else keep_best.goal_met_at,
        "validation_seconds": None if keep_best is None else round(keep_best.seconds, 2),
        "machine": machine_line(),
    }
    if curriculum_timesteps:
        record["curriculum_timesteps"] = curriculum_timesteps  # besides timesteps, the run's own
    (run_dir / "training.json").write_text(json.dumps(record, indent=2) + "\n")


def _checkpoint_bytes(config: dict[str, Any], model: BaseAlgorithm) -> int:
    """About what a checkpoint of ``model`` writes: its replay buffer, full, and its weights and optimiser state
    (Adam's two moments), twice (the checkpoint's model and the run's model.zip)."""
    weights = sum(p.numel() * p.element_size() for p in model.policy.parameters())
    replay = config_memory(config, model.get_env()).parts.get("replay buffer", (0, ""))[0]
    return replay + 2 * 3 * weights


def write_run_end(
    model: BaseAlgorithm, config: dict[str, Any], run_dir: Path, keep_best: KeepBestOnValidation | None
) -> None:
    """The finished run's validation record, curves and ``model.zip`` (written last and whole: it marks the end)."""
    for stale in ("evaluation.json", "evaluation.md"):  # of a shorter run, now extended
        (run_dir / stale).unlink(missing_ok=True)
    if keep_best is not None:
        kept = {"kept_episodes": keep_best.best_episodes or 0, "metric": keep_best.metric,
                "max_collisions": keep_best.max_collisions}  # fmt: skip
        record = {**kept, "seed_start": VALIDATION_SEED_START, "checks": keep_best.history}
        if keep_best.frontier_return is not None:
            record["frontier_mean_return"] = keep_best.frontier_return
        (run_dir / "validation.json").write_text(json.dumps(record, indent=2) + "\n")
    algo = config["algo"]
    title = f"{algo} on {config['env_id']}"
    plot_curves(run_dir / "episodes.csv", run_dir / "curves.png", title, logs_accuracy=algo == "drqn")
    partial = run_dir / "model.partial.zip"
    model.save(partial)
    partial.replace(run_dir / "model.zip")


def _make_venv(config: dict[str, Any], seed: int, wrapping: dict[str, Any]) -> Any:
    """The run's ``n_envs`` training greenhouses, with a one-line error when memory cannot hold them."""
    check_greenhouses_memory(config)
    try:
        return make_vec_env(config["n_envs"], seed=seed, env_kwargs=config["env"], **wrapping)
    except MemoryError:
        raise UserError(f"not enough memory for {config['n_envs']:,} greenhouses; lower --n-envs") from None


def _load_validation(config: dict[str, Any], run_dir: Path, progress: dict[str, Any]) -> KeepBestOnValidation | None:
    """The run's ``KeepBestOnValidation`` (None if it validates nothing), carrying on the choice its checkpoint kept."""
    if not config["validate_every"]:
        return None
    keep_best = KeepBestOnValidation.from_run_config(config, progress["episodes"])
    if progress["validation"] is None:  # older checkpoint: choose anew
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
    progress = read_progress(run_dir)
    if progress is None:
        missing = run_dir / CHECKPOINTS / PROGRESS_FILE
        raise UserError(f"{run_dir} has no checkpoint to resume ({missing} is missing); start a new run instead")
    episodes_done = progress["episodes"]
    if progress["goal_met"]:  # and its end written (end_pending)
        raise UserError(
            f"{run_dir} stopped at its validation_goal after {episodes_done} episodes; to train on, start a new run "
            "with a stricter validation_goal (or none)"
        )
    if episodes_done >= config["episodes"]:  # and its end written (end_pending)
        raise UserError(
            f"{run_dir} has trained all {episodes_done} of its episodes; pass --episodes N with N > "
            f"{episodes_done} to extend it"
        )
    seed = continuation_seed(config, episodes_done)
    venv = _make_venv(config, seed, wrapping)
    check_run_memory(config, venv)  # the replay buffer it reads back is in memory whole
    model = load_model(checkpoint_model(run_dir, progress), device=config["device"], env=venv)
    check_free_space(run_dir, _checkpoint_bytes(config, model), "a checkpoint of this run")  # before it writes
    # SB3's load reseeds with the run's seed; continue on our own.
    model.set_random_seed(seed)
    model.tensorboard_log = str(run_dir / "tb")
    model._episode_num = episodes_done
    buffer = run_dir / CHECKPOINTS / REPLAY_BUFFER
    if isinstance(model, OffPolicyAlgorithm) and buffer.is_file():
        try:
            model.load_replay_buffer(buffer)
        except TypeError as error:  # DRQN's, for a buffer of another kind
            raise UserError(f"{error}; delete it to resume with an empty one") from None
        except (pickle.PickleError, EOFError, ValueError, AttributeError, AssertionError) as error:
            raise UserError(
                f"the replay buffer {buffer} is damaged ({type(error).__name__}); delete it to resume with an empty "
                "one, or start a new run (--force replaces this one)"
            ) from None
    truncate_episode_log(run_dir / "episodes.csv", episodes_done)
    return model, progress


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
