"""Where a study lives: a JournalStorage file on one machine, or a database (RDBStorage) across machines.

A worker that dies leaves its trial RUNNING. On a database, heartbeats find such a trial: Optuna
marks it FAIL once its worker has been silent for the grace period, and a
``RetryHeartbeatStaleTrialCallback`` enqueues its parameters again. A journal file has no
heartbeats, so each trial records its worker (host, pid, process start time) and a worker that
starts on the same host fails and re-enqueues the trials of local workers that no longer exist.
"""

from __future__ import annotations

import contextlib
import fcntl
import importlib.util
import json
import os
import shlex
import socket
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import optuna
from optuna.exceptions import UpdateFinishedTrialError
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.storages.journal import JournalFileBackend, JournalFileSymlinkLock, JournalStorage
from optuna.trial import TrialState

from gh_harvest.errors import UserError

JOURNAL_NAME = "study.journal"
WORKER_ATTR = "worker"
RETRY_ATTR = "retry_of"
BASE_TRIAL_ATTR = "base_config"
TABLE_I_TRIAL_ATTR = "table_i"  # the paper's rewards and schedule on the base recipe
FAIL_REASON_ATTR = "fail_reason"
# Every journal line's start (_write_log puts op_code first).
JOURNAL_RECORD_START = b'{"op_code":'
LOCK_FILE_SUFFIX = ".lock"  # JournalFileSymlinkLock's symlink


def is_database_url(storage: str | None) -> bool:
    """Whether ``--storage`` names a database (``postgresql://...``, ``sqlite:///...``) rather than a journal file."""
    return storage is not None and "://" in storage


def journal_path(storage: str | None, out: Path) -> Path | None:
    """The journal file of ``--storage`` (``None``: ``OUT/study.journal``); ``None`` for a database URL."""
    if is_database_url(storage):
        return None
    return Path(storage) if storage else out / JOURNAL_NAME


def storage_label(storage: str | None, out: Path) -> str:
    """A study's storage in messages and records: a journal's absolute path, or a database URL with its password
    hidden (and an SQLite file's path absolute: ``sqlite:///x.db`` is another file from another folder)."""
    if is_database_url(storage):
        return redacted_url(_absolute_sqlite(storage))  # type: ignore[arg-type]
    return os.path.abspath(journal_path(storage, out))  # type: ignore[arg-type]


def _absolute_sqlite(url: str) -> str:
    """``sqlite:///relative.db`` with the path made absolute (``sqlite:////abs/relative.db``); other URLs as given."""
    scheme, _, rest = url.partition("://")
    if not scheme.startswith("sqlite") or not rest.startswith("/") or rest.startswith("//") or rest == "/":
        return url  # another database, or already absolute
    path, query_mark, query = rest[1:].partition("?")
    return f"{scheme}:///{os.path.abspath(path)}{query_mark}{query}"


def _without_password(url: str) -> str:
    """A database URL as a study's identity: the same server and database whether a password is given, hidden
    (``***``, as records hold it) or read from PGPASSWORD / ``.pgpass``."""
    return redacted_url(_absolute_sqlite(url), mask="")


def recorded_storage(storage: str | None, out: Path) -> str:
    """How ``tune.yaml`` names the storage: ``study.journal`` for ``--out``'s own (it moves with the folder), else
    ``storage_label``."""
    return JOURNAL_NAME if storage is None else storage_label(storage, out)


def is_recorded_storage(recorded: str, storage: str | None, out: Path) -> bool:
    """Whether ``--storage`` (``None``: ``--out``'s own journal) is the storage a ``tune.yaml`` recorded.

    Journals are compared as files (a relative path in a record from before paths were absolute is taken from the
    working directory; ``study.journal`` alone is ``--out``'s own), databases by their URL without the password
    (an SQLite path made absolute, a relative one in an older record from the working directory).
    """
    if is_database_url(recorded):
        return is_database_url(storage) and _without_password(storage) == _without_password(recorded)  # type: ignore[arg-type]
    own = out / JOURNAL_NAME
    if storage is None and Path(recorded).name == JOURNAL_NAME and own.is_file():
        # Older records held its path, which a move changes.
        return True
    path = own if recorded == JOURNAL_NAME else Path(recorded)
    return not is_database_url(storage) and os.path.realpath(path) == os.path.realpath(storage_label(storage, out))


