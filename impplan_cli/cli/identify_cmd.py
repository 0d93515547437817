"""``impplan identify``: intrinsic mass and damping by least squares over displacement trials."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from impplan_cli.cli._common import (
    dumps,
    echo_json,
    force_option,
    json_option,
    progress,
    stderr_console,
    stdout_console,
)
from impplan_cli.cli._fleetopts import pool_options, scheduler_address
from impplan_cli.cli._logopts import log_options

if TYPE_CHECKING:
    from impplan_cli.signals.profile import Profile

MAX_REJECTED_SHOWN = 20


@click.command(
    "identify",
    epilog=(
        "Example: impplan identify sample_logs/identify.mcap -o identified.json "
        "--plot identify_plots (then: impplan plan ... --identified identified.json)"
    ),
)
@click.argument("logs", nargs=-1, required=True, type=click.Path())
@log_options
@click.option(
    "--axes",
    default="x,y,z",
    show_default=True,
    help="Axes to identify, comma-separated (or `all`).",
)
@click.option(
    "--trials",
    "trials_file",
    type=click.Path(dir_okay=False),
    help="Trials table (CSV or YAML: axis, start, end, k; optional x0, trial, log) "
    "instead of detecting the trials from events or gains.",
)
@click.option(
    "--mass",
    metavar="M|AXIS=M,...",
    help="Fix the mass (kg, kg m^2) and fit d_intrinsic only: one value for every axis or "
    "per axis, e.g. x=30,y=30. Needed when an axis has a single stiffness value.",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    help="Write the result JSON (the input of `impplan plan --identified`).",
)
@click.option(
    "--plot",
    "plot_dir",
    type=click.Path(file_okay=False),
    help="Write figures to this folder: measured vs fitted responses and residuals per axis.",
)
@pool_options
@json_option
@force_option
def identify_command(
    logs: tuple[str, ...],
    profile: Profile | str | None,  # a Profile with --time (see log_options)
    signals: tuple[str, ...],
    distro: str,
    msg_dirs: tuple[str, ...],
    strict: bool,
    axes: str,
    trials_file: str | None,
    mass: str | None,
    output: str | None,
    plot_dir: str | None,
    jobs: int | None,
    scheduler: str | None,
    as_json: bool,
    force: bool,
) -> None:
    """Identify the intrinsic mass m and damping d_intrinsic of each axis from LOGS.

    Trials are free responses with the damping gain at 0 and a known stiffness k: the
    base is displaced, held and released (paper Sec. V-A). They are found from a
    --trials table, else trial_start/trial_end events, else spans of d = 0 in the logged
    gains. One m and one d_intrinsic per axis are fitted over all accepted trials of all
    logs, by an integrated-ODE linear least squares refined by output error; both are
    reported with 95 % intervals, NRMSE fits and a leave-one-stiffness-out
    cross-validation (docs/identify.md). Several logs are read in parallel (--jobs, or a Dask
    cluster with --scheduler; docs/fleet.md).
    """
    from impplan_cli.api.identify import identify
    from impplan_cli.naming import parse_axes
    from impplan_cli.outputs import check_outputs, output_group, write_text
    from impplan_cli.signals.profile import parse_signal_option

    axis_list = parse_axes(axes)
    masses = _parse_mass(mass, axis_list)
    check_outputs(output, plot_dir, force=force)
    overrides = [parse_signal_option(s) for s in signals]
    with progress("Reading") as callback:
        result = identify(
            list(logs),
            profile=profile,
            axes=axis_list,
            trials_file=trials_file,
            mass=masses,
            overrides=overrides,
            distro=distro,
            msg_dirs=msg_dirs,
            progress=callback,
            strict=strict,
            jobs=jobs,
            scheduler=scheduler_address(jobs, scheduler),
        )
    js = result.to_json()
    figures: list[Path] = []
    with output_group():  # the figures and the result, all or none
        if plot_dir:
            from impplan_cli.report.identify_figures import plot_identification

            figures = plot_identification(result, plot_dir, force=force)
        if output:
            write_text(output, dumps(js) + "\n", force=force)
    if as_json:
        echo_json(js)
        return
    _render(result, output, figures)


def _parse_mass(text: str | None, axes: tuple[str, ...]) -> float | dict[str, float] | None:
    from impplan_cli.errors import ConfigError
    from impplan_cli.naming import AXES

    if text is None:
        return None
    text = text.strip()
    try:
        if "=" not in text:
            return float(text)
        out: dict[str, float] = {}
        for part in text.split(","):
            name, _, value = part.partition("=")
            name = name.strip()
            if name not in AXES:
                raise ConfigError("--mass names an unknown axis", value=name, hint=_mass_hint())
            if name in out:
                raise ConfigError(
                    "--mass gives an axis twice", value=name, hint="give each axis once"
                )
            out[name] = float(value)
    except ValueError:
        raise ConfigError(
            "--mass must be a number or AXIS=NUMBER pairs", value=text, hint=_mass_hint()
        ) from None
    del axes
    return out


def _mass_hint() -> str:
    return "e.g. --mass 30 or --mass x=30,y=30,z=31"


def _render(result: Any, output: str | None, figures: list[Path]) -> None:
    from rich.table import Table

    from impplan_cli.api.identify import IdentifyResult
    from impplan_cli.naming import unit

    assert isinstance(result, IdentifyResult)
    out, notes = stdout_console(), stderr_console()
    for log in result.logs:
        det = log.detection
        by_protocol: dict[str, int] = {}
        for tr in det.trials:
            by_protocol[tr.protocol] = by_protocol.get(tr.protocol, 0) + 1
        how = ", ".join(f"{n} {name}" for name, n in by_protocol.items())
        notes.print(
            f"{log.path.name}: {len(det.trials)} trials accepted{f' ({how})' if how else ''}, "
            f"{len(det.rejected)} rejected (from {log.origin})"
        )
        for note in log.notes:
            notes.print(f"  [yellow]note[/yellow] {note}")
    found = Table(title="Trials per axis and stiffness", header_style="bold", show_edge=False)
    for col in ("axis", "k", "found", "accepted", "rejected"):
        found.add_column(col, justify="left" if col in ("axis", "rejected") else "right")
    rows: dict[tuple[str, float], list[int]] = {}
    reasons: dict[tuple[str, float], dict[str, int]] = {}
    for log in result.logs:
        for tr in log.detection.trials:
            rows.setdefault((tr.axis, tr.k), [0, 0])[0] += 1
        for rej in log.detection.rejected:
            key = (rej.span.axis, rej.span.k)
            rows.setdefault(key, [0, 0])[1] += 1
            reasons.setdefault(key, {}).setdefault(rej.reason, 0)
            reasons[key][rej.reason] += 1
    from impplan_cli.naming import AXES

    for axis, k in sorted(rows, key=lambda key: (AXES.index(key[0]), key[1])):
        ok, bad = rows[(axis, k)]
        why = ", ".join(f"{n} {r}" for r, n in reasons.get((axis, k), {}).items())
        found.add_row(axis, f"{k:g} {unit('k', axis)}", str(ok + bad), str(ok), why or "-")
    out.print(found)

    table = Table(
        title="Identified (output error; linear estimate below each)",
        header_style="bold",
        show_edge=False,
    )
    for col in ("axis", "m", "95 % CI", "d_intrinsic", "95 % CI", "fit %", "CV fit %", "trials"):
        table.add_column(col, justify="left" if col == "axis" else "right")
    for axis, res in result.axes.items():
        for est, label in ((res.fit.output_error, axis), (res.fit.linear, "  linear")):
            m_unit, d_unit = unit("m", axis), unit("d", axis)
            fixed = " (fixed)" if est.m_fixed else ""
            m_text, m_ci = _with_interval(est.m, est.m_ci95)
            d_text, d_ci = _with_interval(est.d_intrinsic, est.d_intrinsic_ci95)
            table.add_row(
                label,
                f"{m_text} {m_unit}{fixed}",
                "-" if est.m_fixed else m_ci,
                f"{d_text} {d_unit}",
                d_ci,
                f"{est.fit_percent:.2f}",
                "-" if est.cv is None else f"{est.cv.fit_percent:.2f}",
                str(len(res.fit.trials)) if label == axis else "",
            )
    out.print(table)
    for axis, res in result.axes.items():
        if res.d_c_values == [0.0]:
            continue
        d_unit = unit("d", axis)
        parts = []
        for d_c in res.d_c_values:
            total, ci = res.d_total(d_c)
            text, ci_text = _with_interval(total, ci)
            parts.append(f"d_c {d_c:g}: d_total {text} ({ci_text})")
        out.print(f"{axis}: d_intrinsic = d_total - d_c; " + "; ".join(parts) + f" {d_unit}")

    implied = Table(title="Implied per stiffness", header_style="bold", show_edge=False)
    for col in ("axis", "k", "zeta", "omega_n [rad/s]", "fit %", "held-out fit %"):
        implied.add_column(col, justify="left" if col == "axis" else "right")
    for axis, res in result.axes.items():
        for row in res.to_json([log.path for log in result.logs])["by_k"]:
            cv = row["cv_fit_percent"]
            implied.add_row(
                axis,
                f"{row['k']:g} {unit('k', axis)}",
                f"{row['zeta']:.4f}",
                f"{row['omega_n']:.4f}",
                f"{row['fit_percent']:.2f}",
                "-" if cv is None else f"{cv:.2f}",
            )
    out.print(implied)

    rejected = [r for log in result.logs for r in log.detection.rejected]
    for rej in rejected[:MAX_REJECTED_SHOWN]:
        name = result.logs[rej.span.source].path.name
        label = f" trial {rej.span.label}" if rej.span.label else ""
        notes.print(
            f"[yellow]rejected[/yellow] {name}{label} {rej.span.axis} k={rej.span.k:g} at "
            f"t = {rej.span.start_s:.3f} s: {rej.reason} ({rej.detail})"
        )
    if len(rejected) > MAX_REJECTED_SHOWN:
        notes.print(f"... and {len(rejected) - MAX_REJECTED_SHOWN} more rejected (see --json)")
    for axis, why in result.skipped.items():
        notes.print(f"[yellow]axis {axis} not identified[/yellow]: {why}")
    for warning in result.warnings:
        notes.print(f"[yellow]warning[/yellow]: {warning}")
    if output:
        notes.print(f"result written to {output}")
    for fig in figures:
        notes.print(f"figure written to {fig}")


def _with_interval(value: float, ci: tuple[float, float]) -> tuple[str, str]:
    """``value`` and its interval ``lo .. hi`` to the decimals that give the interval's
    half-width two significant digits (4 significant digits when it has no width)."""
    half = 0.5 * (ci[1] - ci[0])
    if not (math.isfinite(half) and half > 0.0 and math.isfinite(value)):
        return f"{value:.4g}", f"{ci[0]:.4g} .. {ci[1]:.4g}"
    places = max(0, 1 - math.floor(math.log10(half)))
    return f"{value:.{places}f}", f"{ci[0]:.{places}f} .. {ci[1]:.{places}f}"
