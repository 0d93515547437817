"""The command reference (docs/commands.md), generated from the click commands.

Regenerate with ``python -m impplan_cli.cli.reference > docs/commands.md`` (``make docs``);
a test checks that the file is up to date.
"""

from __future__ import annotations

import click

from impplan_cli.cli import COMMANDS, cli

WIDTH = 100


def _help(command: click.Command, name: str, parent: click.Context | None) -> str:
    # The contexts carry the group's settings (``-h`` for help), as on the command line.
    ctx = click.Context(command, info_name=name, parent=parent, max_content_width=WIDTH)
    formatter = ctx.make_formatter()
    formatter.width = WIDTH
    command.format_help(ctx, formatter)
    return formatter.getvalue().rstrip()


def _help_root(root: click.Context) -> str:
    formatter = root.make_formatter()
    formatter.width = WIDTH
    cli.format_help(root, formatter)
    return formatter.getvalue().rstrip()


def command_reference() -> str:
    """Markdown with the ``--help`` of ``impplan`` and of every subcommand."""
    settings = {**cli.context_settings, "max_content_width": WIDTH}
    root = click.Context(cli, info_name="impplan", **settings)
    parts = [
        "# Command reference",
        "",
        "Generated from the commands' own help by `python -m impplan_cli.cli.reference`"
        " (`make docs`); do not edit by hand.",
        "",
        "## impplan",
        "",
        "```text",
        _help_root(root),
        "```",
    ]
    for name in COMMANDS:
        command = cli.get_command(root, name)
        if command is None:
            continue
        parts += ["", f"## impplan {name}", "", "```text", _help(command, name, root), "```"]
    return "\n".join(parts) + "\n"


if __name__ == "__main__":
    click.echo(command_reference(), nl=False)
