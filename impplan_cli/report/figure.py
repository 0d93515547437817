"""Figures drawn without pyplot: the caller's matplotlib backend and open figures are left alone."""

from __future__ import annotations

from typing import Any


def new_figure(**kwargs: Any) -> Any:
    """A ``matplotlib.figure.Figure`` that pyplot does not manage (``Figure(**kwargs)``).

    It is drawn and saved with its own canvas, so plotting from a notebook neither switches
    the backend nor adds to pyplot's figures; it is freed when it goes out of scope.
    """
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def rc_params() -> Any:
    """matplotlib's current ``rcParams`` (imported on first use)."""
    import matplotlib

    return matplotlib.rcParams
