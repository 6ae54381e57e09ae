"""What the machine does to a run (issue 26): SIGTERM from a scheduler, a full disk, a directory made read-only.

Each ends in a checkpoint that ``--resume`` continues from, or in one line that names the cause and the remedy;
a failed checkpoint write leaves the previous checkpoint whole and no partial file. Faults are real where the
machine allows (a real SIGTERM to a real ``gh-harvest train``, a directory made immutable with ``chattr +i`` where
the tests run as root, whom ``chmod`` does not stop) and injected where it does not (ENOSPC at the write).
"""

from __future__ import annotations

import csv
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from cli_helpers import assert_one_line_error, run_cli
from tuning_helpers import TINY_TRIAL, run_tune, wait_for, write_tiny_config

import gh_harvest.run_dir
import gh_harvest.training
from gh_harvest.algorithms import load_model
from gh_harvest.drqn import DRQN
from gh_harvest.errors import UserError
from gh_harvest.stopping import Stopped, interrupts_deferred, stop_signals_interrupt
from tuning.cli import tune

TINY = ["--n-envs", "2", "--eval-episodes", "1", "--checkpoint-every", "2", "--no-progress"]
SMALL_DRQN = ["--set", "drqn.learning_starts=50", "--set", "drqn.batch_size=4", "--set", "drqn.buffer_size=2000"]


def checkpoint_episodes(run: Path) -> int:
    return json.loads((run / "checkpoints" / "progress.json").read_text())["episodes"]


def logged_episodes(run: Path) -> list[int]:
    with open(run / "episodes.csv", newline="") as file:
        return [int(row["episode"]) for row in csv.DictReader(file)]


def partial_files(run: Path) -> list[str]:
    return sorted(path.name for path in run.rglob("*") if ".partial" in path.name)


# --- 10. SIGTERM (and SIGHUP) stop a run as Ctrl-C does -------------------------------------------------------------


def test_sigterm_checkpoints_a_real_training_and_resume_continues_it(capsys, tmp_path):
    # What a batch scheduler or `docker stop` sends: it ended train with exit 143 and no checkpoint.
    run = tmp_path / "run"
    command = [sys.executable, "-m", "gh_harvest.cli", "train", "--run-dir", str(run), "--episodes", "500", *TINY]
    command[command.index("--checkpoint-every") + 1] = "1000"  # no checkpoint but the one SIGTERM writes
    worker = subprocess.Popen([*command, *SMALL_DRQN], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # The episode log is written at checkpoints; TensorBoard's events file appears when learning starts.
        wait_for(lambda: any((run / "tb").rglob("events.out.tfevents.*")), timeout=180, what="the training to start")
        threading.Event().wait(10)  # some episodes: a few hundred steps each, a thousand steps a second
        worker.send_signal(signal.SIGTERM)
        _, err = worker.communicate(timeout=120)
    finally:
        if worker.poll() is None:
            worker.kill()
            worker.communicate()
    assert worker.returncode == 128 + signal.SIGTERM, err
    assert "stopped by SIGTERM after" in err and f"gh-harvest train --resume {run}" in err and "Traceback" not in err
    done = checkpoint_episodes(run)
    assert done >= 1 and logged_episodes(run) == list(range(1, done + 1))
    assert partial_files(run) == [] and load_model(run / "checkpoints" / f"model_{done}.zip").num_timesteps > 0
    code, _, err = run_cli(capsys, "train", "--resume", run, "--episodes", done + 2, "--no-progress")
    assert code == 0, err
    assert checkpoint_episodes(run) == done + 2 and logged_episodes(run) == list(range(1, done + 3))


def test_sigterm_while_a_checkpoint_is_written_stops_the_run_after_it(capsys, tmp_path, monkeypatch):
    save_checkpoint = gh_harvest.training.save_checkpoint

    def terminated_while_saving(model, run_dir, episodes, *args):
        if episodes == 2:
            os.kill(os.getpid(), signal.SIGTERM)  # held off by the checkpoint's write, then taken as a stop
        return save_checkpoint(model, run_dir, episodes, *args)

    monkeypatch.setattr(gh_harvest.training, "save_checkpoint", terminated_while_saving)
    run = tmp_path / "run"
    code, _, err = run_cli(capsys, "train", "--algo", "dqn", "--run-dir", run, "--episodes", "6", *TINY)
    assert code == 143 and "stopped by SIGTERM after 2 episodes" in " ".join(err.split()), err
    assert checkpoint_episodes(run) == 2 and partial_files(run) == []


def test_stop_signals_raise_stopped_but_an_ignored_one_stays_ignored():
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        with stop_signals_interrupt():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            with pytest.raises(Stopped) as stopped:
                os.kill(os.getpid(), signal.SIGTERM)
                threading.Event().wait(5)  # the handler runs in the main thread, between bytecodes
            assert stopped.value.signum == signal.SIGTERM and isinstance(stopped.value, KeyboardInterrupt)
            with interrupts_deferred() as pressed:
                os.kill(os.getpid(), signal.SIGTERM)
                threading.Event().wait(0.1)
            assert pressed == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGHUP, previous)


