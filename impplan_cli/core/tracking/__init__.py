"""Tracking errors of the torso and their per-axis maxima (the paper's x0_max, xdot0_max).

May import: :mod:`impplan_cli.core.geometry`, :mod:`impplan_cli.naming`, numpy.
"""
