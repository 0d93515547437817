"""The arrays a signal is extracted into, and the errors about their stamps and samples.

Times are integer nanoseconds; positions m, orientations quaternions (x, y, z, w), velocities
m/s and rad/s.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.errors import SignalError
from impplan_cli.logs.reader import Log
from impplan_cli.signals.clock import Clock

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class StampedPoses:
    """Poses: ``t_ns`` (N,) int64; ``position`` (N, 3) m; ``quat`` (N, 4) x, y, z, w;
    ``skipped``: unusable samples outside the window that were replaced (:mod:`screen`);
    ``clock``: which clock the times come from; ``via``: the tf path a transform that is
    not one stored pair was composed along (:mod:`impplan_cli.signals.tf_chain`)."""

    t_ns: IntArray
    position: FloatArray
    quat: FloatArray
    skipped: int = 0
    clock: Clock | None = None
    via: str | None = None


@dataclass(frozen=True)
class StampedTwists:
    """Twists: ``t_ns`` (N,); ``linear`` (N, 3) m/s; ``angular`` (N, 3) rad/s; ``frame``;
    ``skipped`` and ``clock`` as for :class:`StampedPoses`."""

    t_ns: IntArray
    linear: FloatArray
    angular: FloatArray
    frame: str
    skipped: int = 0
    clock: Clock | None = None


@dataclass(frozen=True)
class StampedVectors:
    """Vectors: ``t_ns`` (N,), ``values`` (N, K); ``skipped`` and ``clock`` as for
    :class:`StampedPoses`."""

    t_ns: IntArray
    values: FloatArray
    skipped: int = 0
    clock: Clock | None = None


@dataclass(frozen=True)
class StampedTexts:
    """Strings: ``t_ns`` (N,), ``texts`` (N,); ``clock`` as for :class:`StampedPoses`."""

    t_ns: IntArray
    texts: tuple[str, ...]
    clock: Clock | None = None


Series = StampedPoses | StampedTwists | StampedVectors | StampedTexts
ProgressCallback = Callable[[int, int], None]


def backwards_error(where: str, t_ns: IntArray, log: Log) -> SignalError:
    """Stamps that go backwards in ``where``: the first pair, in s from the log's start."""
    i = int(np.argmax(np.diff(t_ns) < 0))
    a, b = ((int(t_ns[j]) - log.start_ns) / 1e9 for j in (i, i + 1))
    return SignalError(
        f"timestamps go backwards on {where}",
        value=f"t = {a:.6f} s then {b:.6f} s",
        path=log.path,
        hint="use --time log (or `time: log` in the profile) to time messages by their "
        "receive times",
    )


def bad_sample_error(key: str, topic: str, screened: Any, t_ns: IntArray, log: Log) -> SignalError:
    """A signal's first unusable sample (NaN, inf, a zero-norm orientation), with its time."""
    return SignalError(
        f"{screened.bad_what} in the {key} signal on {topic}",
        value=_when(int(t_ns[screened.bad_row]), log.start_ns),
        path=log.path,
        hint=_REPAIR,
    )


def _when(t_ns: int, start_ns: int) -> str:
    """A sample's time as ``--start/--end`` take it (s from the log's first message), and in ns."""
    return f"at t = {(t_ns - start_ns) / 1e9:.6f} s ({t_ns} ns)"


_REPAIR = "drop or repair those messages, or choose a window that avoids them (--start/--end)"
