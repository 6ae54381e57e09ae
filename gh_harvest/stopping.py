"""Stopping a command cleanly: the signals that stop it as Ctrl-C does, and holding them off while files are written.

Python turns SIGINT (Ctrl-C) into ``KeyboardInterrupt``, which ``train`` and ``tune`` catch to save their work;
SIGTERM (what ``kill``, ``docker stop`` and batch schedulers send) and SIGHUP (a closed terminal) would end the
process on the spot. ``stop_signals_interrupt`` makes them raise ``Stopped``, a ``KeyboardInterrupt``, instead.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

# The signals that stop a command with its work saved; SIGKILL cannot be caught, so a run loses what it trained
# since its last checkpoint then.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Stopped(KeyboardInterrupt):
    """A stop signal other than SIGINT, raised where Ctrl-C raises ``KeyboardInterrupt``; ``signum`` is the signal."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def signal_of(error: BaseException | None) -> int:
    """The signal that raised ``error`` (a ``Stopped``); SIGINT for a plain ``KeyboardInterrupt``."""
    return getattr(error, "signum", signal.SIGINT)


def exit_status(signum: int) -> int:
    """The exit status of a command stopped by ``signum``, as a shell reports a process it ended (130 for SIGINT)."""
    return 128 + signum


def _raise_stopped(signum: int, frame: Any) -> None:
    raise Stopped(signum)


@contextlib.contextmanager
def stop_signals_interrupt() -> Iterator[None]:
    """While the block runs, SIGTERM and SIGHUP raise ``Stopped`` in the main thread, as SIGINT raises
    ``KeyboardInterrupt``. A signal the process ignores stays ignored (``nohup`` keeps a run through SIGHUP), and
    one with a handler of its own keeps it; outside the main thread this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}
    for signum in STOP_SIGNALS[1:]:
        if signal.getsignal(signum) is signal.SIG_DFL:
            previous[signum] = signal.signal(signum, _raise_stopped)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[list[int]]:
    """Hold off the stop signals (``STOP_SIGNALS``) until the block ends; the list it yields holds those that came.

    The end of a run writes files that a stop halfway through would leave partial or missing (a model.zip without
    curves, a checkpoint cut short). A signal the process ignores stays ignored; outside the main thread, where
    signals cannot be handled, this does nothing.
    """
    pressed: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield pressed
        return
    previous = {}
    for signum in STOP_SIGNALS:
        if signal.getsignal(signum) is not signal.SIG_IGN:
            previous[signum] = signal.signal(signum, lambda signum, frame: pressed.append(signum))
    try:
        yield pressed
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def raise_deferred(pressed: list[int]) -> None:
    """Raise, once the files are written, the stop that ``interrupts_deferred`` held off (its first signal)."""
    if pressed:
        raise KeyboardInterrupt if pressed[0] == signal.SIGINT else Stopped(pressed[0])