# --- 11. a full disk, a directory made read-only ------------------------------------------------------------------


def full_disk_at(call: int, write_bytes: int = 1_000_000) -> Callable:
    """A ``DRQN.save_replay_buffer`` that fails as a full disk does on its ``call``-th call, after writing some."""
    real, calls = DRQN.save_replay_buffer, []

    def save(self, path):
        calls.append(path)
        if len(calls) == call:
            Path(path).write_bytes(b"\0" * write_bytes)  # what got out before the disk filled (7.6 MB in issue 26)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(self, path)

    return save


def test_a_full_disk_at_a_checkpoint_leaves_the_previous_one_whole_and_says_how_to_go_on(capsys, tmp_path, monkeypatch):
    run = tmp_path / "run"
    monkeypatch.setattr(DRQN, "save_replay_buffer", full_disk_at(call=2))  # the checkpoint at 4 episodes
    result = run_cli(capsys, "train", "--run-dir", run, "--episodes", "6", *TINY, *SMALL_DRQN)
    assert_one_line_error(result, "No space left on device", f"free space on the disk of {run}",
                          f"continue from its checkpoint at 2 episodes: gh-harvest train --resume {run}")  # fmt: skip
    assert checkpoint_episodes(run) == 2 and partial_files(run) == []
    assert sorted(p.name for p in (run / "checkpoints").glob("model_*")) == ["model_2.zip"]
    assert load_model(run / "checkpoints" / "model_2.zip")._episode_num == 2
    monkeypatch.undo()  # space freed
    code, _, err = run_cli(capsys, "train", "--resume", run, "--no-progress")
    assert code == 0, err
    assert checkpoint_episodes(run) == 6 and logged_episodes(run) == list(range(1, 7)) and (run / "model.zip").is_file()


def test_a_disk_too_full_for_a_checkpoint_is_refused_before_training(capsys, tmp_path, monkeypatch):
    # Resumed with the disk still full, the run failed in TensorBoard's writer thread, a traceback.
    run = tmp_path / "run"
    assert run_cli(capsys, "train", "--run-dir", run, "--episodes", "2", *TINY, *SMALL_DRQN)[0] == 0
    log = (run / "episodes.csv").read_bytes()
    real = shutil.disk_usage
    monkeypatch.setattr(gh_harvest.run_dir.shutil, "disk_usage", lambda path: real(path)._replace(free=5000))
    result = run_cli(capsys, "train", "--resume", run, "--episodes", "4", "--no-progress")
    assert_one_line_error(result, f"the disk of {run} has 5 kB free, and a checkpoint of this run takes about",
                          "free space there or choose a --run-dir on another disk")  # fmt: skip
    assert (run / "episodes.csv").read_bytes() == log and checkpoint_episodes(run) == 2
    result = run_cli(capsys, "train", "--run-dir", tmp_path / "new", "--episodes", "2", *TINY, *SMALL_DRQN)
    assert_one_line_error(result, "has 5 kB free")
    assert not (tmp_path / "new").exists()  # refused before anything was written


