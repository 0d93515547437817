"""Identification of the intrinsic mass and damping: trials in a log's arrays
(:mod:`.trials`), the hold and the release inside one (:mod:`.release`), the estimators on
free responses (:mod:`.estimators` and :mod:`.linear_kernels` for the linear one,
:mod:`.output_error` and :mod:`.output_error_kernels` for the refinement, :mod:`.student_t`
for their intervals) and the per-axis fit (:mod:`.fit`).

May import: :mod:`impplan_cli.core.dynamics`, :mod:`impplan_cli.naming`,
:mod:`impplan_cli.errors`, numpy, numba (not scipy: ``impplan identify`` runs without
importing it, which would take a quarter of its start-up).
"""
