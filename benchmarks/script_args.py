"""What the benchmark scripts share: argparse types for counts, one-line user errors, and the run's provenance.

A rerun of a benchmark checks a published figure, so a bad option is refused before any long work starts (one
line on stderr, exit status 2), and every output names the command and the commit that made it.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import shlex
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import ParamSpec

from gh_harvest.config import ConfigError
from gh_harvest.errors import UserError
from gh_harvest.layout import LayoutError
from gh_harvest.machine import describe_machine, machine_line

P = ParamSpec("P")
ROOT = Path(__file__).resolve().parents[1]
# What train_paper.py writes for one --out (OUT + suffix): a run named by any of them is that --out.
RUN_SUFFIXES = (".zip", ".json", ".snapshots.pt")


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be {minimum} or more, got {value}")
        return value

    return parse


positive_int = at_least(1)
non_negative_int = at_least(0)


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be more than 0, got {value:g}")
    return value


def non_negative_float(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    value = _finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value:g}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def user_errors_exit_2(main: Callable[P, int]) -> Callable[P, int]:
    """Wrap a script's ``main``: a ``UserError``, ``ConfigError`` or ``LayoutError`` prints ``error: <message>``
    on stderr and returns 2, as ``gh-harvest`` does, instead of a traceback."""

    @functools.wraps(main)
    def wrapped(*args: P.args, **kwargs: P.kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except (UserError, ConfigError, LayoutError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 2

    return wrapped


def git_commit() -> str:
    """The current commit, with ``-dirty`` if tracked files changed."""
    run = lambda *cmd: subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True).stdout.strip()  # noqa: E731
    commit = run("git", "rev-parse", "HEAD") or "unknown"
    return commit + ("-dirty" if run("git", "status", "--porcelain", "--untracked-files=no") else "")


def command_line(script: str, argv: Sequence[str] | None = None) -> str:
    """The command that ran ``script`` (its ``__file__``): this process's own, or for ``main(argv)`` called in
    process, the command that runs the same."""
    words = sys.argv if argv is None else [str(Path(script).resolve().relative_to(ROOT)), *argv]
    return shlex.join([Path(sys.executable).name, *words])


def provenance(script: str, argv: Sequence[str] | None = None) -> dict[str, object]:
    """What a record of this run needs to be rerun and judged: the command, the commit, the machine's load, and the
    machine (its CPU and library versions decide the arithmetic)."""
    return {
        "command": command_line(script, argv),
        "git_commit": git_commit(),
        "load_average": os.getloadavg()[0],
        "cores": os.cpu_count(),
        "machine": describe_machine(),
    }


def header_line(script: str, argv: Sequence[str] | None = None, **settings: object) -> str:
    """The ``# ...`` head of a text table: the command, the commit, the load and ``settings`` (seeds and such), then
    a line on the machine (its CPU and library versions decide the arithmetic)."""
    made = provenance(script, argv)
    parts = [f"command: {made['command']}", f"commit: {made['git_commit']}"]
    parts += [f"{key.replace('_', ' ')}: {value}" for key, value in settings.items()]
    parts.append(f"load average (1 min): {made['load_average']:.2f} on {made['cores']} cores")
    return "# " + "; ".join(parts) + f"\n# machine: {machine_line(made['machine'])}"  # type: ignore[arg-type]
