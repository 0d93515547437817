"""The per-axis closed loop ``m x'' + c x' + k x = u``: exact sampled dynamics, the free
response in closed form, and the compiled per-sample loops (numba) the other steps share.

May import: numpy, scipy, numba, :mod:`impplan_cli.errors`, :mod:`impplan_cli.naming`.
"""
