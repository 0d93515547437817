"""Running the command line in-process, as the tests of every command do."""

from __future__ import annotations

import pytest

from impplan_cli.cli import main


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``impplan ARGS``: its exit code (always an int: the error boundary's), stdout and stderr."""
    with pytest.raises(SystemExit) as exc:
        main(args)
    out = capsys.readouterr()
    assert isinstance(exc.value.code, int), exc.value.code
    return exc.value.code, out.out, out.err
