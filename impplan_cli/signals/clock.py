"""Which clock a signal's times come from: header stamps or the log's receive times.

Mixing the two clocks across the signals of one comparison turns the latency between them
into tracking error; header stamps on another clock altogether (a simulation's) put the
times far from the log's. :func:`impplan_cli.signals.load.clock_notes` says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

IntArray = NDArray[np.int64]

CLOCK_SAMPLES = 1024
"""The header-stamped samples (the first ones) a :class:`Clock`'s offset is the median of."""


@dataclass(frozen=True)
class Clock:
    """Which clock a signal's times come from.

    Attributes:
        samples: Samples read.
        on_receive: Of them, those stamped with the log's receive time (``time: log``, a type
            without a header, or a zero header stamp).
        offset_ns: Median of header stamp minus receive time over the first
            :data:`CLOCK_SAMPLES` header-stamped samples, ns; None when none has one.
    """

    samples: int
    on_receive: int
    offset_ns: int | None


class ClockCounter:
    """Counts, while a signal is read, which of its samples take header stamps."""

    def __init__(self) -> None:
        self.samples = 0
        self.on_receive = 0
        self.offsets: list[IntArray] = []
        self.first: list[int] = []  # offsets of samples added one by one
        self.seen = 0

    def add_one(self, log_ns: int, stamp_ns: int | None) -> None:
        """One sample: its receive time and header stamp (0 or None: none)."""
        self.samples += 1
        if not stamp_ns:
            self.on_receive += 1
        elif self.seen < CLOCK_SAMPLES:
            self.first.append(stamp_ns - log_ns)
            self.seen += 1

    def add(self, log_ns: IntArray, stamp_ns: IntArray | None) -> None:
        """A run of samples: receive times, and header stamps (0: none) or None for all none."""
        self.samples += len(log_ns)
        if stamp_ns is None:
            self.on_receive += len(log_ns)
            return
        has = stamp_ns != 0
        self.on_receive += len(log_ns) - int(np.count_nonzero(has))
        if self.seen < CLOCK_SAMPLES and has.any():
            take = (stamp_ns[has] - log_ns[has])[: CLOCK_SAMPLES - self.seen]
            self.offsets.append(take)
            self.seen += len(take)

    def clock(self) -> Clock:
        """What was counted."""
        offsets = [*self.offsets, np.asarray(self.first, dtype=np.int64)]
        seen = np.concatenate(offsets)
        offset = int(np.median(seen)) if len(seen) else None
        return Clock(self.samples, self.on_receive, offset)
