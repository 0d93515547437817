"""Many logs at once: a fleet's envelope of tracking errors and its replay verdicts.

- :func:`impplan_cli.api.fleet.errors.compute_errors_many`: ``impplan errors LOG... DIR...``,
  the per-axis envelope of x0_max and xdot0_max over every log, and each log's own result;
- :func:`impplan_cli.api.fleet.replay.replay_many`: ``impplan replay LOG... --schedule``, a
  verdict per log and overall, and one report;
- :mod:`.engine`: where the work runs (this process, local worker processes, a Dask
  scheduler's workers), the one engine behind both and behind ``identify`` and ``check``;
- :mod:`.jobs`: one log's work on a worker (its reading, its cache entry, its one-line error);
- :mod:`.cache`: per-log results by content digest, options and version (``--cache DIR``).

Nothing here imports Dask until a run needs more than this process.
"""
