"""``impplan errors`` as a library function: :func:`compute_errors`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.core.tracking.errors import ErrorFrame, ErrorMaxima
from impplan_cli.errors import ConfigError, SignalError
from impplan_cli.naming import AXES, per_axis_text
from impplan_cli.report.jsonout import json_object
from impplan_cli.signals.load import (
    TrackingData,
    check_window,
    load_tracking,
    recovered_json,
    source_notes,
)
from impplan_cli.signals.not_whole import tells_not_whole
from impplan_cli.signals.profile import Profile, SignalSpec
from impplan_cli.signals.series import ProgressCallback

SHORT_WINDOW_S = 1.0
"""A window shorter than this (s) is warned about: a few steps of walking at least."""


def repeated_text(key: str, count: int) -> str:
    """The note on a signal's samples that share a stamp with the next and differ from it."""
    return (
        f"repeated stamps in {key}: {count} samples share their stamp with the next one and "
        "differ from it; the last of each was used"
    )


@dataclass(frozen=True)
class ErrorsResult:
    """Per-axis worst-case tracking errors of a log (paper: x̃0,max, ẋ0,max).

    Attributes:
        data: The tracking data the maxima come from (time series for plots).
        maxima: The maxima and their times.
        window: (t0, t1) of the samples used, s from the log's first message.
        percentile: The percentile used instead of the maximum, or None.
    """

    data: TrackingData
    maxima: ErrorMaxima
    window: tuple[float, float]
    percentile: float | None

    def __repr__(self) -> str:
        m = self.maxima
        return (
            f"ErrorsResult({self.data.path.name}: t = {self.window[0]:.3f} .. "
            f"{self.window[1]:.3f} s, {m.samples} samples; x0_max: "
            f"{per_axis_text(m.x0_max, 'x0_max')}; xdot0_max: "
            f"{per_axis_text(m.xdot0_max, 'xdot0_max')}; {len(self.warnings)} warning(s))"
        )

    @property
    def warnings(self) -> list[str]:
        """What makes the figures doubtful as the planner's inputs: a window too short, and
        samples that share a stamp and differ (one of each pair was not used)."""
        out = []
        span = self.window[1] - self.window[0]
        if span < SHORT_WINDOW_S:
            out.append(
                f"the window holds {self.maxima.samples} samples over {span:.3f} s: maxima of so "
                "short a stretch can underestimate the walking errors (and give too soft gains)"
            )
        for key, spec in self.data.source.items():
            if isinstance(spec, dict) and spec.get("repeated_stamps"):
                out.append(repeated_text(key, spec["repeated_stamps"]))
        m = self.maxima
        if not np.any(m.x0_max):
            out.append(
                "every position and orientation error is zero: the measured and the reference pose "
                "are the same motion (one signal read twice?), and a plan from them has no "
                "disturbance to bound"
            )
        return [r.note for r in self.data.recovered] + out + source_notes(self.data.source)

    @property
    def x0_max(self) -> np.ndarray:
        """(6,) max |x| per axis, m / rad."""
        return self.maxima.x0_max

    @property
    def xdot0_max(self) -> np.ndarray:
        """(6,) max |xdot| per axis, m/s / rad/s."""
        return self.maxima.xdot0_max

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan errors --json`` (SI units)."""
        m = self.maxima
        return json_object(
            {
                "log": str(self.data.path),
                "axes": list(AXES),
                "x0_max": dict(zip(AXES, m.x0_max.tolist(), strict=True)),
                "xdot0_max": dict(zip(AXES, m.xdot0_max.tolist(), strict=True)),
                "t_peak": {
                    "x0_max": dict(zip(AXES, m.t_x0.tolist(), strict=True)),
                    "xdot0_max": dict(zip(AXES, m.t_xdot0.tolist(), strict=True)),
                },
                "window": list(self.window),
                "samples": m.samples,
                "percentile": self.percentile,
                "signals": self.data.source,
                "gaps": [
                    {"signal": g.signal, "t0": g.t0, "t1": g.t1, "duration": g.duration}
                    for g in self.data.gaps
                ],
                "units": {
                    "x0_max": ["m"] * 3 + ["rad"] * 3,
                    "xdot0_max": ["m/s"] * 3 + ["rad/s"] * 3,
                },
                "warnings": self.warnings,
                "recovered": recovered_json(self.data.path, self.data.recovered),
            }
        )


@tells_not_whole
def compute_errors(
    log_path: str | Path,
    *,
    profile: Profile | str | Path | None = None,
    overrides: Sequence[tuple[str, SignalSpec]] = (),
    start_s: float | None = None,
    end_s: float | None = None,
    percentile: float | None = None,
    frame: ErrorFrame = "world",
    distro: str = "humble",
    msg_dirs: Sequence[str | Path] = (),
    progress: ProgressCallback | None = None,
    strict: bool = False,
) -> ErrorsResult:
    """Per-axis maxima of |position error| and |velocity error| of a walking log.

    Args:
        log_path: The log.
        profile: Profile, profile file, or None to detect standard types.
        overrides: Single-entry overrides of the profile.
        start_s, end_s: Window in s from the log's first message.
        percentile: Use the P-th percentile of the absolute values instead of the maximum.
        frame: Frame of the errors: ``world``, ``base`` or ``heading``.
        distro, msg_dirs: Type definitions (see :func:`impplan_cli.logs.reader.open_log`).
        progress: Progress callback.
        strict: Refuse a log that is not whole instead of reading what is there.
    """
    if percentile is not None and not 0.0 < percentile <= 100.0:
        raise ConfigError("--percentile must be in (0, 100]", value=percentile)
    check_window(start_s, end_s)
    data = load_tracking(
        log_path,
        profile=profile,
        overrides=overrides,
        start_s=start_s,
        end_s=end_s,
        frame=frame,
        extras=(),
        distro=distro,
        msg_dirs=msg_dirs,
        progress=progress,
        strict=strict,
    )
    if not data.valid.any():
        raise SignalError(
            "no valid samples in the window (all inside gaps)",
            path=data.path,
            hint="choose another window",
        )
    maxima = data.errors.maxima(data.t, valid=data.valid, percentile=percentile)
    t_valid = data.t[data.valid]
    return ErrorsResult(data, maxima, (float(t_valid[0]), float(t_valid[-1])), percentile)
