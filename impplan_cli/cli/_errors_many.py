"""``impplan errors LOG... DIR...``: the envelope of many logs, its table and its outputs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from impplan_cli.cli._common import echo_json, progress, stderr_console, stdout_console
from impplan_cli.cli._fleetopts import end_of_batch, report_failed, scheduler_address


def errors_many(
    logs: Sequence[str],
    *,
    output: str | None,
    plot: str | None,
    jobs: int | None,
    scheduler: str | None,
    cache: str | None,
    keep_going: bool,
    as_json: bool,
    force: bool,
    **options: Any,
) -> None:
    """Compute, render and write the envelope; exit as :func:`end_of_batch` says."""
    from impplan_cli.api.fleet.errors import compute_errors_many
    from impplan_cli.errors import ConfigError

    if plot:
        raise ConfigError(
            "--plot draws one log's error series",
            value=f"{len(logs)} inputs" if len(logs) > 1 else logs[0],
            hint="give --plot with a single log",
        )
    with progress("Logs") as callback:
        result = compute_errors_many(
            logs,
            jobs=jobs,
            scheduler=scheduler_address(jobs, scheduler),
            cache=cache,
            progress=callback,
            **options,
        )
    report_failed(result.failed)
    js = result.to_json()
    total = len(result.logs) + len(result.failed)
    if output and (keep_going or not result.failed) and not result.internal:
        from impplan_cli.outputs import write_text
        from impplan_cli.report.jsonout import dumps

        write_text(output, dumps(js) + "\n", force=force)
    if as_json:
        echo_json(js)
    else:
        _render(result, output if (keep_going or not result.failed) else None)
    end_of_batch(result.failed, result.internal, total, keep_going=keep_going)


def _render(result: Any, output: str | None) -> None:
    from rich.table import Table

    from impplan_cli.naming import AXES, unit

    out, notes = stdout_console(), stderr_console()
    what = "max" if result.percentile is None else f"p{result.percentile:g}"
    names = short_names([str(js["log"]) for js in result.logs])
    logs = Table(
        title=f"{len(result.logs)} logs, x0_max ({what}) per axis",
        header_style="bold",
        show_edge=False,
    )
    for col in ("log", "samples", "span [s]", *AXES, "warnings"):
        logs.add_column(col, justify="left" if col == "log" else "right")
    worst = {log for key in ("x0_max", "xdot0_max") for log in result.worst_log[key]}
    for name, js in zip(names, result.logs, strict=True):
        cells = []
        for axis in AXES:
            text = f"{js['x0_max'][axis]:.4g}"
            if result.worst_log["x0_max"][AXES.index(axis)] == js["log"]:
                text = f"[bold]{text}[/bold]"
            cells.append(text)
        logs.add_row(
            f"{name}{' *' if js['log'] in worst else ''}",
            str(js["samples"]),
            f"{js['window'][1] - js['window'][0]:.1f}",
            *cells,
            str(len(js["warnings"])) if js["warnings"] else "",
        )
    out.print(logs)
    env = Table(
        title=f"envelope over {len(result.logs)} logs ({result.samples} samples, {result.frame} "
        "frame): * marks a log that sets an axis",
        header_style="bold",
        show_edge=False,
    )
    for col in ("axis", f"x0_max ({what})", "log", "at t [s]", f"xdot0_max ({what})", "log"):
        env.add_column(col, justify="left" if col in ("axis", "log") else "right")
    short = dict(zip([str(js["log"]) for js in result.logs], names, strict=True))
    for j, axis in enumerate(AXES):
        env.add_row(
            axis,
            f"{result.x0_max[j]:.5f} {unit('x0_max', axis)}",
            short.get(result.worst_log["x0_max"][j], result.worst_log["x0_max"][j]),
            f"{result.t_peak['x0_max'][j]:.3f}",
            f"{result.xdot0_max[j]:.5f} {unit('xdot0_max', axis)}",
            short.get(result.worst_log["xdot0_max"][j], result.worst_log["xdot0_max"][j]),
        )
    out.print(env)
    for warning in result.warnings:
        notes.print(f"[yellow]warning[/yellow]: {warning}", highlight=False)
    if result.cache is not None:
        notes.print(
            f"cache {result.cache['folder']}: {result.cache['hits']} logs from it, "
            f"{result.cache['computed']} read",
            highlight=False,
        )
    notes.print(f"read {result.where}", highlight=False)
    if output:
        notes.print(f"result written to {output}")


def short_names(logs: list[str]) -> list[str]:
    """The logs' paths without the folder they all share."""
    import os

    if len(logs) < 2:
        return [os.path.basename(log.rstrip("/")) or log for log in logs]
    try:
        common = os.path.commonpath(logs)
    except ValueError:  # URLs and paths, or absolute and relative
        return logs
    return [os.path.relpath(log, common) if common else log for log in logs]
