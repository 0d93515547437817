"""The documentation stays true to the code."""

from __future__ import annotations

from pathlib import Path

from impplan_cli.cli.reference import command_reference

ROOT = Path(__file__).resolve().parents[1]


def test_command_reference_is_up_to_date() -> None:
    shipped = (ROOT / "docs" / "commands.md").read_text()
    assert shipped == command_reference(), "regenerate it with `make docs`"


def test_readme_links_resolve() -> None:
    import re

    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", doc.read_text()):
            assert (doc.parent / target).exists(), f"{doc.name} links to missing {target}"
