"""One library function per command, callable from notebooks and scripts.

Each module wires the readers (:mod:`impplan_cli.io`) to the math
(:mod:`impplan_cli.core`) and returns a small result object; the command line
only renders it.
"""
