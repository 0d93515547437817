"""``impplan replay`` and ``impplan report``: verify a schedule on logged runs."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from impplan_cli.cli._common import (
    FINITE,
    Choice,
    echo_json,
    force_option,
    json_option,
    note_skipped,
    print_table,
    progress,
    stderr_console,
    stdout_console,
)
from impplan_cli.cli._fleetopts import fleet_options, one_log
from impplan_cli.cli._logopts import log_options

if TYPE_CHECKING:
    from impplan_cli.signals.profile import Profile


@click.command(
    "replay",
    epilog=(
        "Example: impplan replay sample_logs/push-ros2-mcap --schedule schedule.json "
        "--compare low --compare high -o replay_report (exit 1 when a check fails); a fleet: "
        "impplan replay logs/ --schedule schedule.json -o fleet_report"
    ),
)
@click.argument("logs", metavar="LOG...", nargs=-1, required=True, type=click.Path())
@click.option(
    "--schedule",
    "schedule_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="Schedule to verify (.json, .csv, .npz or .mcap from `impplan plan`, or hand-written).",
)
@log_options
@click.option(
    "--identified",
    type=click.Path(dir_okay=False),
    help="RESULT.json of `impplan identify`: intrinsic damping for the model.",
)
@click.option(
    "--logged-gains",
    metavar="low|high|K6,D6",
    help="Gains the log was recorded with, when it has no gains signal (k then d).",
)
@click.option(
    "--compare",
    multiple=True,
    metavar="low|high|K6,D6",
    help="Also replay under these fixed gains (repeatable): the paper's low/high or 12 numbers.",
)
@click.option(
    "--contact",
    "contacts",
    multiple=True,
    metavar="AXIS,POSITION,STIFFNESS",
    help="A one-sided contact spring at an error position, e.g. z,-0.02,20000 (repeatable).",
)
@click.option(
    "--limits",
    type=click.Path(dir_okay=False),
    help="Gain limits YAML (l_k, u_k, l_d, u_d); default: the paper's.",
)
@click.option(
    "--reconstruction",
    type=Choice(["savgol", "zoh"]),
    default="savgol",
    show_default=True,
    help="How the disturbance is recovered from the log (docs/replay.md).",
)
@click.option(
    "--window",
    type=int,
    default=21,
    show_default=True,
    help="Savitzky-Golay window, samples (odd).",
)
@click.option(
    "--min-fit",
    type=click.FloatRange(0, 100),
    help="Fit (%) from which the replay under the logged gains vouches for an axis whatever "
    "its residual; below it, an axis whose residual the log's noise does not explain is "
    "inconclusive. Default 80.",
)
@click.option(
    "--start", "start_s", type=FINITE, help="Window start, s from the log's first message."
)
@click.option("--end", "end_s", type=FINITE, help="Window end, s.")
@click.option(
    "-o",
    "--output",
    type=click.Path(file_okay=False),
    help="Report folder: report.html, summary.json, figures (PNG and SVG).",
)
@click.option(
    "--fail-on",
    type=Choice(["both", "violation", "inconclusive", "none"]),
    default="both",
    show_default=True,
    help="Which verdicts exit 1: fail (violation), inconclusive, both, or none.",
)
@fleet_options
@json_option
@force_option
def replay_command(
    logs: tuple[str, ...],
    schedule_path: str,
    profile: Profile | str | None,  # a Profile with --time (see log_options)
    signals: tuple[str, ...],
    distro: str,
    msg_dirs: tuple[str, ...],
    strict: bool,
    identified: str | None,
    logged_gains: str | None,
    compare: tuple[str, ...],
    contacts: tuple[str, ...],
    limits: str | None,
    reconstruction: str,
    window: int,
    min_fit: float | None,
    start_s: float | None,
    end_s: float | None,
    output: str | None,
    fail_on: str,
    jobs: int | None,
    scheduler: str | None,
    cache: str | None,
    keep_going: bool,
    as_json: bool,
    force: bool,
) -> None:
    """Replay LOG's disturbance under a schedule and check bounds, stability and limits.

    The external force is reconstructed from the logged error and the gains the log was
    recorded with, then drives the closed-loop model under the schedule (and the --compare
    gains). Each axis and the whole replay get a verdict with its reason: pass, fail (a bound,
    limit or stability check broke) or inconclusive (the model does not reproduce the log
    beyond its noise, or the plan could not guarantee b there). Exit code 0 for pass, 1 for
    the verdicts --fail-on names, 2 for bad input.

    Several logs, or folders (searched for logs of every format), are replayed in parallel
    (--jobs, or a Dask cluster with --scheduler; docs/fleet.md) under the one schedule: a
    verdict per log and overall, and with -o one report of all with a page per log.
    """
    from impplan_cli.outputs import check_writable
    from impplan_cli.report.figure_worker import figure_worker

    if output:
        check_writable(output, force=force)
    single = one_log(logs)
    report = None
    # With -o and one log, a forked process imports matplotlib and makes the figure while this
    # one imports the replay's modules, reads the log and replays it (the worker's 0.5 s were
    # the end of a short replay's critical path when it was started after the imports).
    with figure_worker(enabled=bool(output) and single) as worker:
        from impplan_cli.api.replay import parse_contact, parse_gains, replay_log
        from impplan_cli.errors import CheckFailed
        from impplan_cli.files.plan_inputs import load_identified, load_limits
        from impplan_cli.files.schedule_read import read_schedule
        from impplan_cli.signals.load import check_window
        from impplan_cli.signals.profile import parse_signal_option

        for text in compare:
            parse_gains(text, option="--compare")
        if logged_gains:
            parse_gains(logged_gains, option="--logged-gains")
        for text in contacts:
            parse_contact(text)
        check_window(start_s, end_s)
        schedule = read_schedule(schedule_path)
        d_int = load_identified(identified).d_intrinsic if identified else None
        options: dict[str, Any] = {
            "profile": profile,
            "overrides": [parse_signal_option(s) for s in signals],
            "d_intrinsic": None if d_int is None else d_int.tolist(),
            "logged_gains": logged_gains,
            "compare": compare,
            "contacts": [parse_contact(c) for c in contacts],
            "limits": load_limits(limits) if limits else None,
            "reconstruction": reconstruction,
            "window": window,
            "min_fit": min_fit,
            "start_s": start_s,
            "end_s": end_s,
            "distro": distro,
            "msg_dirs": msg_dirs,
            "strict": strict,
        }
        if not single:
            from impplan_cli.cli._replay_many import replay_many_command

            replay_many_command(
                logs,
                schedule_path,
                output=output,
                fail_on=fail_on,
                jobs=jobs,
                scheduler=scheduler,
                cache=cache,
                keep_going=keep_going,
                as_json=as_json,
                force=force,
                **options,
            )
            return
        with progress("Reading") as callback:
            result = replay_log(
                logs[0], schedule, schedule_path=schedule_path, progress=callback, **options
            )
        if output:
            from impplan_cli.report.replay_report import write_report

            with progress("Drawing figures") as callback:
                report = write_report(result, output, force=force, progress=callback, worker=worker)
    summary = result.to_json()  # made once, by write_report if -o
    if as_json:
        echo_json(summary)
    else:
        _render(summary, report)
    verdict = result.verdict.verdict
    failing = {"both": ("fail", "inconclusive"), "violation": ("fail",), "none": ()}
    if verdict in failing.get(fail_on, (fail_on,)):
        reasons = [
            f"{a}: {row['reason']}"
            for a, row in summary["axes"].items()
            if row["verdict"] == verdict
        ]
        raise CheckFailed(
            f"replay {verdict}",
            value="; ".join(reasons),
            hint=f"see {report}" if report else "rerun with -o DIR for the report",
        )


VERDICT_STYLE = {"pass": "green", "fail": "red", "inconclusive": "yellow"}


def _verdict(word: str) -> str:
    return f"[{VERDICT_STYLE.get(word, 'white')}]{word}[/]"


def _num(value: object) -> str:
    return "-" if value is None else f"{value:.4g}"


def _render(summary: dict[str, Any], report: object) -> None:
    from impplan_cli.naming import AXES

    console = stdout_console()
    axes = summary["axes"]
    rows = []
    for axis in AXES:
        r = axes[axis]
        rows.append(
            [
                axis,
                _num(r["max_abs_error"]),
                f"{r['t_worst']:.3f}",
                _num(r["abs_error_at_worst"]),
                _num(r["b_at_worst"]),
                _num(r["worst_margin"]),
                str(r["violations"]),
                _num(r["peak_force"]),
                _num(r["rms_force"]),
                "yes" if r["stability_ok"] else "[red]no[/red]",
                "yes" if r["limits_ok"] else "[red]no[/red]",
                _num(r["reconstruction_fit_percent"]),
                _num(r["residual_to_noise"]),
                _verdict(r["verdict"]),
            ]
        )
    print_table(
        console,
        "replay under the schedule",
        [
            "axis",
            "peak |x|",
            "worst t s",
            "|x| there",
            "b there",
            "margin",
            "viol.",
            "peak F",
            "RMS F",
            "stable",
            "limits",
            "fit %",
            "res/noise",
            "verdict",
        ],
        rows,
        caption="|x|, b, margin in m (x y z), rad (roll pitch yaw); the worst sample is the one "
        "of least margin b - |x|; F: impedance force k x + d x', N, N m; res/noise: the "
        "replay's residual against the log's noise",
    )
    for axis in AXES:
        console.print(f"{axis}: {_verdict(axes[axis]['verdict'])}: {axes[axis]['reason']}")
    console.print(f"verdict: {_verdict(summary['verdict'])}: {summary['reason']}")
    compare = summary.get("compare")
    assert isinstance(compare, dict)
    if compare:
        runs = [("schedule", axes)] + [(name, run["axes"]) for name, run in compare.items()]
        cols = ["axis"]
        for name, _ in runs:
            cols += [f"{name} peak |x|", f"{name} viol.", f"{name} peak F", f"{name} RMS F"]
        table_rows = []
        for axis in AXES:
            cells = [axis]
            for _, by_axis in runs:
                r = by_axis[axis]
                viol = str(r["violations"]) if not r["violations"] else f"[red]{r['violations']}[/]"
                cells += [
                    _num(r["max_abs_error"]),
                    viol,
                    _num(r["peak_force"]),
                    _num(r["rms_force"]),
                ]
            table_rows.append(cells)
        print_table(
            console, "the schedule against the fixed gains, same disturbance", cols, table_rows
        )
    for note in summary.get("comparison_notes") or []:
        console.print(f"[cyan]note[/cyan]: {note}")
    for hint in summary.get("contact_hints") or []:
        console.print(f"[cyan]hint[/cyan]: {hint['reason']}")
    inputs = summary.get("inputs")
    note_skipped(inputs.get("signals") if isinstance(inputs, dict) else None)
    warnings = summary.get("warnings") or []
    assert isinstance(warnings, list)
    for warning in warnings:
        stderr_console().print(f"[yellow]warning[/yellow]: {warning}")
    if report:
        console.print(f"report: {report}")


@click.command(
    "report",
    epilog=(
        "Example: impplan report --errors errors.json --identified identified.json "
        "--schedule schedule.json --replay replay-walk --replay replay-push -o report.html "
        "(the whole chain on one page); impplan report replay_report/summary.json --force "
        "(re-render one replay's page)"
    ),
)
@click.argument("summary", required=False, type=click.Path(dir_okay=False))
@click.option(
    "--errors",
    "errors_path",
    type=click.Path(dir_okay=False),
    help="The JSON of `impplan errors -o`: the errors found, and where.",
)
@click.option(
    "--identified",
    type=click.Path(dir_okay=False),
    help="The JSON of `impplan identify -o`: masses, intrinsic damping, fits.",
)
@click.option(
    "--schedule",
    "schedules",
    multiple=True,
    type=click.Path(dir_okay=False),
    help="A schedule of `impplan plan -o` (.json, .csv, .npz, .mcap); repeatable.",
)
@click.option(
    "--replay",
    "replays",
    multiple=True,
    type=click.Path(),
    help="A replay's -o folder or its summary.json (one log or several); repeatable.",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    help="HTML to write (default, for SUMMARY alone: report.html beside it).",
)
@force_option
def report_command(
    summary: str | None,
    errors_path: str | None,
    identified: str | None,
    schedules: tuple[str, ...],
    replays: tuple[str, ...],
    output: str | None,
    force: bool,
) -> None:
    """Write one self-contained report.html from the commands' JSON outputs, without
    recomputing.

    With --errors, --identified, --schedule and --replay (any of them): the whole chain on one
    page, each part given: the errors found and where, the identification with its 95 %
    intervals and fits, each schedule's figure and ranges, and each replay's verdicts with
    its main figure. Each file is checked to be the kind its option takes. SUMMARY alone (a
    replay's summary.json) re-renders that replay's own page from it and its figures.
    """
    from impplan_cli.errors import ConfigError

    chain = bool(errors_path or identified or schedules or replays)
    if not chain and summary is None:
        raise ConfigError(
            "nothing to report",
            hint="give a replay's summary.json, or --errors, --identified, --schedule, --replay",
        )
    if chain and not output:
        raise ConfigError("the chain's report needs -o", hint="give -o NAME.html")
    target = Path(output) if output else Path(str(summary)).with_name("report.html")
    if target.suffix.lower() not in (".html", ".htm"):
        raise ConfigError(
            "the report is an HTML page", value=str(target), hint="give -o a name ending in .html"
        )
    if chain:
        _chain_report(summary, errors_path, identified, schedules, replays, target, force)
    else:
        _replay_page(Path(str(summary)), target, force)
    click.echo(f"report: {target}")


def _chain_report(
    summary: str | None,
    errors_path: str | None,
    identified: str | None,
    schedules: tuple[str, ...],
    replays: tuple[str, ...],
    target: Path,
    force: bool,
) -> None:
    from impplan_cli.files.report_inputs import (
        read_errors,
        read_identified,
        read_replay,
        read_report_schedule,
    )
    from impplan_cli.outputs import check_writable, write_text
    from impplan_cli.report.chain_report import render_chain

    check_writable(target, force=force)
    with progress("Drawing the report"):
        page = render_chain(
            errors=read_errors(errors_path) if errors_path else None,
            identified=read_identified(identified) if identified else None,
            schedules=[read_report_schedule(p) for p in schedules],
            replays=[read_replay(p) for p in ((summary,) if summary else ()) + replays],
        )
    write_text(target, page, force=force)


def _replay_page(path: Path, target: Path, force: bool) -> None:
    import json

    from impplan_cli.errors import ConfigError
    from impplan_cli.outputs import note_input, write_text
    from impplan_cli.report.replay_report import missing_figures, render_html

    note_input(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("no such file", path=path, hint="give a replay's summary.json") from None
    except ValueError as err:
        raise ConfigError("not valid JSON", value=str(err), path=path) from None
    if not isinstance(data, dict) or "axes" not in data or "verdict" not in data:
        raise ConfigError("not a replay summary", path=path, hint="give a replay's summary.json")
    try:
        page = render_html(data, path.parent)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as err:
        raise ConfigError(
            "not a complete replay summary",
            value=f"{type(err).__name__}: {err}",
            path=path,
            hint="give the summary.json a replay wrote, unedited",
        ) from None
    write_text(target, page, force=force)
    if missing := missing_figures(path.parent):
        stderr_console().print(
            f"[yellow]warning[/yellow]: not found beside {path}, so not in the report: "
            + ", ".join(missing)
        )
