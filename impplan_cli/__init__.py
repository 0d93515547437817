"""impplan: plan the torso impedance of a legged robot from its own logs.

The package is layered: :mod:`impplan_cli.io` turns log files into arrays,
:mod:`impplan_cli.core` holds the math on arrays only, :mod:`impplan_cli.report`
turns results into figures and files, :mod:`impplan_cli.api` offers one library
function per command, and :mod:`impplan_cli.cli` parses arguments and renders.
"""

from __future__ import annotations

__version__ = "0.1.0"
