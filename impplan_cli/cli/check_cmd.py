"""``impplan check``: regression of the whole chain on stored logs."""

from __future__ import annotations

from typing import Any

import click

from impplan_cli.cli._common import echo_json, json_option, stderr_console, stdout_console
from impplan_cli.cli._fleetopts import pool_options, scheduler_address


@click.command(
    "check",
    epilog="Example: impplan check sample_logs/expected/sample_logs.json   (--update to accept)",
)
@click.argument("check_file", type=click.Path(dir_okay=False))
@click.option("--update", is_flag=True, help="Rewrite the expected values with this run's figures.")
@pool_options
@json_option
def check_command(
    check_file: str, update: bool, jobs: int | None, scheduler: str | None, as_json: bool
) -> None:
    """Run errors, identify, plan and replay as CHECK_FILE says and compare every figure.

    CHECK_FILE (JSON or YAML) names the logs, profile, bounds and limits, and holds the expected
    figures with absolute and relative tolerances. Prints the figures that moved; exits 1 when
    any is outside its tolerance (or new, or missing), 0 otherwise. With --update the expected
    values are rewritten (JSON files) and the changes listed. Steps that do not wait on each
    other run in parallel (errors beside identify, then every replay; --jobs, --scheduler).
    """
    from impplan_cli.api.check import check
    from impplan_cli.api.check import update as write_update
    from impplan_cli.errors import CheckFailed, ConfigError

    if update and check_file.lower().endswith((".yaml", ".yml")):
        raise ConfigError(
            "--update rewrites JSON check files only",
            path=check_file,
            hint="keep the expected figures in a JSON check file to update them",
        )
    result = check(check_file, jobs=jobs, scheduler=scheduler_address(jobs, scheduler))
    if as_json:
        echo_json(result.to_json())
    else:
        _render(result)
    for warning in result.warnings:
        stderr_console().print(f"[yellow]warning[/yellow]: {warning}")
    if update:
        write_update(result)
        click.echo(f"updated {check_file}: {len(result.changed)} figure(s) changed", err=True)
        return
    if not result.passed:
        failed = [d.name for d in result.diffs if not d.ok]
        shown = ", ".join(failed[:3]) + (f" and {len(failed) - 3} more" if len(failed) > 3 else "")
        raise CheckFailed(
            f"{len(failed)} of {len(result.diffs)} figures fail the check: {_counts(result)}",
            value=shown,
            hint="if the change is intended, accept it with --update"
            if not check_file.lower().endswith((".yaml", ".yml"))
            else "if the change is intended, edit the expected figures in the file",
        )


def _render(result: object) -> None:
    from rich.table import Table

    from impplan_cli.api.check import CheckResult

    assert isinstance(result, CheckResult)
    console = stdout_console()
    changed = result.changed
    if not changed:
        console.print(f"{result.path}: all {len(result.actual)} figures as expected")
        return
    table = Table(title=f"{result.path}: figures that moved", header_style="bold", show_edge=False)
    for col in ("figure", "expected", "actual", "delta", "tolerance", "status"):
        table.add_column(col, justify="left" if col in {"figure", "status"} else "right")

    def fmt(v: object) -> str:
        return "-" if v is None else (str(v) if isinstance(v, bool) else f"{v:.8g}")

    for d in changed:
        style = "green" if d.ok else "red"
        table.add_row(
            d.name,
            fmt(d.expected),
            fmt(d.actual),
            fmt(d.delta),
            "exact" if isinstance(d.actual, bool) else f"{d.abs_tol:g} + {d.rel_tol:g} rel",
            f"[{style}]{d.status}[/{style}]",
        )
    console.print(table)
    ok = sum(1 for d in result.diffs if d.ok)
    rest = _counts(result)
    console.print(
        f"{ok} of {len(result.diffs)} figures within tolerance" + (f"; {rest}" if rest else "")
    )


def _counts(result: Any) -> str:
    """``1 outside tolerance, 210 new (no expected value)``: the figures that fail, by why."""
    names = {
        "moved": "outside tolerance",
        "new": "new (no expected value)",
        "missing": "missing (expected, not computed)",
    }
    counts = {s: sum(1 for d in result.diffs if d.status == s) for s in names}
    return ", ".join(f"{n} {names[s]}" for s, n in counts.items() if n)
