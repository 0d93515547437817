"""Identification of the intrinsic mass and damping: trials in a log's arrays
(:mod:`.trials`), the hold and the release inside one (:mod:`.release`), the estimators on
free responses (:mod:`.estimators`, :mod:`.linear_kernels`) and the per-axis fit (:mod:`.fit`).

May import: :mod:`impplan_cli.core.dynamics`, :mod:`impplan_cli.naming`,
:mod:`impplan_cli.errors`, numpy, scipy, numba.
"""
