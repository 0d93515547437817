"""``impplan inspect``: what is in a log."""

from __future__ import annotations

import click

from impplan_cli.cli._common import (
    echo_json,
    json_option,
    progress,
    stderr_console,
    stdout_console,
)
from impplan_cli.cli._logopts import type_options


@click.command(
    "inspect",
    epilog="Example: impplan inspect sample_logs/walk-rough.mcap --json",
)
@click.argument("log", type=click.Path())
@json_option
@type_options
def inspect_command(
    log: str, as_json: bool, distro: str, msg_dirs: tuple[str, ...], strict: bool
) -> None:
    """Show what is in LOG: format, duration, topics with type, count, rate and largest gap,
    and which topics can serve which signal.

    LOG is an MCAP file, a ROS 1 bag or a ROS 2 bag directory (sqlite3 or mcap storage).
    """
    from impplan_cli.api.inspect import inspect_log

    with progress("Reading") as callback:
        result = inspect_log(
            log, distro=distro, msg_dirs=msg_dirs, progress=callback, strict=strict
        )
    for warning in result.warnings:
        stderr_console().print(f"[yellow]warning[/yellow]: {warning}", soft_wrap=True)
    if as_json:
        echo_json(result.to_json())
        return
    from rich.table import Table

    console = stdout_console()
    js = result.to_json()
    console.print(f"[bold]{result.path}[/bold]")
    profile = f" (profile {result.profile})" if result.profile else ""
    console.print(f"format      {result.format}{profile}, {result.size_bytes / 1e6:.1f} MB")
    console.print(f"duration    {result.duration_s:.3f} s, {js['start']} .. {js['end']}")
    console.print(f"messages    {result.message_count}")
    if result.definitions != "stored":
        console.print(
            f"definitions none stored: read with {result.definitions}'s standard types "
            "(--distro; --msg-dir for custom types)",
            soft_wrap=True,
        )
    table = Table(show_edge=False, header_style="bold")
    for col in ("topic", "type", "count", "rate Hz", "largest gap s", "can serve"):
        table.add_column(
            col, justify="right" if col in {"count", "rate Hz", "largest gap s"} else "left"
        )
    for t in result.topics:
        serves = ", ".join(t.serves)
        if t.name in result.fields:  # a custom type: its poses and twists, by field path
            serves = ", ".join(
                f"{kind} at :{path}"
                for kind, paths in result.fields[t.name].items()
                for path in paths
            )
        elif t.name in result.undecodable:
            serves = "? (cannot be decoded)"
        table.add_row(
            t.name,
            t.msgtype.replace("/msg/", "/"),
            str(t.count),
            "-" if t.rate_hz is None else f"{t.rate_hz:.1f}",
            "-" if t.largest_gap_s is None else f"{t.largest_gap_s:.4f}",
            serves,
        )
    console.print(table)
    if result.detected or result.ambiguous or result.needs_transform:
        console.print("signals detected without a profile:")
    else:
        console.print(
            "signals detected without a profile: none (no topic of a standard pose, twist or "
            "vector type; map custom messages with a profile's field: paths, docs/profiles.md)",
            soft_wrap=True,
        )
    for key, spec in result.detected.items():
        extra = f" ({spec['frame']} frame)" if "frame" in spec else ""
        console.print(f"  {key:16s} {spec['topic']}{extra}")
    for key, names in result.ambiguous.items():
        console.print(
            f"  {key:16s} not detected: several candidates ({', '.join(names)}); choose one with "
            f"--signal {key}=TOPIC or a profile",
            soft_wrap=True,
        )
    for key, topic in result.needs_transform.items():
        pairs = result.tf_frames.get(topic) or ["PARENT -> CHILD"]
        example = pairs[0].replace(" -> ", ",")
        console.print(
            f"  {key:16s} not detected: {topic} is a tf topic; name its transform with "
            f"--signal {key}={topic}@{example} or a profile's parent: and child:",
            soft_wrap=True,
        )
    for topic, pairs in result.tf_frames.items():
        shown = ", ".join(pairs) if pairs else "none found"
        console.print(
            f"tf frames on {topic} (a profile's parent -> child): {shown}", soft_wrap=True
        )
    for topic, found in result.fields.items():
        kind, paths = next(iter(found.items()))
        console.print(
            f"custom type on {topic}: give a field path, e.g. --signal measured.{kind}="
            f"{topic}:{paths[0]} (or a profile's field:)",
            soft_wrap=True,
        )
    if result.undecodable:
        console.print(
            f"cannot decode {', '.join(result.undecodable)}: no definition of their types "
            "(give --msg-dir DIR with their .msg files)",
            soft_wrap=True,
        )
    if result.metadata:
        console.print(f"metadata    {', '.join(sorted(result.metadata))}")
