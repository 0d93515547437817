"""What every part of ``impplan plan`` shares: the options checked, values per axis, how logs
are read.

May import ``core``, ``signals`` and the shared modules.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from impplan_cli.core.planning.peaks import CONSTRAINTS
from impplan_cli.errors import ConfigError
from impplan_cli.signals.profile import Profile, SignalSpec
from impplan_cli.signals.series import ProgressCallback

FloatArray = NDArray[np.float64]
PerAxis = ArrayLike | Mapping[str, float]
"""Six values in axis order, or a mapping axis -> value (as the JSON outputs key them)."""
LOG_SUFFIXES = (".mcap", ".bag", ".db3")

MIN_ZETA, MAX_ZETA = 0.01, 100.0
"""The damping ratios planned for: below, a response that rings for a hundred periods (and a
stiffness ``d^2 / (4 zeta^2 m)`` that overflows); above, a creep no schedule needs, whose peak
formula loses all precision."""


@dataclass(frozen=True)
class LogOptions:
    """How to read logs: a profile, single-signal overrides, type definitions."""

    profile: Profile | str | Path | None = None
    overrides: Sequence[tuple[str, SignalSpec]] = ()
    distro: str = "humble"
    msg_dirs: Sequence[str | Path] = ()
    strict: bool = False
    """Refuse a log that is not whole instead of reading what is there."""


def check_options(
    *, ts: float, constraint: str, zeta: float, duration: float | None, mdot_window_s: float
) -> None:
    """Refuse a sampling time, constraint, damping ratio, duration or window out of range.

    Raises:
        ConfigError: The first value out of range, with what it may be.
    """
    if not (math.isfinite(ts) and ts > 0.0):
        raise ConfigError("--ts must be > 0", value=ts, hint="e.g. --ts 0.0025 for 400 Hz")
    if constraint not in CONSTRAINTS:
        raise ConfigError("unknown constraint", value=constraint, hint="use exact or linear")
    if not (isinstance(zeta, int | float) and MIN_ZETA <= zeta <= MAX_ZETA):
        raise ConfigError(
            f"--zeta must be a damping ratio in [{MIN_ZETA:g}, {MAX_ZETA:g}]",
            value=zeta,
            hint="1 is critical damping (the paper's)",
        )
    if duration is not None and not (math.isfinite(duration) and duration >= 0.0):
        raise ConfigError("--duration must be >= 0", value=duration)
    if not (math.isfinite(mdot_window_s) and mdot_window_s >= 0.0):
        raise ConfigError(
            "--mdot-window must be >= 0 s", value=mdot_window_s, hint="0 takes no average"
        )


def six(value: PerAxis, name: str) -> FloatArray:
    """Six values in axis order, from an array-like or a mapping axis -> value (as the JSON
    outputs key them)."""
    from impplan_cli.files.plan_inputs import six_numbers
    from impplan_cli.naming import check_six

    if isinstance(value, Mapping):
        return np.array(six_numbers(value, name=name, allow_inf=True))
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=np.float64)).ravel()
    except (TypeError, ValueError):
        raise ConfigError(
            f"{name} must be six numbers (or a mapping axis -> number)", value=repr(value)
        ) from None
    return np.array(check_six(arr.tolist(), name=name))


def json_of(source: Any, name: str) -> str | Path | Mapping[str, Any]:
    """A file, a JSON mapping, or a result's JSON (``to_json()``), as the loaders take them."""
    if isinstance(source, (str, Path, Mapping)):
        return source
    to_json = getattr(source, "to_json", None)
    if not callable(to_json):
        raise ConfigError(
            f"{name} must be a file, its JSON as a mapping, or a result",
            value=type(source).__name__,
        )
    out: Mapping[str, Any] = to_json()
    return out


def is_log(path: str | Path) -> bool:
    """Whether ``path`` names a log (a folder or a log's suffix) rather than a table."""
    p = Path(path)
    return p.is_dir() or p.suffix.lower() in LOG_SUFFIXES


def load_log(
    path: str | Path,
    opts: LogOptions,
    progress: ProgressCallback | None,
    keys: tuple[str, ...] = ("inertia", "events"),
    inputs: dict[str, Any] | None = None,
    optional: tuple[str, ...] = (),
) -> Any:
    """The companion signals ``keys`` of a log (:func:`~impplan_cli.signals.load.load_companions`),
    noting in ``inputs`` what was recovered of a log that is not whole, and, among its
    warnings, the profile's entries of ``optional`` keys whose topics the log lacks."""
    from impplan_cli.signals.load import load_companions, source_notes

    data = load_companions(
        path,
        keys=keys,
        profile=opts.profile,
        overrides=opts.overrides,
        distro=opts.distro,
        msg_dirs=opts.msg_dirs,
        progress=progress,
        strict=opts.strict,
        optional=optional,
    )
    if inputs is not None:
        note_recovered(data.path, data.recovered, inputs)
        warn(inputs, *(f"{data.path.name}: {note}" for note in source_notes(data.source)))
    return data


def note_recovered(
    path: Path, recovered: Sequence[Any], inputs: dict[str, Any], *, warn: bool = True
) -> None:
    """Keep what was read of a log that is not whole in ``inputs["recovered"]``, and (unless
    the log's own warnings say it already) its notes in ``inputs["warnings"]``."""
    from impplan_cli.signals.load import recovered_json

    for entry in recovered_json(path, recovered):
        if entry not in inputs.setdefault("recovered", []):
            inputs["recovered"].append(entry)
            if warn:
                inputs.setdefault("warnings", []).append(f"{path.name}: {entry['note']}")


def warn(inputs: dict[str, Any], *texts: str) -> None:
    """Add ``texts`` to the plan's warnings (``inputs["warnings"]``)."""
    inputs.setdefault("warnings", []).extend(texts)