def open_storage(storage: str | None, out: Path, heartbeat_interval: int = 60) -> Any:
    """The Optuna storage for ``--storage``: a journal file (default ``OUT/study.journal``) or an RDBStorage URL."""
    path = journal_path(storage, out)
    if path is not None:
        if path.exists() and not path.is_file():
            raise UserError(f"--storage {path} is not a journal file; give a file path or a database URL")
        # Absolute: a relative symlink lock would point nowhere.
        journal = os.path.abspath(path)
        # Before check_journal waits on it, maybe for good.
        _check_lock(Path(journal + LOCK_FILE_SUFFIX))
        if path.is_file():
            if storage:
                check_journal(path, f"--storage {path}", "give a new file, a study journal or a database URL")
            else:
                check_journal(path, f"{path} (the journal of --out {out})", "move it away or choose another --out")
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(journal))
    return _open_database(storage, heartbeat_interval)


def _check_lock(lock: Path) -> None:
    """Refuse a journal lock that points to nothing: Optuna takes a stale lock over once it is 30 s old, but reads
    its age through the link, so one that dangles (relative, from a gh-harvest before locks were absolute, or a
    killed worker's once its study folder was moved) would keep every worker waiting for good."""
    if lock.is_symlink() and not lock.exists():
        raise UserError(
            f"the journal's lock {lock} points to nothing ({os.readlink(lock)}), so no worker can release it: "
            f"if no gh-harvest tune older than this one is running on the study, rm {shlex.quote(str(lock))} and rerun"
        )


def check_journal(path: Path, label: str, other_file_remedy: str) -> None:
    """Raise ``UserError`` unless the file ``path`` is empty (a new journal) or an Optuna journal of whole records.

    Called before Optuna opens it: Optuna appends to whatever the file holds and fails only when it reads it back
    (a notes file got a record appended, then a JSONDecodeError), and glues the next record to a cut-off last one
    (a worker killed while writing it), losing both. Nothing is written to the file; ``label`` names it in the
    messages, and ``other_file_remedy`` says what to do when it is not a journal at all.
    """
    data = _read_journal(path, label)
    if not data:
        return  # a new JournalFileBackend's file
    if not data.startswith(JOURNAL_RECORD_START) or (b"\n" in data and not _is_record(data.split(b"\n", 1)[0])):
        raise UserError(
            f"{label} is not an Optuna journal (a study file of gh-harvest tune) and is left as it is; "
            f"{other_file_remedy}"
        )
    if not data.endswith(b"\n"):
        # Optuna skips a partial last line: a live writer holds the lock.
        lock = JournalFileSymlinkLock(os.path.abspath(path))  # as open_storage names it
        try:
            lock.acquire()
        except OSError as error:
            raise UserError(f"cannot lock {label}: {error.strerror}; check the permissions of its folder") from None
        try:
            data = _read_journal(path, label)
        finally:
            lock.release()
    *lines, tail = data.split(b"\n")  # as Optuna reads it: records end in \n
    offset = 0
    for number, line in enumerate(lines, start=1):
        if not _is_record(line):
            raise UserError(
                f"{label} is damaged at line {number} (not a journal record); restore it from a backup, or keep "
                f"a copy and cut it there with truncate -s {offset} {shlex.quote(str(path))} (the records before line "
                f"{number} stay)"
            )
        offset += len(line) + 1
    if tail:
        raise UserError(
            f"{label} ends in a cut-off record (a worker stopped while writing it); keep a copy, remove that "
            f"line with truncate -s {offset} {shlex.quote(str(path))} and rerun"
        )


