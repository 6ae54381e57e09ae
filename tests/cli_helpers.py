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


def assert_one_line_error(result: tuple[int, str, str], *expected: str) -> None:
    """``run_cli``'s result is exit 2 with one line on stderr, no traceback, holding each of ``expected``."""
    code, out, err = result
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in out + err
    for text in expected:
        assert text in err, err
