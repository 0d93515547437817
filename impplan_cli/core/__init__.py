"""The math, on numpy arrays only: no files, topics or command-line objects.

One folder per step of the method: :mod:`.tracking` (tracking errors and their maxima),
:mod:`.identification` (trials, releases, estimators), :mod:`.planning` (worst-case peaks,
limits, the rate limit, the planner), :mod:`.replay` (reconstruction and re-simulation),
:mod:`.simulation` (the scenarios behind ``impplan simulate``), :mod:`.coupled` (plans for the
full, coupled 6x6 task-space inertia), with :mod:`.dynamics` (the
sampled mass-spring-damper and the compiled loops) and :mod:`.geometry` (rotations) below them.

May import: numpy, scipy, numba, :mod:`impplan_cli.naming`, :mod:`impplan_cli.errors`, and
other ``core`` modules; nothing of files, logs, signals, report, api or cli.
"""
