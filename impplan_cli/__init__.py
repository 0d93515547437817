"""impplan: plan the torso impedance of a legged robot from its own logs.

The package is layered, top to bottom (docs/architecture.md draws it):

- :mod:`impplan_cli.cli` parses arguments, calls one library function, renders;
- :mod:`impplan_cli.api` offers one library function per command;
- :mod:`impplan_cli.report` turns results into tables, figures and HTML;
- the reading and writing layer: :mod:`impplan_cli.signals` (profiles, signal extraction,
  tf chains, alignment, clocks) above :mod:`impplan_cli.files` (schedules, plan inputs,
  trials tables, scenario configs, strict text loaders) above :mod:`impplan_cli.logs` (log
  containers and formats, ``open_log``, writers, the byte-level fast path);
- :mod:`impplan_cli.core` holds the math on arrays only.

:mod:`impplan_cli.errors`, :mod:`impplan_cli.naming`, :mod:`impplan_cli.outputs` (atomic
outputs that never overwrite an input) and :mod:`impplan_cli.memory` serve every layer.
Imports go down only; ``tests/test_architecture.py`` checks it.
"""

from __future__ import annotations

__version__ = "0.1.0"
