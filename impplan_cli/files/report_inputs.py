"""The inputs of ``impplan report``: the JSON outputs of ``errors``, ``identify``, ``plan``
and ``replay``, each recognised by its content and checked to be the kind it is given as.

A file of another kind is one :class:`~impplan_cli.errors.ConfigError` naming the file, what
it is and which option takes it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from impplan_cli.errors import ConfigError
from impplan_cli.files.textfile import load_json
from impplan_cli.naming import AXES

if TYPE_CHECKING:
    from impplan_cli.core.planning.schedule import Schedule

KINDS = {
    "errors": ("the errors of `impplan errors LOG -o FILE.json`", "--errors"),
    "identify": ("the result of `impplan identify LOG -o FILE.json`", "--identified"),
    "schedule": ("a schedule (`impplan plan -o FILE.json`)", "--schedule"),
    "replay": ("a replay's summary.json (`impplan replay LOG -o DIR`)", "--replay"),
    "replay-fleet": ("the summary.json of a replay of several logs", "--replay"),
    "plan": ("the --json summary of `impplan plan`, without the series", None),
    "inspect": ("the --json output of `impplan inspect`", None),
    "simulate": ("the --json output of `impplan simulate`", None),
}
"""Each kind a JSON output can be: what it is, and the ``impplan report`` option that takes it."""


class ReportInput(NamedTuple):
    """One file given to ``impplan report``.

    Attributes:
        path: The file (a replay's ``summary.json`` when its folder was given).
        data: Its JSON; for a schedule, the :class:`Schedule` read from it.
    """

    path: Path
    data: Any


def kind_of(data: Any) -> str | None:
    """Which command's output ``data`` is (a key of :data:`KINDS`), or None."""
    if not isinstance(data, Mapping):
        return None
    fmt = data.get("format")
    if isinstance(fmt, str) and fmt.startswith("impplan-schedule/"):
        return "schedule"
    if "verdict" in data and "counts" in data and "logs" in data:
        return "replay-fleet"
    if "verdict" in data and "axes" in data:
        return "replay"
    if "x0_max" in data and "xdot0_max" in data:
        return "errors"
    if "axes" in data and "method" in data and "source" in data:
        return "identify"
    if "constraint" in data and "feasible" in data and "axes" in data:
        return "plan"
    if "topics" in data and "message_count" in data:
        return "inspect"
    if "scenario" in data and "truth" in data:
        return "simulate"
    if {"ts", "t", "axes"} <= set(data):
        return "schedule"  # hand-written, without a format tag
    return None


def _expect(data: Any, want: tuple[str, ...], path: Path) -> None:
    """Refuse ``data`` unless it is one of the kinds ``want``."""
    kind = kind_of(data)
    if kind in want:
        return
    what, option = KINDS[want[0]]
    if kind is None:
        raise ConfigError(
            f"not {what}",
            value="no impplan output has its keys",
            path=path,
            hint=f"give {option} {what}",
        )
    is_what, its_option = KINDS[kind]
    hint = f"give it to {its_option}" if its_option else f"give {option} {what}"
    raise ConfigError(f"this is {is_what}, not {what}", path=path, hint=hint)


def _again(err: ConfigError, path: Path) -> ConfigError:
    return ConfigError(err.what, value=err.value, hint=err.hint, path=path)


def _read_checked(path: str | Path, kind: str, check: Callable[[Any], object]) -> ReportInput:
    """The JSON at ``path``, refused unless it is ``kind`` and passes ``check`` (which raises
    :class:`ConfigError`; the error then names the file)."""
    path = Path(path)
    data = load_json(path)
    _expect(data, (kind,), path)
    try:
        check(data)
    except ConfigError as err:
        raise _again(err, path) from None
    return ReportInput(path, data)


def read_errors(path: str | Path) -> ReportInput:
    """An ``impplan errors`` JSON (one log or several), checked as the planner checks it.

    Raises:
        ConfigError: Not that JSON, or its ``x0_max``/``xdot0_max`` are not six numbers >= 0.
    """
    from impplan_cli.files.plan_inputs import load_errors_file

    return _read_checked(path, "errors", load_errors_file)


def read_identified(path: str | Path) -> ReportInput:
    """An ``impplan identify`` JSON, checked as the planner checks it.

    Raises:
        ConfigError: Not that JSON, or an axis without a non-negative ``d_intrinsic``.
    """
    from impplan_cli.files.plan_inputs import load_identified

    return _read_checked(path, "identify", load_identified)


def read_report_schedule(path: str | Path) -> ReportInput:
    """A schedule file (.json, .csv, .npz, .mcap) as :class:`Schedule`; a JSON file of another
    command is refused by what it is.

    Raises:
        ConfigError: As :func:`~impplan_cli.files.schedule_read.read_schedule`, or the JSON of
            another command.
    """
    from impplan_cli.files.schedule_read import read_schedule, schedule_from_json

    path = Path(path)
    schedule: Schedule
    if path.suffix.lower() == ".json":
        data = load_json(path)
        _expect(data, ("schedule",), path)
        schedule = schedule_from_json(data, path)
    else:
        schedule = read_schedule(path)
    return ReportInput(path, schedule)


def read_replay(path: str | Path) -> ReportInput:
    """A replay's ``summary.json``, or the folder ``impplan replay -o`` wrote it in (one log
    or several).

    Raises:
        ConfigError: No summary there, not a replay's, or an axis without its verdict.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "summary.json"
    data = load_json(path)
    _expect(data, ("replay", "replay-fleet"), path)
    axes = data["axes"]
    if not isinstance(axes, Mapping):
        raise ConfigError("'axes' of a replay summary must be a mapping", path=path)
    for axis in AXES:
        row = axes.get(axis)
        key = "verdict" if kind_of(data) == "replay" else "pass"
        if not isinstance(row, Mapping) or key not in row:
            raise ConfigError(
                f"axis {axis} has no {key!r}",
                path=path,
                hint="give the summary.json a replay wrote, unedited",
            )
    return ReportInput(path, data)
