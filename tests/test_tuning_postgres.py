"""``gh-harvest tune --storage postgresql://...``: workers on a real PostgreSQL server, heartbeats retrying a dead one.

The server comes from ``.ci/postgres.sh`` (``eval "$(.ci/postgres.sh)"`` exports ``GH_HARVEST_POSTGRES_URL``).
Without the variable these tests skip, except under ``CI=true``, where a missing server is a failure.
"""

from __future__ import annotations

import json
import os
import signal
import time
import uuid

import optuna
import pytest
from optuna.trial import TrialState
from tuning_helpers import (
    TINY_TRIAL,
    dashboard_get,
    paused,
    run_tune,
    trials_in,
    wait_for,
    workers,
    write_tiny_config,
)

from tuning.storage import with_installed_driver

HEARTBEAT = ["--heartbeat", "1", "--pruner", "none"]
URL = os.environ.get("GH_HARVEST_POSTGRES_URL", "")


@pytest.fixture(autouse=True)
def postgres_server() -> None:
    """Skip without a server, but under CI=true a missing server fails: CI must run these tests."""
    if URL:
        return
    message = 'GH_HARVEST_POSTGRES_URL is unset; eval "$(.ci/postgres.sh)" starts a server and sets it'
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true: {message}")
    pytest.skip(message)


@pytest.fixture
def study_name() -> str:
    return f"test-{uuid.uuid4().hex[:12]}"


def _study(name: str) -> optuna.Study:
    return optuna.load_study(study_name=name, storage=with_installed_driver(URL))


def test_two_workers_share_one_postgres_study(tmp_path, study_name):
    config = write_tiny_config(tmp_path)
    shared = ["--config", config, "--storage", URL, "--study-name", study_name, "--n-trials", "1", *TINY_TRIAL]
    with workers(*[[*shared, *HEARTBEAT, "--out", tmp_path / f"machine{i}"] for i in range(2)]) as started:
        for worker in started:
            _, stderr = worker.communicate(timeout=120)
            assert worker.returncode == 0, stderr
    trials = _study(study_name).get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 2
    assert sum(bool(t.user_attrs.get("base_config")) for t in trials) == 1
    assert len({t.user_attrs["worker"] for t in trials}) == 2
    from optuna_dashboard import wsgi

    status, body = dashboard_get(wsgi(with_installed_driver(URL)), "/api/studies")
    assert status.startswith("200") and study_name in [s["study_name"] for s in json.loads(body)["study_summaries"]]
    for i in range(2):  # each machine writes the shared study's report
        assert "## All trials" in (tmp_path / f"machine{i}" / "report.md").read_text()


def test_heartbeats_retry_the_trial_of_a_killed_worker(tmp_path, study_name):
    config = write_tiny_config(tmp_path)
    args = ["--config", config, "--storage", URL, "--study-name", study_name, *TINY_TRIAL, *HEARTBEAT]
    with workers([*args, "--out", tmp_path / "a", "--n-trials", "3"]) as (worker,):

        def killed_while_training() -> bool:
            # Read and kill with the worker stopped: unpaused, the trial seen training could finish and the next
            # one be killed halfway through drawing its parameters (CI once saw that: the retry drew the rest).
            with paused(worker):
                training = [
                    t
                    for t in trials_in(lambda: _study(study_name), TrialState.RUNNING)
                    if "config" in t.user_attrs and "metrics" not in t.user_attrs
                ]
                if not (trials_in(lambda: _study(study_name), TrialState.COMPLETE) and training):
                    return False
                worker.send_signal(signal.SIGKILL)
                return True

        wait_for(killed_while_training, what="a finished trial and one training")
        worker.communicate(timeout=30)
    (dead,) = _study(study_name).get_trials(states=(TrialState.RUNNING,))
    finished = {t.number: t.value for t in _study(study_name).get_trials(states=(TrialState.COMPLETE,))}
    time.sleep(2.5)  # past the grace period (twice the heartbeat interval)

    result = run_tune(*args, "--out", tmp_path / "b", "--n-trials", "1")
    assert result.returncode == 0, result.stderr
    trials = _study(study_name).get_trials()
    assert trials[dead.number].state == TrialState.FAIL
    (retry,) = [t for t in trials if t.system_attrs.get("failed_trial") == dead.number]
    assert retry.state == TrialState.COMPLETE and retry.params == dead.params
    assert {n: trials[n].value for n in finished} == finished
