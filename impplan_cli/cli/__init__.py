"""The ``impplan`` command line: parse, call one library function, render.

Subcommands are imported only when they run, so ``impplan --help`` stays fast.
All errors pass through one boundary, :func:`main`.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import traceback
from typing import Any

import click

from impplan_cli import __version__
from impplan_cli.cli._common import did_you_mean

COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("impplan_cli.cli.inspect_cmd", "Show what is in a log: topics, rates, signals."),
    "errors": ("impplan_cli.cli.errors_cmd", "Per-axis maximum tracking errors of a walking log."),
    "identify": ("impplan_cli.cli.identify_cmd", "Intrinsic mass and damping by least squares."),
    "plan": ("impplan_cli.cli.plan_cmd", "Gain schedules from inertia, bounds and limits."),
    "replay": ("impplan_cli.cli.replay_cmd", "Replay logged errors under a new gain schedule."),
    "report": ("impplan_cli.cli.replay_cmd", "The chain, or one replay, on one HTML page."),
    "simulate": ("impplan_cli.cli.simulate_cmd", "Write realistic logs with known ground truth."),
    "check": ("impplan_cli.cli.check_cmd", "Regression check of the whole chain on stored logs."),
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, (module, _) in COMMANDS.items() if _available(module)]

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        module_name, _ = COMMANDS[cmd_name]
        if not _available(module_name):
            return None
        module = importlib.import_module(module_name)
        command = getattr(module, f"{cmd_name}_command")
        assert isinstance(command, click.Command)
        _refuse_empty_paths(command)
        return command

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        name = args[0]
        if name not in self.list_commands(ctx) and not name.startswith("-"):
            raise click.UsageError(f"No such command {name!r}.{did_you_mean(name, COMMANDS)}", ctx)
        return super().resolve_command(ctx, args)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def _refuse_empty_paths(command: click.Command) -> None:
    """Make every path option and argument of ``command`` refuse an empty string: ``-o ""`` (an
    unset shell variable) would otherwise be taken for no option, and write nothing."""
    for param in command.params:
        if not isinstance(param.type, click.Path) or getattr(param, "_refuses_empty", False):
            continue
        given = param.callback

        def callback(ctx: click.Context, p: click.Parameter, value: Any, given: Any = given) -> Any:
            values = value if isinstance(value, (tuple, list)) else (value,)
            if any(v == "" for v in values):
                raise click.BadParameter(
                    "an empty path; give a file name, or leave the option out", ctx, p
                )
            return value if given is None else given(ctx, p, value)

        param.callback = callback
        setattr(param, "_refuses_empty", True)  # noqa: B010


def _available(module_name: str) -> bool:
    return importlib.util.find_spec(module_name) is not None


@click.group(
    cls=LazyGroup,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
    epilog="Example: impplan errors sample_logs/walk-rough.mcap --json",
)
@click.version_option(__version__, prog_name="impplan")
@click.option("--debug", is_flag=True, help="Show a traceback on errors.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """Plan the torso impedance of a legged robot from its own logs."""
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def main(argv: list[str] | None = None) -> None:
    """Run the command line and turn errors into one line on stderr and an exit code."""
    from impplan_cli.errors import ImpplanError
    from impplan_cli.memory import prefer_base_pages
    from impplan_cli.outputs import inputs_guarded

    prefer_base_pages()
    args = sys.argv[1:] if argv is None else argv
    debug = "--debug" in args or bool(os.environ.get("IMPPLAN_DEBUG"))
    if "--debug" in args:  # anywhere on the line, as the group's option
        args = ["--debug", *(a for a in args if a != "--debug")]
    _TERMINATED.clear()
    previous = _terminate_as_exit()
    try:
        with inputs_guarded():
            code: Any = cli.main(args=args, prog_name="impplan", standalone_mode=False)
    except ImpplanError as err:
        if debug:
            traceback.print_exc()
        if _TERMINATED:  # a writer failed while the command unwound
            sys.exit(_TERMINATED[0])
        click.echo(f"Error: {err.message}", err=True)
        sys.exit(err.exit_code)
    except click.exceptions.Exit as err:
        sys.exit(err.exit_code)
    except click.exceptions.NoArgsIsHelpError as err:  # bare `impplan`: its help, as --help
        click.echo(err.format_message())
        sys.exit(0)
    except click.UsageError as err:
        where = err.ctx.command_path if err.ctx is not None else "impplan"
        click.echo(f"Error: {err.format_message()} (see '{where} --help')", err=True)
        sys.exit(err.exit_code)
    except click.ClickException as err:
        click.echo(f"Error: {err.format_message()}", err=True)
        sys.exit(err.exit_code)
    except click.Abort:
        _quiet_exit()
        click.echo("Aborted.", err=True)
        sys.exit(130)
    except KeyboardInterrupt:
        _quiet_exit()
        click.echo("Interrupted.", err=True)
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(1)
    except Exception as err:  # the one place unknown errors are caught
        if debug:
            traceback.print_exc()
        if _TERMINATED:  # a writer failed while the command unwound
            sys.exit(_TERMINATED[0])
        click.echo(
            f"Error: internal error ({type(err).__name__}: {err}); "
            "rerun with --debug for a traceback and report it",
            err=True,
        )
        sys.exit(3)
    finally:
        _restore(previous)
    sys.exit(code if isinstance(code, int) else 0)


_TERMINATED: list[int] = []  # the exit code, once SIGTERM arrived


def _quiet_exit() -> None:
    """After Ctrl-C, nothing more than the one line: the tasks of a Dask cluster cut short in
    its start are collected on the way out, and asyncio would log each with its traceback."""
    import logging

    logging.disable(logging.CRITICAL)


def _terminate_as_exit() -> Any:
    """On SIGTERM end the command as a Ctrl-C does: SystemExit unwinds it, so the outputs
    being written are removed (and the libraries' temporary files) and the exit code is
    128 + 15; returns the previous handler (None where it cannot be set).

    An exception raised in a signal handler can land where it is swallowed (a callback
    from C code): a timer then removes the outputs being written and ends the process."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def terminate(signum: int, frame: object) -> None:
        code = 128 + signum
        if _TERMINATED:
            return  # unwinding already
        _TERMINATED.append(code)
        sys.stderr.write("Terminated.\n")
        sys.stderr.flush()
        deadline = threading.Timer(TERMINATE_GRACE_S, _hard_exit, (code,))
        deadline.daemon = True  # an orderly exit does not wait for it
        deadline.start()
        raise SystemExit(code)

    return signal.signal(signal.SIGTERM, terminate)


def _hard_exit(code: int) -> None:
    from impplan_cli.outputs import remove_scratch

    remove_scratch()
    os._exit(code)


TERMINATE_GRACE_S = 5.0
"""After SIGTERM, the process ends this long after at the latest (s)."""


def _restore(previous: Any) -> None:
    import signal

    if previous is not None:
        signal.signal(signal.SIGTERM, previous)
