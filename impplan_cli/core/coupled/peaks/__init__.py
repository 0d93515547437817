"""The exact worst case of every axis of the coupled loop over the disturbance box:
:mod:`.worst_case` (the peaks, from matrix exponentials or the modal form), its global search
in pieces of bounded cost (:mod:`.search`) and the search's compiled loops
(:mod:`.search_kernels`).

May import: numpy, scipy, numba, :mod:`impplan_cli.errors` and the other modules of
:mod:`impplan_cli.core.coupled` and ``impplan_cli.core``; never files, logs, signals,
report, api or cli.
"""
