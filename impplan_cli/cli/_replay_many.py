"""``impplan replay LOG... DIR... --schedule S``: a verdict per log and overall, one report."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from impplan_cli.cli._common import echo_json, progress, stderr_console, stdout_console
from impplan_cli.cli._fleetopts import end_of_batch, report_failed, scheduler_address


def replay_many_command(
    logs: Sequence[str],
    schedule_path: str,
    *,
    output: str | None,
    fail_on: str,
    jobs: int | None,
    scheduler: str | None,
    cache: str | None,
    keep_going: bool,
    as_json: bool,
    force: bool,
    **options: Any,
) -> None:
    """Replay, render, and exit: 2 for a bad log (unless ``keep_going``), else 1 when a log
    has a verdict ``fail_on`` names (as for one log), else 0."""
    from impplan_cli.api.fleet.replay import replay_many
    from impplan_cli.errors import CheckFailed

    with progress("Logs") as callback:
        result = replay_many(
            logs,
            schedule_path,
            report=output,
            force=force,
            jobs=jobs,
            scheduler=scheduler_address(jobs, scheduler),
            cache=cache,
            progress=callback,
            **options,
        )
    report_failed(result.failed)
    summary = result.to_json()
    if as_json:
        echo_json(summary)
    else:
        _render(summary, result)
    end_of_batch(result.failed, result.internal, summary["counts"]["logs"], keep_going=keep_going)
    exits = {"both": ("fail", "inconclusive"), "violation": ("fail",), "none": ()}
    failing = [
        s["inputs"]["log"]
        for s in result.logs
        if s.get("verdict", "pass" if s["pass"] else "fail") in exits.get(fail_on, (fail_on,))
    ]
    if failing:
        shown = ", ".join(failing[:3]) + (
            f" and {len(failing) - 3} more" if len(failing) > 3 else ""
        )
        raise CheckFailed(
            f"replay {result.verdict} on {len(failing)} of {len(result.logs)} logs",
            value=shown,
            hint=f"see {result.report}" if result.report else "rerun with -o DIR for the report",
        )


def _render(summary: dict[str, Any], result: Any) -> None:
    from rich.table import Table

    from impplan_cli.cli._errors_many import short_names
    from impplan_cli.naming import AXES

    console = stdout_console()
    counts = summary["counts"]
    names = short_names([s["inputs"]["log"] for s in summary["logs"]])
    table = Table(
        title=f"replay of {counts['logs']} logs under {summary['schedule']}: least margin to b",
        header_style="bold",
        show_edge=False,
    )
    for col in ("log", *AXES, "least fit %", "verdict"):
        table.add_column(col, justify="left" if col == "log" else "right")

    def num(value: Any) -> str:
        return "-" if value is None else f"{value:.3g}"

    for name, log in zip(names, summary["logs"], strict=True):
        cells = []
        for axis in AXES:
            row = log["axes"][axis]
            text = num(row["worst_margin"])
            cells.append(text if row["pass"] else f"[red]{text}[/red]")
        fits = [log["axes"][a]["reconstruction_fit_percent"] for a in AXES]
        least = min((f for f in fits if f is not None), default=None)
        table.add_row(
            name,
            *cells,
            num(least),
            "[green]pass[/green]" if log["pass"] else "[red]FAIL[/red]",
        )
    console.print(table)
    overall = "[green]PASS[/green]" if summary["pass"] else "[red]FAIL[/red]"
    console.print(
        f"{overall}: {counts['passed']} of {counts['logs']} logs pass, {counts['not_passed']} "
        f"fail a check, {counts['bad']} could not be replayed"
    )
    notes = stderr_console()
    warned = sum(1 for s in summary["logs"] if s.get("warnings"))
    if warned:
        notes.print(
            f"[yellow]warning[/yellow]: {warned} logs have warnings (see each log's page or "
            "--json)",
            highlight=False,
        )
    if summary.get("cache") is not None:
        cache = summary["cache"]
        notes.print(
            f"cache {cache['folder']}: {cache['hits']} logs from it, {cache['computed']} replayed",
            highlight=False,
        )
    notes.print(f"replayed {result.where}", highlight=False)
    if result.report:
        console.print(f"report: {result.report}")
