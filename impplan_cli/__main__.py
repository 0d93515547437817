"""Allow ``python -m impplan_cli``."""

from __future__ import annotations

from impplan_cli.cli import main

main()
