"""Shared by the ``test_tuning*`` files: a tiny base config and ``gh-harvest tune`` worker processes."""

from __future__ import annotations

import contextlib
import io
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from wsgiref.util import setup_testing_defaults

import optuna
from optuna.trial import TrialState

# A greenhouse and a network small enough that a 12-episode trial takes a second or two.
TINY_CONFIG = """\
env: {max_steps: 50}
n_envs: 4
drqn:
  learning_starts: 100
  batch_size: 4
  seq_len: 20
  burn_in: 4
  buffer_size: 5000
  policy_kwargs: {lstm_hidden_size: 32, net_arch: [16]}
"""
TINY_TRIAL = ["--episodes", "12", "--eval-episodes", "8", "--n-evals", "2"]


def write_tiny_config(directory: Path, extra: str = "") -> Path:
    """The tiny base config (plus ``extra`` YAML lines under ``drqn:``) as a file in ``directory``."""
    path = directory / "tiny.yaml"
    path.write_text(TINY_CONFIG + extra)
    return path


def tune_command(*args: str | Path) -> list[str]:
    """The ``gh-harvest tune`` command line, run through the console script's ``main``."""
    return [sys.executable, "-m", "gh_harvest.cli", "tune", *map(str, args)]


def run_tune(*args: str | Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run one worker to the end."""
    return subprocess.run(tune_command(*args), capture_output=True, text=True, timeout=timeout)


def _sigint_as_in_a_terminal() -> None:
    # A shell without job control starts `cmd &` with SIGINT ignored, and Python keeps an ignored SIGINT (no
    # KeyboardInterrupt): a test run launched that way would give its workers a Ctrl-C they never see.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_tune(*args: str | Path) -> subprocess.Popen:
    """Start one worker in the background, taking Ctrl-C (SIGINT) as one started from a terminal does."""
    return subprocess.Popen(
        tune_command(*args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_sigint_as_in_a_terminal,
    )


@contextlib.contextmanager
def workers(*commands: list[str | Path]) -> Iterator[list[subprocess.Popen]]:
    """Start a worker per argument list; any still running when the block ends (a failed test) is killed."""
    started = [start_tune(*args) for args in commands]
    try:
        yield started
    finally:
        for worker in started:
            if worker.poll() is None:
                worker.kill()
                worker.communicate()


@contextlib.contextmanager
def paused(process: subprocess.Popen) -> Iterator[None]:
    """``process`` stopped (SIGSTOP), every thread of it, for the block; continued (SIGCONT) after it.

    What the study shows while the process is stopped stays true until the block ends, so a signal sent
    in the block lands in the state that was read.
    """
    process.send_signal(signal.SIGSTOP)
    try:
        # SIGSTOP takes effect when each thread next enters the kernel, not when kill() returns.
        wait_for(lambda: _stopped(process.pid), timeout=10, what=f"process {process.pid} to stop", every=0.01)
        yield
    finally:
        process.send_signal(signal.SIGCONT)


def _stopped(pid: int) -> bool:
    """Whether every thread of process ``pid`` is stopped (or gone)."""
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            state = (task / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:  # a thread that has just ended
            continue
        if state not in "TtZX":
            return False
    return True


def load_study(storage: object, name: str = "drqn") -> optuna.Study:
    return optuna.load_study(study_name=name, storage=storage)


def wait_for(condition, timeout: float = 60.0, what: str = "condition", every: float = 0.2) -> None:
    """Poll ``condition()`` every ``every`` seconds until it is true; fail the test after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def trials_in(study_getter, *states: TrialState) -> list:
    """The trials of the study in ``states`` (an empty list while the study does not exist yet)."""
    try:
        return study_getter().get_trials(deepcopy=False, states=states)
    except KeyError:
        return []


def dashboard_get(app, path: str) -> tuple[str, bytes]:
    """GET ``path`` from an optuna-dashboard WSGI app: (status line, body)."""
    environ = {"PATH_INFO": path, "REQUEST_METHOD": "GET", "wsgi.input": io.BytesIO(), "wsgi.errors": io.StringIO()}
    setup_testing_defaults(environ)
    captured = {}
    body = b"".join(app(environ, lambda status, headers, exc_info=None: captured.setdefault("status", status)))
    return captured["status"], body
