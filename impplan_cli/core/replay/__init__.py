"""Replay logged errors under other gains: the disturbance reconstructed from the log, the
closed loop re-simulated, the checks against the bounds and limits.

May import: :mod:`impplan_cli.core.dynamics`, :mod:`impplan_cli.core.planning`,
:mod:`impplan_cli.naming`, :mod:`impplan_cli.errors`, numpy, scipy.
"""