@pytest.fixture
def read_only() -> Iterator[Callable[[Path], None]]:
    """``read_only(path)`` makes a directory unwritable for real, for root too (``chattr +i``; ``chmod`` for
    others); undone after the test. Skips where neither is possible."""
    made: list[Path] = []
    chattr = shutil.which("chattr")
    root = os.geteuid() == 0

    def make(path: Path) -> None:
        if not root:
            path.chmod(0o555)
        elif chattr is None or subprocess.run([chattr, "+i", str(path)], capture_output=True).returncode != 0:
            pytest.skip("cannot make a directory read-only for root here (no chattr +i)")
        made.append(path)

    yield make
    for path in made:
        if root:
            subprocess.run([chattr, "-i", str(path)], check=True)
        else:
            path.chmod(0o755)


def test_a_checkpoints_folder_made_read_only_mid_run_is_one_line_and_the_run_resumes(
    capsys, tmp_path, monkeypatch, read_only
):
    probe = tmp_path / "probe"
    probe.mkdir()
    read_only(probe)  # skips here, before training, where it cannot be done
    save_checkpoint = gh_harvest.training.save_checkpoint

    def made_read_only(model, run_dir, episodes, *args):
        if episodes == 4:
            read_only(run_dir / "checkpoints")
        return save_checkpoint(model, run_dir, episodes, *args)

    monkeypatch.setattr(gh_harvest.training, "save_checkpoint", made_read_only)
    run = tmp_path / "run"
    result = run_cli(capsys, "train", "--run-dir", run, "--episodes", "6", *TINY, *SMALL_DRQN)
    assert_one_line_error(result, f"cannot write {run / 'checkpoints'}", f"make {run} and what it holds writable",
                          f"continue from its checkpoint at 2 episodes: gh-harvest train --resume {run}")  # fmt: skip
    assert checkpoint_episodes(run) == 2 and partial_files(run) == []


def test_a_tensorboard_write_that_fails_is_raised_in_the_main_thread_without_a_thread_traceback(tmp_path, capfd):
    from tensorboard.summary.writer.record_writer import RecordWriter
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(tmp_path))
    real = RecordWriter.write
    RecordWriter.write = lambda self, data: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left on device"))
    try:
        with gh_harvest.training._writer_thread_errors_raised_in_main():
            writer.add_scalar("loss", 1.0, 0)
            with pytest.raises(OSError, match="No space left on device"):
                writer.flush()
    finally:
        RecordWriter.write = real
    assert "Traceback" not in capfd.readouterr().err


def test_tune_with_its_out_made_read_only_mid_study_is_one_line_and_resumes(tmp_path, monkeypatch, read_only):
    # Three chained tracebacks, Optuna's "AssertionError: Should not reach." among them.
    import tuning.run

    probe = tmp_path / "probe"
    probe.mkdir()
    read_only(probe)
    out, config = tmp_path / "out", write_tiny_config(tmp_path)
    print_trial = tuning.run._print_trial

    def then_read_only(study, trial):
        print_trial(study, trial)
        read_only(out)  # after the first trial: the next one's start, or its end, cannot be written

    monkeypatch.setattr(tuning.run, "_print_trial", then_read_only)
    with pytest.raises(UserError) as error:
        tune(out=out, config=config, n_trials=3, episodes=12, eval_episodes=8, n_evals=2, pruner="none")
    message = str(error.value)
    assert "\n" not in message and f"make {out} writable again, then run the same command to resume" in message
    subprocess.run(["chattr", "-i", str(out)] if os.geteuid() == 0 else ["chmod", "755", str(out)], check=True)
    again = run_tune("--config", config, "--out", out, "--n-trials", "1", *TINY_TRIAL, "--pruner", "none")
    assert again.returncode == 0, again.stderr
    assert "1 finished trial(s)" in again.stderr and "Traceback" not in again.stderr
