"""``impplan errors``: per-axis maximum tracking errors of a walking log."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

from impplan_cli.cli._common import (
    FINITE,
    Choice,
    FigurePath,
    echo_json,
    force_option,
    json_option,
    note_skipped,
    progress,
    stderr_console,
    stdout_console,
)
from impplan_cli.cli._fleetopts import fleet_options, one_log
from impplan_cli.cli._logopts import log_options

if TYPE_CHECKING:
    from impplan_cli.signals.profile import Profile


@click.command(
    "errors",
    epilog=(
        "Example: impplan errors sample_logs/walk-rough.mcap --start 2 --percentile 99.5 "
        "-o errors.json; over a fleet: impplan errors logs/ --cache ~/.cache/impplan -o fleet.json"
    ),
)
@click.argument("logs", metavar="LOG...", nargs=-1, required=True, type=click.Path())
@log_options
@click.option(
    "--start", "start_s", type=FINITE, help="Window start, s from the log's first message."
)
@click.option("--end", "end_s", type=FINITE, help="Window end, s from the log's first message.")
@click.option(
    "--percentile",
    type=FINITE,
    help="Use the P-th percentile of |error| instead of the maximum (logs with outliers).",
)
@click.option(
    "--frame",
    type=Choice(["world", "base", "heading"]),
    default="world",
    show_default=True,
    help="Frame the errors are expressed in (docs/errors.md).",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    help="Write the JSON (what --json prints) to this file: the input of `impplan plan --errors`.",
)
@click.option(
    "--plot", type=FigurePath(), help="Write the error time series (.png/.svg/.pdf); one log."
)
@fleet_options
@json_option
@force_option
def errors_command(
    logs: tuple[str, ...],
    profile: Profile | str | None,  # a Profile with --time (see log_options)
    signals: tuple[str, ...],
    distro: str,
    msg_dirs: tuple[str, ...],
    strict: bool,
    start_s: float | None,
    end_s: float | None,
    percentile: float | None,
    frame: str,
    output: str | None,
    plot: str | None,
    jobs: int | None,
    scheduler: str | None,
    cache: str | None,
    keep_going: bool,
    as_json: bool,
    force: bool,
) -> None:
    """Per-axis x0_max = max |position error| and xdot0_max = max |velocity error| of LOG.

    These are the paper's worst-case initial errors that `impplan plan` needs. Errors are
    measured minus reference: x y z in m and m/s, roll pitch yaw (rotation vector) in rad
    and rad/s.

    Several logs, or folders (searched for logs of every format), give the envelope: per
    axis the largest over the logs (with --percentile: the percentile of every log's samples
    pooled), the log it comes from, and each log's own result, read in parallel (--jobs, or
    a Dask cluster with --scheduler; docs/fleet.md).
    """
    from impplan_cli.outputs import check_outputs
    from impplan_cli.signals.profile import parse_signal_option

    check_outputs(output, plot, force=force)
    overrides = [parse_signal_option(s) for s in signals]
    if not one_log(logs):
        from impplan_cli.cli._errors_many import errors_many

        errors_many(
            logs,
            strict=strict,
            profile=profile,
            overrides=overrides,
            start_s=start_s,
            end_s=end_s,
            percentile=percentile,
            frame=frame,
            distro=distro,
            msg_dirs=msg_dirs,
            output=output,
            plot=plot,
            jobs=jobs,
            scheduler=scheduler,
            cache=cache,
            keep_going=keep_going,
            as_json=as_json,
            force=force,
        )
        return
    from impplan_cli.api.errors import compute_errors

    log = logs[0]
    with progress("Reading") as callback:
        result = compute_errors(
            log,
            profile=profile,
            overrides=overrides,
            start_s=start_s,
            end_s=end_s,
            percentile=percentile,
            frame=frame,  # type: ignore[arg-type]
            distro=distro,
            msg_dirs=msg_dirs,
            progress=callback,
            strict=strict,
        )
    from impplan_cli.outputs import output_group, write_text

    with output_group():  # the plot and the result, all or none
        if plot:
            from impplan_cli.report.errors_plot import plot_errors

            plot_errors(result, plot, force=force)
        if output:
            from impplan_cli.report.jsonout import dumps

            write_text(output, dumps(result.to_json()) + "\n", force=force)
    if as_json:
        echo_json(result.to_json())
        return
    _render(result, plot, output)


def _render(result: object, plot: str | None, output: str | None) -> None:
    from rich.table import Table

    from impplan_cli.api.errors import ErrorsResult
    from impplan_cli.naming import AXES, unit

    assert isinstance(result, ErrorsResult)
    out, notes = stdout_console(), stderr_console()
    src = result.data.source
    for key in ("measured.pose", "measured.twist", "reference.pose", "reference.twist"):
        spec = src.get(key, {})
        where = spec.get("topic", spec.get("derived", "-"))
        if "field" in spec:
            where = f"{where}:{spec['field']}"
        how = f" ({spec['frame']} frame)" if "frame" in spec else ""
        chosen = " [detected]" if spec.get("derived") == "detected" else ""
        notes.print(f"{key:16s} {where}{how}{chosen}")
    note_skipped(src, repeated=False)  # among the warnings below
    for warning in result.warnings:
        notes.print(f"[yellow]warning[/yellow]: {warning}")
    for gap in result.data.gaps:
        notes.print(
            f"[yellow]gap[/yellow] in {gap.signal}: {gap.duration:.3f} s at t = {gap.t0:.3f} s "
            "(samples inside are excluded)"
        )
    what = "max" if result.percentile is None else f"p{result.percentile:g}"
    table = Table(
        title=f"{result.data.path.name}: t = {result.window[0]:.3f} .. {result.window[1]:.3f} s, "
        f"{result.maxima.samples} samples, {src.get('frame', 'world')} frame",
        header_style="bold",
        show_edge=False,
    )
    for col in ("axis", f"x0_max ({what})", "at t [s]", f"xdot0_max ({what})", "at t [s]"):
        table.add_column(col, justify="left" if col == "axis" else "right")
    m = result.maxima
    for i, axis in enumerate(AXES):
        table.add_row(
            axis,
            f"{m.x0_max[i]:.5f} {unit('x0_max', axis)}",
            f"{m.t_x0[i]:.3f}",
            f"{m.xdot0_max[i]:.5f} {unit('xdot0_max', axis)}",
            f"{m.t_xdot0[i]:.3f}",
        )
    out.print(table)
    if plot:
        notes.print(f"plot written to {plot}")
    if output:
        notes.print(f"result written to {output}")
