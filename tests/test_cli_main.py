"""The command line's entry point and error boundary."""

from __future__ import annotations

import subprocess
import sys

import pytest
from click.testing import CliRunner

from impplan_cli import __version__
from impplan_cli.cli import cli, main


def test_help_lists_commands() -> None:
    result = CliRunner().invoke(cli, ["--help"])
    assert result.exit_code == 0
    assert "inspect" in result.output
    assert "Example:" in result.output


def test_version() -> None:
    result = CliRunner().invoke(cli, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_help_does_not_import_heavy_modules() -> None:
    code = (
        "import sys; from impplan_cli.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('numpy', 'scipy', 'matplotlib', 'control', 'rosbags', 'mcap')"
        " if m in sys.modules]\n"
        "print('HEAVY:' + ','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "HEAVY:"


def test_unknown_command_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2
    assert "No such command" in capsys.readouterr().err


def test_shell_completion_is_served() -> None:
    """click's completion works through impplan's own entry point (documented in
    getting-started.md)."""
    import os

    env = {**os.environ, "COMP_WORDS": "impplan errors --perc", "COMP_CWORD": "2"}
    env["_IMPPLAN_COMPLETE"] = "bash_complete"
    out = subprocess.run(
        [sys.executable, "-c", "from impplan_cli.cli import main; main()"],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.stdout.split() == ["plain,--percentile"], out
