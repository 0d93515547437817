"""Identification of the intrinsic mass and damping: trials in a log's arrays
(:mod:`.trials`), the hold and the release inside one (:mod:`.release`), the estimators on
free responses (:mod:`.estimators` and :mod:`.integrated` for the linear one,
:mod:`.output_error` for the refinement, :mod:`.student_t` for their intervals) and the
per-axis fit (:mod:`.fit`).

May import: :mod:`impplan_cli.core.dynamics` (not its compiled :mod:`~.dynamics.kernels`),
:mod:`impplan_cli.naming`, :mod:`impplan_cli.errors`, numpy. Neither numba nor scipy:
``impplan identify`` runs without importing them, which with numba's loading of its first
compiled loop would take about 0.9 s, more than half its start-up.
"""
