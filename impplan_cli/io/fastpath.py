"""Vectorised extraction of fixed-layout messages straight from the containers' bytes.

:func:`extract_fast` returns the signals it can read without per-message Python
objects; :func:`impplan_cli.io.signals.extract` reads the rest through the
libraries. Every signal it returns must be bit-identical to the library path.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from impplan_cli.io.profile import SignalSpec, TimeSource

if TYPE_CHECKING:
    from impplan_cli.io.reader import Log
    from impplan_cli.io.signals import Series


def extract_fast(
    log: Log, specs: Mapping[str, SignalSpec], *, time: TimeSource = "header"
) -> dict[str, Series]:
    """The signals of ``specs`` that the fast path reads; none yet."""
    return {}
