"""Running the ``gh-harvest`` console script in-process, for the CLI tests."""

from __future__ import annotations

import pytest

from gh_harvest.cli import main


def run_cli(capsys, *args: object) -> tuple[int, str, str]:
    """``gh-harvest ARGS`` in-process through the console script's ``main``: (exit status, stdout, stderr)."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main([str(arg) for arg in args])
    out, err = capsys.readouterr()
    return exit_info.value.code, out, err
