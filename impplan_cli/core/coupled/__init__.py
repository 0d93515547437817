"""Plans with the full 6x6 task-space inertia: the coupled closed loop
``Lambda x'' + D x' + K x = u`` of the six axes (x y z roll pitch yaw) taken as one system.

:mod:`.matrices` checks the matrices and holds the modal (double-diagonalised) form,
:mod:`.peaks.worst_case` the exact worst-case peak of every axis over the disturbance box (in
pieces of bounded cost: :mod:`.peaks.search`), :mod:`.design` the gains that keep every axis
within its bound (starting from :mod:`.per_axis`, the per-axis plan on the diagonal),
:mod:`.series` the same for a whole time-varying series, :mod:`.stability` the Lyapunov
condition that keeps a changing schedule stable and the limiter that enforces it,
:mod:`.replay_step` the exact sampled 12-state model (simulation and force reconstruction),
:mod:`.online` the one-step planner for a control loop (with its compiled step and the
scaled gains of a bound change); :mod:`.kernels`, :mod:`.modal_kernels`,
:mod:`.peaks.search_kernels` and :mod:`.design_kernels` hold the compiled loops.
docs/method.md ("Coupled inertia") has the derivations.

May import: numpy, scipy, numba, :mod:`impplan_cli.naming`, :mod:`impplan_cli.errors` and
other ``impplan_cli.core`` modules; never files, logs, signals, report, api or cli.
"""
