"""The ``gh-harvest`` console script: the command line, or one line naming the extra it needs.

``pip install gh-harvest`` (or ``gh-harvest[deploy]``, for a robot) installs the environment and the ONNX
controller without torch; the command line trains, evaluates and exports with the ``train`` extra. Without it,
every command would end in an import traceback, so this checks first, without importing anything heavy.
"""

from __future__ import annotations

import sys
from importlib.util import find_spec

# The modules of the train extra that the command line imports (optuna only for tune, which says so itself).
TRAIN_MODULES = ("torch", "stable_baselines3", "sb3_contrib", "typer", "rich", "yaml", "matplotlib")


def main() -> None:
    """Run ``gh_harvest.cli.main``, or exit 2 with one line if the train extra is missing."""
    missing = [name for name in TRAIN_MODULES if find_spec(name) is None]
    if missing:
        print(
            f"gh-harvest: error: the command line needs the train extra ({', '.join(missing)} not installed): "
            "pip install 'gh-harvest[train]'",
            file=sys.stderr,
        )
        sys.exit(2)
    from gh_harvest.cli import main as cli_main

    cli_main()
