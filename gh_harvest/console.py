"""The console the command line reports on (stderr), and ``say`` for its messages."""

from __future__ import annotations

from rich.console import Console

console = Console(stderr=True)


def say(message: str) -> None:
    """Print ``message`` on stderr as one line whatever the terminal's width (a command in it stays copyable), and
    as written: a path holding ``[...]`` is not read as rich markup."""
    console.print(message, soft_wrap=True, markup=False, highlight=False)
