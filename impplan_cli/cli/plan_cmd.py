"""``impplan plan``: gain schedules from disturbances, inertia, bounds and limits."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from impplan_cli.cli._common import (
    FINITE,
    Choice,
    FigurePath,
    echo_json,
    force_option,
    json_option,
    print_table,
    progress,
    stderr_console,
    stdout_console,
)
from impplan_cli.cli._logopts import log_options

SIX = "V_X,...,V_YAW"


@click.command(
    "plan",
    epilog=(
        "Example: impplan plan --errors errors.json --inertia-log sample_logs/push-ros2-mcap "
        "--b 0.04,0.04,0.04,0.5236,0.5236,0.5236 -o schedule.json --plot plan.png "
        "(errors.json from impplan errors ... -o errors.json)"
    ),
)
@click.option(
    "--errors",
    "errors_file",
    type=click.Path(dir_okay=False),
    help="x0_max and xdot0_max from an `impplan errors --json` file.",
)
@click.option(
    "--walk-log", type=click.Path(), help="Compute x0_max and xdot0_max from this walking log."
)
@click.option("--x0-max", metavar=SIX, help="Or give x0_max directly (m, rad).")
@click.option("--xdot0-max", metavar=SIX, help="Or give xdot0_max directly (m/s, rad/s).")
@click.option(
    "--inertia-log",
    type=click.Path(),
    help="m(t) from this log's inertia signal; the schedule spans it.",
)
@click.option("--inertia", metavar=SIX, help="Or a constant inertia (kg, kg m^2).")
@click.option(
    "--inertia-matrix",
    type=click.Path(dir_okay=False),
    help="Or the full 6x6 task-space inertia from a YAML/JSON nested list (axis order; "
    "kg, kg m, kg m^2): plan the coupled loop.",
)
@click.option(
    "--bounds",
    type=click.Path(),
    help="b(t): a bounds YAML table, or a log with bounds events.",
)
@click.option("--b", "b_values", metavar=SIX, help="Or constant bounds (m, rad).")
@click.option(
    "--limits",
    type=click.Path(dir_okay=False),
    help="Limits YAML (l_k, u_k, l_d, u_d); default the paper's.",
)
@click.option(
    "--identified",
    type=click.Path(dir_okay=False),
    help="Subtract the intrinsic damping of an `impplan identify --json` file.",
)
@click.option("--ts", type=FINITE, default=0.0025, show_default=True, help="Sampling time, s.")
@click.option(
    "--duration",
    type=FINITE,
    help="Schedule length, s (needed with a constant inertia and a bounds table).",
)
@click.option(
    "--constraint",
    type=Choice(["exact", "linear"]),
    default="exact",
    show_default=True,
    help="Exact worst-case peak (Lambert W) or the paper's linear bound (eq. 20).",
)
@click.option(
    "--zeta",
    type=FINITE,
    default=1.0,
    show_default=True,
    help="Damping ratio: k = d^2 / (4 m zeta^2).",
)
@click.option(
    "--mdot",
    metavar="V|" + SIX,
    help="Constant worst-case inertia rate for eq. 24 (kg/s) instead of the estimate.",
)
@click.option(
    "--mdot-window",
    type=FINITE,
    default=0.1,
    show_default=True,
    help="Smoothing window of the mdot estimate, s.",
)
@click.option(
    "--margin",
    type=FINITE,
    default=1e-3,
    show_default=True,
    help="Relative strict margin of the eq. 24 rate limit.",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(),
    help="Write the schedule: .json, .csv, .npz (long schedules) or .mcap.",
)
@click.option(
    "--ros-params",
    type=click.Path(dir_okay=False),
    help="Write a ROS 2 parameter YAML (constant gains only).",
)
@click.option(
    "--ros-node", default="/**", show_default=True, help="Node name in the ROS 2 parameter file."
)
@click.option(
    "--plot",
    type=FigurePath(),
    help="Figure of m, d, k and b over time (.png/.svg/.pdf).",
)
@click.option(
    "--fail-on",
    type=Choice(["infeasible", "none"]),
    default="none",
    show_default=True,
    help="Exit 1 when b cannot be guaranteed on some samples (infeasible), or never.",
)
@log_options
@json_option
@force_option
def plan_command(**options: Any) -> None:
    """Plan stiffness and damping gains for every control step.

    Per axis and sample, the damping is the least that keeps the worst-case error within
    b for initial errors up to (x0_max, xdot0_max), clipped to the limits (stiffness limits
    act through k = d^2/(4 m)), and slowed down on decreases to keep the time-varying
    system stable (eq. 24). Samples where b cannot be guaranteed are marked, with the peak
    that is guaranteed instead. With --inertia-matrix the six axes are planned as one
    coupled system (K diagonal, D = 2 zeta Lambda # K, every axis' exact worst case at b);
    the per-axis columns are the diagonals. docs/method.md has the math.
    """
    from impplan_cli.api.plan import LogOptions, plan
    from impplan_cli.files.schedule_write import check_ros_node, schedule_format, write_ros_params
    from impplan_cli.naming import parse_six
    from impplan_cli.outputs import check_outputs
    from impplan_cli.signals.profile import parse_signal_option

    force: bool = options["force"]
    output, plot, ros_params = options["output"], options["plot"], options["ros_params"]
    if output and schedule_format(output) == "csv" and options["inertia_matrix"]:
        from impplan_cli.errors import ConfigError

        raise ConfigError(
            "CSV holds per-axis schedules; write .json, .npz or .mcap",
            path=output,
            hint="a coupled plan's damping and inertia are full 6x6 matrices",
        )
    check_outputs(output, plot, ros_params, force=force)
    if ros_params:
        check_ros_node(options["ros_node"])

    def six(name: str, key: str) -> tuple[float, ...] | None:
        text = options[key]
        return None if text is None else parse_six(text, name=name)

    mdot = None
    if options["mdot"] is not None:
        text = options["mdot"]
        mdot = parse_six(text if "," in text else ",".join([text] * 6), name="--mdot")
    log_opts = LogOptions(
        profile=options["profile"],
        overrides=[parse_signal_option(s) for s in options["signals"]],
        distro=options["distro"],
        msg_dirs=options["msg_dirs"],
        strict=options["strict"],
    )
    with progress("Reading") as callback:
        result = plan(
            errors=options["errors_file"],
            walk_log=options["walk_log"],
            x0_max=six("--x0-max", "x0_max"),
            xdot0_max=six("--xdot0-max", "xdot0_max"),
            inertia_log=options["inertia_log"],
            inertia=six("--inertia", "inertia"),
            inertia_matrix=options["inertia_matrix"],
            bounds=options["bounds"],
            b=six("--b", "b_values"),
            limits=options["limits"],
            identified=options["identified"],
            ts=options["ts"],
            duration=options["duration"],
            constraint=options["constraint"],
            zeta=options["zeta"],
            mdot=mdot,
            mdot_window_s=options["mdot_window"],
            margin=options["margin"],
            log_options=log_opts,
            progress=callback,
        )
    from impplan_cli.outputs import output_group

    with output_group():  # the schedule, its plot and its ROS parameters, all or none
        if ros_params:
            write_ros_params(result.schedule, ros_params, node=options["ros_node"], force=force)
            result.outputs["ros_params"] = ros_params
        if output:
            result.write(output, force=force)
        if plot:
            from impplan_cli.report.plan_figure import plot_plan

            plot_plan(result, plot, force=force)
            result.outputs["plot"] = plot
    if output:
        _suggest_npz(Path(output))
    if options["as_json"]:
        echo_json(result.to_json())
    else:
        _render(result)
    if options["fail_on"] == "infeasible" and not result.feasible:
        from impplan_cli.errors import CheckFailed

        raise CheckFailed(
            "the plan is infeasible",
            value=result.infeasible_warning(),
            hint="relax b or the limits as the warning says, or plan without --fail-on",
        )


LARGE_TEXT_BYTES = 100e6
"""A text schedule this large is better written as .npz (docs/replay.md, "Schedule files")."""


def _suggest_npz(path: Path) -> None:
    if path.suffix.lower() in (".json", ".csv") and path.stat().st_size > LARGE_TEXT_BYTES:
        stderr_console().print(
            f"[yellow]note[/yellow]: {path} holds {path.stat().st_size / 1e6:.0f} MB of text; "
            "`-o NAME.npz` writes the same plan in binary, which `impplan replay` reads in a "
            "fraction of the time",
            soft_wrap=True,
        )


def _render(result: Any) -> None:
    from impplan_cli.api.plan import PlanResult
    from impplan_cli.naming import AXES

    assert isinstance(result, PlanResult)
    out, notes = stdout_console(), stderr_console()
    s = result.schedule
    summary = result.axis_summary()
    span = f"t = {s.t[0]:.3f} .. {s.t[-1]:.3f} s, " if len(s) > 1 else ""
    title = (
        f"{s.constraint} constraint, zeta = {s.zeta:g}: {span}{len(s)} "
        f"sample{'s' if len(s) != 1 else ''} at ts = {s.ts:g} s"
        + (" (constant gains)" if s.is_constant() else "")
        + ("; coupled inertia, d and k are the diagonals of D and K" if s.matrices else "")
    )
    caption = (
        "d in N s/m (x y z), N m s/rad (roll pitch yaw); k in N/m, N m/rad; "
        "d*: the constraint's damping before the limits"
        + (
            "; d is the controller's: the planned total (d*, clipped to the limits) minus "
            "d_intrinsic " + " ".join(f"{v:.4g}" for v in s.d_intrinsic)
            if s.d_intrinsic is not None
            else ""
        )
    )
    rows = []
    for axis in AXES:
        e = summary[axis]
        limits = e["limits"]
        rows.append(
            [
                axis,
                _range(e["d"]),
                _range(e["k"]),
                _range(e["d_star"]["exact"]),
                _range(e["d_star"]["linear"]),
                _share(e["at_limit"] - limits.get("rate", 0.0), _names(limits)),
                _share(limits.get("rate", 0.0), ""),
                str(e["infeasible"]) if e["infeasible"] else "-",
                f"{e['peak_over_b_max']:.3f}",
            ]
        )
    cols = ["axis", "d", "k", "d* exact", "d* linear", "at limit", "rate", "infeasible", "peak/b"]
    print_table(out, title, cols, rows, caption=caption)
    for warning in s.inputs.get("disturbance", {}).get("warnings", []):
        notes.print(f"[yellow]warning[/yellow] on x0_max/xdot0_max: {warning}")
    for warning in s.inputs.get("warnings", []):
        notes.print(f"[yellow]warning[/yellow]: {warning}")
    if (infeasible := result.infeasible_warning()) is not None:
        head = "b cannot be guaranteed"
        notes.print(f"[yellow]{head}[/yellow]{infeasible.removeprefix(head)}")
    for what, path in result.outputs.items():
        notes.print(f"{what} written to {path}")


def _range(values: list[float]) -> str:
    lo, hi = values
    # inf == inf, inf - inf is NaN, and a finite value and inf are not "the same" to 1e-9
    close = math.isfinite(hi) and abs(hi - lo) <= 1e-9 * max(abs(hi), 1.0)
    return f"{lo:.4g}" if lo == hi or close else f"{lo:.4g}-{hi:.4g}"


def _names(limits: dict[str, float]) -> str:
    names = [n for n in limits if n not in ("none", "rate")]
    return f" ({', '.join(names)})" if names else ""


def _share(value: float, extra: str) -> str:
    if value <= 0.0:
        return "-"
    return (f"{100 * value:.1f} %" if value >= 1e-3 else "<0.1 %") + extra
