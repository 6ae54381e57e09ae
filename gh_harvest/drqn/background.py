"""``BackgroundLearner``: one job at a time on a second thread, so gradient steps overlap the env steps."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any


class BackgroundLearner:
    """Runs ``submit``'s job on its own thread; ``wait`` returns its result (or raises its error).

    torch releases the GIL inside its kernels, so a job of gradient steps runs beside the collection loop
    on the other core. One job is pending at most: ``submit`` waits for the previous one first.
    """

    def __init__(self) -> None:
        self._pool: ThreadPoolExecutor | None = None
        self._pending: Future | None = None

    @property
    def busy(self) -> bool:
        """Whether a job was submitted and not yet waited for."""
        return self._pending is not None

    def submit(self, job: Callable[..., Any], *args: Any) -> Any:
        """Start ``job(*args)`` on the thread; returns the previous job's result (None if there was none)."""
        previous = self.wait()
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="drqn-learner")
        self._pending = self._pool.submit(job, *args)
        return previous

    def wait(self) -> Any:
        """The pending job's result once it is done (None if none is pending)."""
        pending, self._pending = self._pending, None
        return None if pending is None else pending.result()

    def close(self) -> None:
        """Wait for the pending job and stop the thread."""
        try:
            self.wait()
        finally:
            if self._pool is not None:
                self._pool.shutdown()
                self._pool = None

    def __getstate__(self) -> dict[str, Any]:
        return {"_pool": None, "_pending": None}  # a copy (deepcopy, pickle) starts idle
