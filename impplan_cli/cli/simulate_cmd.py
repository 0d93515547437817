"""``impplan simulate``: write realistic logs with known ground truth."""

from __future__ import annotations

from typing import Any

import click

from impplan_cli.cli._common import (
    FINITE,
    Choice,
    echo_json,
    force_option,
    json_option,
    progress,
    stderr_console,
    stdout_console,
)

SCENARIO_HELP = "walk-rough, identify, crawl, bound-change, push or walk-coupled"


@click.command(
    "simulate",
    epilog=(
        "Example: impplan simulate walk-rough -o walk.mcap --duration 120 --seed 7 "
        "--truth-json walk-truth.json"
    ),
)
@click.argument("scenario", metavar="SCENARIO")
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(),
    help="The log to write (a directory for ROS 2 bags).",
)
@click.option(
    "--format",
    "fmt",
    type=Choice(["mcap", "ros2-sqlite3", "ros2-mcap", "ros1"]),
    help="Container format [default: from the suffix: .mcap MCAP, .bag ROS 1, else ros2-sqlite3].",
)
@click.option("--seed", type=click.IntRange(min=0), help="Seed of the terrain, turns and noise.")
@click.option("--duration", "duration_s", type=FINITE, help="Length of the log, s.")
@click.option(
    "--config",
    type=click.Path(dir_okay=False),
    help="YAML overriding the scenario parameters (defaults: impplan_cli/data/scenarios.yaml).",
)
@click.option(
    "--truth-json", type=click.Path(dir_okay=False), help="Also write the ground truth here."
)
@click.option(
    "--compression",
    type=Choice(["none", "zstd", "lz4", "bz2"]),
    help="Container compression [default: zstd for MCAP, none for bags].",
)
@click.option(
    "--protocol",
    type=Choice(["hold", "step", "push", "damped"]),
    help="identify only: how each trial starts: hold (held, released), step (the tracked "
    "reference steps back), push (a push from rest), damped (hold with controller damping) "
    "[default: hold].",
)
@json_option
@force_option
def simulate_command(
    scenario: str,
    output: str,
    fmt: str | None,
    seed: int | None,
    duration_s: float | None,
    config: str | None,
    truth_json: str | None,
    compression: str | None,
    protocol: str | None,
    as_json: bool,
    force: bool,
) -> None:
    """Simulate SCENARIO and write it as a log with its ground truth.

    SCENARIO is one of walk-rough, identify, crawl, bound-change, push, walk-coupled
    (docs/simulate.md).
    The log carries the measured state, the reference, the gains, the inertia and events at
    400 Hz, and the ground truth (true intrinsic damping, inertia, and x0_max and xdot0_max
    of the noise-free error) on /impplan_truth and as metadata.
    """
    from impplan_cli.api.simulate import simulate
    from impplan_cli.errors import ConfigError

    if duration_s is not None and not duration_s > 0:
        raise ConfigError("--duration must be positive", value=duration_s, hint="give seconds")
    from impplan_cli.outputs import output_group

    with progress(f"Simulating {scenario}") as callback, output_group():
        result = simulate(
            scenario,
            output,
            fmt=fmt,
            seed=seed,
            duration_s=duration_s,
            config=config,
            truth_json=truth_json,
            force=force,
            compression=compression,  # type: ignore[arg-type]
            progress=callback,
            protocol=protocol,
        )
    if as_json:
        echo_json(result.to_json())
        return
    _render(result)


def _render(result: Any) -> None:
    from rich.table import Table

    from impplan_cli.naming import AXES, unit

    truth = result.truth
    table = Table(
        title=(
            f"{result.scenario} (seed {result.seed}): {result.samples} samples, "
            f"{result.duration_s:.2f} s -> {result.path} ({result.format.value})"
        ),
        header_style="bold",
        show_edge=False,
    )
    for col in ("axis", "m", "d_intrinsic", "x0_max (true)", "xdot0_max (true)"):
        table.add_column(col, justify="left" if col == "axis" else "right")
    for i, axis in enumerate(AXES):
        table.add_row(
            axis,
            f"{truth['m'][i]:g} {unit('m', axis)}",
            f"{truth['d_intrinsic'][i]:g} {unit('d', axis)}",
            f"{truth['x0_max'][i]:.5f} {unit('x0_max', axis)}",
            f"{truth['xdot0_max'][i]:.5f} {unit('xdot0_max', axis)}",
        )
    stdout_console().print(table)
    notes = stderr_console()
    notes.print(
        f"{sum(result.messages.values())} messages written (took {result.elapsed_s:.1f} s); "
        f"noise {'on' if truth['noise'] else 'off'}"
    )
    if result.truth_json is not None:
        notes.print(f"ground truth written to {result.truth_json}")