def _read_journal(path: Path, label: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as error:
        raise UserError(f"cannot read {label}: {error.strerror}") from None


def _is_record(line: bytes) -> bool:
    """Whether ``line`` is a journal record: a JSON object with an integer op_code and a worker_id."""
    try:
        record = json.loads(line)
    except ValueError:  # UnicodeDecodeError too
        return False
    return (
        isinstance(record, dict) and isinstance(record.get("op_code"), int) and isinstance(record.get("worker_id"), str)
    )


def _open_database(storage: str, heartbeat_interval: int, attempts: int = 5) -> optuna.storages.RDBStorage:
    from sqlalchemy.exc import IntegrityError, ProgrammingError

    url = with_installed_driver(storage)
    for attempt in range(attempts):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # heartbeats work
                return optuna.storages.RDBStorage(
                    url,
                    heartbeat_interval=heartbeat_interval,
                    grace_period=2 * heartbeat_interval,
                    heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=3),
                    engine_kwargs={"pool_pre_ping": True},
                )
        except ImportError:
            raise UserError(
                f"--storage {redacted_url(storage)} needs a database driver that is not installed; "
                "for PostgreSQL: pip install 'gh-harvest[postgres]'"
            ) from None
        except (IntegrityError, ProgrammingError):
            # Workers race to create the tables; the loser retries.
            if attempt == attempts - 1:
                raise
            time.sleep(0.5 * (attempt + 1))
        except Exception as error:  # SQLAlchemy's errors vary
            first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise UserError(
                f"cannot open --storage {redacted_url(storage)}: {first_line}; check the URL and that the server is up"
            ) from None
    raise AssertionError("unreachable")


def with_installed_driver(url: str) -> str:
    """``postgresql://`` with the psycopg2 driver when psycopg 3 (SQLAlchemy 2.1's default) is not installed.

    The ``postgres`` extra installs psycopg2-binary; an explicit ``postgresql+driver://`` is kept as given.
    """
    scheme, sep, rest = url.partition("://")
    if scheme not in ("postgresql", "postgres"):
        return url
    if importlib.util.find_spec("psycopg") is None and importlib.util.find_spec("psycopg2") is not None:
        return f"postgresql+psycopg2{sep}{rest}"
    return url


def redacted_url(url: str, mask: str = ":***") -> str:
    """The URL with its password replaced by ``mask`` (for messages and records; ``""`` drops it, to compare)."""
    scheme, sep, rest = url.partition("://")
    credentials, at, host = rest.rpartition("@")
    if not at or ":" not in credentials:
        return url
    return f"{scheme}{sep}{credentials.split(':', 1)[0]}{mask}@{host}"


def worker_id() -> str:
    """This process as ``host:pid:start``; the start time tells a live process from a later one reusing its pid."""
    return f"{socket.gethostname()}:{os.getpid()}:{_process_start(os.getpid())}"


def _process_start(pid: int) -> str:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return "?"
    return stat.rsplit(")", 1)[1].split()[19]  # field 22, starttime


def is_dead_local_worker(worker: str) -> bool:
    """Whether ``worker`` (from ``worker_id``) ran on this host and that process no longer exists."""
    host, _, rest = worker.partition(":")
    pid_text, _, start = rest.partition(":")
    if host != socket.gethostname() or not pid_text.isdigit():
        return False
    pid = int(pid_text)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return start not in ("?", _process_start(pid))


@contextlib.contextmanager
def local_lock(path: Path) -> Iterator[None]:
    """An exclusive lock between the workers of one machine (file ``path``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def retry_dead_local_workers(study: Any) -> list[int]:
    """Fail the RUNNING trials of dead workers of this host and enqueue their parameters again.

    Returns the numbers of the trials retried. Call it under ``local_lock`` so that two workers
    starting together do not both retry one trial.
    """
    retried = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = trial.user_attrs.get(WORKER_ATTR)
        if not worker or not is_dead_local_worker(worker):
            continue
        try:
            study._storage.set_trial_user_attr(trial._trial_id, FAIL_REASON_ATTR, f"worker {worker} died")
            if not study._storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL):
                continue
        except UpdateFinishedTrialError:
            continue
        enqueue_retry(study, trial)
        retried.append(trial.number)
    return retried


def enqueue_retry(study: Any, trial: Any) -> None:
    """Queue the parameters of an unfinished trial again, marked as its retry (and as the base trial if it was)."""
    kept = {key: trial.user_attrs[key] for key in (BASE_TRIAL_ATTR, TABLE_I_TRIAL_ATTR) if key in trial.user_attrs}
    study.enqueue_trial(trial.params, user_attrs={RETRY_ATTR: trial.number} | kept)
