"""Several ``gh-harvest tune`` processes on one journal file: sharing a study, resuming after a kill or Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
from collections import Counter

import pytest
from optuna.storages.journal import JournalFileBackend, JournalStorage
from optuna.trial import TrialState
from tuning_helpers import (
    TINY_TRIAL,
    load_study,
    paused,
    run_tune,
    start_tune,
    trials_in,
    wait_for,
    workers,
    write_tiny_config,
)

# Pruning is tested in test_tuning.py; here every trial runs to the end, so the counts are exact.
UNPRUNED = ["--pruner", "none"]
LONGER_TRIAL = ["--episodes", "24", "--eval-episodes", "8", "--n-evals", "2", *UNPRUNED]


def _study(out):
    return load_study(JournalStorage(JournalFileBackend(str(out / "study.journal"))))


def _params_key(trial) -> str:
    return json.dumps(trial.params, sort_keys=True)


def test_two_workers_share_one_journal_study(tmp_path):
    config, out = write_tiny_config(tmp_path), tmp_path / "out"
    # Two trials each: whichever worker takes the base trial 0 samples once, the other twice, so both sample.
    command = ["--config", config, "--out", out, "--n-trials", "2", *TINY_TRIAL, *UNPRUNED]
    with workers(command, command) as started:
        for worker in started:
            _, stderr = worker.communicate(timeout=120)
            assert worker.returncode == 0, stderr
    trials = _study(out).get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 4
    assert sum(bool(t.user_attrs.get("base_config")) for t in trials) == 1  # trial 0 enqueued once
    # Both workers start from the same --seed: one seed per worker would repeat the first draw.
    sampled = [t for t in trials if not t.user_attrs.get("base_config")]
    assert len({_params_key(t) for t in sampled}) == 3
    assert sorted(Counter(t.user_attrs["worker"] for t in trials).values()) == [2, 2]  # both processes ran trials
    log = (out / "commands.txt").read_text()
    assert log.count("created:") == 1 and log.count("joined:") == 1 and log.count("--n-trials 2") == 2


def _interrupt_during_a_trial(tmp_path, how: signal.Signals):
    """Start a worker, stop it with ``how`` while trial >= 1 runs; return (config, out, finished, stopped, process,
    its stderr)."""
    config, out = write_tiny_config(tmp_path), tmp_path / "out"
    journal = out / "study.journal"

    def training() -> bool:
        # In the objective: the trial's config is recorded and its metrics (the objective's last write) are not.
        # A signal after that could land in Optuna's tell, outside the trial, or once the trial has finished.
        return any(
            "config" in t.user_attrs and "metrics" not in t.user_attrs
            for t in trials_in(lambda: _study(out), TrialState.RUNNING)
        )

    # More trials than it will run: a trial missed on a loaded machine leaves others to catch.
    with workers(["--config", config, "--out", out, "--n-trials", "6", *LONGER_TRIAL]) as (worker,):

        def signalled() -> bool:
            assert worker.poll() is None, f"the worker ended before a trial was caught: {worker.communicate()[1]}"
            if not journal.exists():
                return False
            with paused(worker):
                # Read with the worker stopped, so a trial seen training is still training when the signal lands
                # (SIGINT is delivered as the worker continues). Not while it holds the journal's lock file:
                # killed, it would leave the file behind, and the resume would wait out Optuna's 30 s for it.
                if os.path.lexists(f"{journal}.lock"):
                    return False
                if not (trials_in(lambda: _study(out), TrialState.COMPLETE) and training()):
                    return False
                worker.send_signal(how)
                return True

        wait_for(signalled, what="a finished trial and one training")
        _, stderr = worker.communicate(timeout=60)
    study = _study(out)
    finished = {t.number: (t.params, t.value) for t in study.get_trials(states=(TrialState.COMPLETE,))}
    stopped_trials = [t for t in study.get_trials() if t.state in (TrialState.RUNNING, TrialState.FAIL)]
    states = [(t.number, t.state.name, sorted(t.user_attrs)) for t in study.get_trials()]
    assert len(stopped_trials) == 1, f"trials {states}; worker exit {worker.returncode}; stderr: {stderr}"
    (stopped,) = stopped_trials
    return config, out, finished, stopped, worker, stderr


def _resume_and_check(config, out, finished, stopped, reason: str) -> None:
    result = run_tune("--config", config, "--out", out, "--n-trials", "1", *LONGER_TRIAL)
    assert result.returncode == 0, result.stderr
    study = _study(out)
    trials = study.get_trials()
    assert trials[stopped.number].state == TrialState.FAIL
    assert reason in trials[stopped.number].user_attrs["fail_reason"]
    (retry,) = [t for t in trials if t.user_attrs.get("retry_of") == stopped.number]
    assert retry.state == TrialState.COMPLETE and retry.params == stopped.params
    for number, (params, value) in finished.items():  # nothing finished is lost or changed
        assert (trials[number].params, trials[number].value) == (params, value)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(complete) == len(finished) + 1
    assert len({_params_key(t) for t in complete}) == len(complete)  # nor repeated


def test_a_killed_worker_s_trial_is_retried_and_nothing_finished_is_lost(tmp_path):
    config, out, finished, stopped, worker, stderr = _interrupt_during_a_trial(tmp_path, signal.SIGKILL)
    assert worker.returncode == -signal.SIGKILL and stopped.state == TrialState.RUNNING, stderr
    _resume_and_check(config, out, finished, stopped, "died")


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGTERM])  # Ctrl-C, or a scheduler's stop (issue 26)
def test_ctrl_c_queues_the_interrupted_trial_again(tmp_path, how):
    config, out, finished, stopped, worker, stderr = _interrupt_during_a_trial(tmp_path, how)
    assert worker.returncode == 128 + how, stderr  # CI once saw exit 1 here: the worker's traceback says why
    assert stopped.state == TrialState.FAIL
    assert (out / "report.md").exists()  # the results so far were written on the way out
    _resume_and_check(config, out, finished, stopped, "interrupted")


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads the worker's signal mask from /proc")
def test_a_worker_takes_ctrl_c_even_when_the_test_run_was_started_ignoring_it(tmp_path):
    # A shell without job control starts `cmd &` with SIGINT ignored; Python keeps that, and the Ctrl-C tests
    # above then signalled workers that never saw it (CI's flake). start_tune gives its workers SIGINT's default.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        worker = start_tune("--config", write_tiny_config(tmp_path), "--out", tmp_path / "out", "--n-trials", "1")
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        status = open(f"/proc/{worker.pid}/status").read()  # noqa: SIM115 (read while the worker imports)
        ignored = int(next(line for line in status.splitlines() if line.startswith("SigIgn:")).split()[1], 16)
        assert not ignored & (1 << (signal.SIGINT - 1)), "the worker inherited an ignored SIGINT"
    finally:
        worker.kill()
        worker.communicate()
