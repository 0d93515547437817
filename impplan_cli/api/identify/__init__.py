"""``impplan identify`` as a library function: :func:`identify` returns an :class:`IdentifyResult`.

Reads one or more logs, finds the identification trials in each (a trials table, else
``trial_start``/``trial_end`` events, else spans of damping gain 0 in the logged gains),
rejects the unusable ones, and fits one ``m`` and one ``d_intrinsic`` per axis over all
accepted trials of that axis, from every log (docs/identify.md).

- :mod:`.run`: reading the logs (here or on workers), finding their trials, fitting each axis;
- :mod:`.result`: what comes back, and its JSON;
- :mod:`.messages`: what an error says when no trial could be used.

Example:
    >>> from impplan_cli.api.identify import identify
    >>> result = identify(["identify.mcap"])                    # doctest: +SKIP
    >>> result.axes["x"].best.d_intrinsic                         # doctest: +SKIP
"""

from impplan_cli.api.identify.result import METHOD, AxisResult, IdentifyResult, LogTrials
from impplan_cli.api.identify.run import identify

__all__ = ["METHOD", "AxisResult", "IdentifyResult", "LogTrials", "identify"]
