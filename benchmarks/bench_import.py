"""Import time: wall seconds to import a module (or run ``gh-harvest --help``) in a fresh interpreter.

Each row starts a new Python process ``--repeats`` times and reports the median and the fastest, and whether torch
came with the import. ``--baseline REV`` times the same rows on the code of another commit (``git archive``'d into a
temporary directory, first on the path), interleaved with this checkout's, and the ratio.

    python benchmarks/bench_import.py [--repeats 7] [--baseline REV]
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from script_args import ROOT, header_line, positive_int, user_errors_exit_2

from gh_harvest.errors import UserError

ROWS = {
    "python (no import)": "pass",
    "import gymnasium": "import gymnasium",
    "import gh_harvest": "import gh_harvest",
    "import gh_harvest.world": "import gh_harvest.world",
    "gh-harvest --help": "from gh_harvest.cli import main\ntry: main(['--help'])\nexcept SystemExit: pass",
}
TORCH_CHECK = "\nimport sys; print('torch' in sys.modules, file=sys.stderr)"


def time_once(code: str, source: Path) -> tuple[float, bool]:
    """Seconds to run ``code`` in a fresh interpreter with ``source`` first on the path, and whether torch loaded."""
    env = {**os.environ, "PYTHONPATH": str(source)}
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", code + TORCH_CHECK], cwd=source, env=env, capture_output=True, text=True
    )
    seconds = time.perf_counter() - start
    if done.returncode != 0 or not done.stderr.strip():
        raise UserError(f"{code!r} failed in {source}: {done.stderr.strip().splitlines()[-1:]}")
    return seconds, done.stderr.strip().splitlines()[-1] == "True"


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print the table; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=positive_int, default=7, help="fresh interpreters per row (>= 1)")
    parser.add_argument("--baseline", metavar="REV", help="a git commit whose code to time beside this checkout's")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as unpacked:
        sources = {"this checkout": ROOT}
        if args.baseline is not None:
            sources["baseline"] = unpack(args.baseline, Path(unpacked))
        baseline = f"{args.baseline} ({git_commit_of(args.baseline)})" if args.baseline else None
        print(header_line(__file__, argv, repeats=args.repeats, baseline=baseline), flush=True)
        table(sources, args.repeats)
    return 0


def git_commit_of(revision: str) -> str:
    """The full commit id of ``revision``, or a one-line error if this repository has none such."""
    done = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"{revision}^{{commit}}"], cwd=ROOT,
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        raise UserError(f"--baseline {revision!r} is no commit of this repository; give a commit id or a branch")
    return done.stdout.strip()


def unpack(revision: str, directory: Path) -> Path:
    """The tracked files of ``revision`` under ``directory`` (``git archive``)."""
    archive = subprocess.run(["git", "archive", git_commit_of(revision)], cwd=ROOT, capture_output=True, check=True)
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        safe = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}  # Python >= 3.11.4 has filters
        tar.extractall(directory, **safe)
    return directory


def table(sources: dict[str, Path], repeats: int) -> None:
    """Print one row per entry of ``ROWS``: each source's median and fastest time, torch loaded, the ratio."""
    header = f"{'row':26s}" + "".join(f" {name + ' median (min) s':>30s} {'torch':>6s}" for name in sources)
    print(header + (f" {'baseline / this':>16s}" if "baseline" in sources else ""))
    for row, code in ROWS.items():
        times: dict[str, list[float]] = {name: [] for name in sources}
        torch: dict[str, bool] = {}
        for _ in range(repeats):
            for name, source in sources.items():  # interleaved: a load change hits both alike
                seconds, torch[name] = time_once(code, source)
                times[name].append(seconds)
        cells = "".join(
            f" {f'{statistics.median(t):.2f} ({min(t):.2f})':>30s} {'yes' if torch[n] else 'no':>6s}"
            for n, t in times.items()
        )
        ratio = ""
        if "baseline" in sources:
            ratio = f" {statistics.median(times['baseline']) / statistics.median(times['this checkout']):16.1f}"
        print(f"{row:26s}{cells}{ratio}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
