"""The documentation stays true to the code."""

from __future__ import annotations

from pathlib import Path

import pytest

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


def test_python_examples_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every ```python block of the docs that reads the sample logs runs as written, from the
    repository's root (those that name the reader's own files are left out)."""
    import re

    monkeypatch.chdir(ROOT)
    ran = 0
    for doc in sorted((ROOT / "docs").glob("*.md")):
        for block in re.findall(r"```python\n(.*?)```", doc.read_text(), flags=re.S):
            if "sample_logs/" in block or "discretize(30.0" in block:
                exec(compile(block, f"{doc.name} example", "exec"), {})
                ran += 1
    assert ran >= 2  # getting-started's notebook example and simulate's dynamics example


def test_the_ci_example_uses_options_that_exist() -> None:
    """Every ``impplan`` line of docs/ci-example.yml names a command and options it has."""
    import shlex

    import click
    import yaml

    from impplan_cli.cli import cli

    steps = yaml.safe_load((ROOT / "docs" / "ci-example.yml").read_text())["jobs"]["check"]["steps"]
    lines = [
        line
        for step in steps
        for line in str(step.get("run", "")).replace("\\\n", " ").splitlines()
        if line.strip().startswith("impplan ")
    ]
    assert len(lines) >= 2
    for line in lines:
        words = shlex.split(line)
        command = cli.get_command(click.Context(cli), words[1])
        assert command is not None, line
        known = {opt for param in command.params for opt in param.opts}
        assert {w for w in words[2:] if w.startswith("--")} <= known, line


def test_dotted_names_in_the_docs_exist() -> None:
    """Every ``impplan_cli.a.b.Name`` the README and docs give is importable as written: one
    name for each thing, the one users type."""
    import importlib
    import re

    names = set()
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        names |= set(re.findall(r"impplan_cli(?:\.[A-Za-z_]\w*)+", doc.read_text()))
    assert "impplan_cli.core.planning.Planner" in names
    missing = []
    for name in sorted(names):
        parts = name.split(".")
        for cut in range(len(parts), 0, -1):  # the longest importable module, then attributes
            try:
                obj: object = importlib.import_module(".".join(parts[:cut]))
            except ImportError:
                continue
            try:
                for attr in parts[cut:]:
                    obj = getattr(obj, attr)
            except AttributeError:
                missing.append(name)
            break
        else:
            missing.append(name)
    assert not missing, f"the docs name what the package does not have: {missing}"


def _impplan_lines() -> list[tuple[str, str]]:
    """``(page, line)`` for every impplan command the README and docs show: each line of a
    ```sh or plain ``` block that starts with ``impplan`` (continuations joined: after a
    backslash, or indented as a synopsis's), and each inline code span that does."""
    found = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        prose: list[str] = []
        fence: str | None = None  # the open block's language ("" for a plain one)
        commands: list[str] = []
        for line in doc.read_text().replace("\\\n", " ").splitlines():
            if line.startswith("```"):
                fence = line[3:].strip() if fence is None else None
                commands.append("")
            elif fence is None:
                prose.append(line)
            elif fence not in ("", "sh"):
                continue
            elif line.startswith("impplan "):
                commands.append(line)
            elif commands and commands[-1] and line.startswith(" ") and line.strip():
                commands[-1] += " " + line.strip()
            else:
                commands.append("")
        found += [(doc.name, c.strip()) for c in commands if c]
        spans = " ".join(prose).split("`")[1::2]  # a paragraph's code spans, fences left out
        found += [(doc.name, span) for span in spans if span.startswith("impplan ")]
    return found


def test_the_docs_commands_use_options_that_exist() -> None:
    """Every ``impplan COMMAND --option`` the README and docs write names a command and
    options it has (the synopses' ``[--option VALUE]`` brackets included)."""
    import shlex

    import click

    from impplan_cli.cli import cli

    lines = _impplan_lines()
    assert len(lines) >= 50
    group = {opt for param in cli.params for opt in param.opts}
    wrong = []
    for page, line in lines:
        words = shlex.split(line.replace("[", " ").replace("]", " "), comments=True)
        command = cli.get_command(click.Context(cli), words[1])
        if command is None:
            wrong.append(f"{page}: {line} (no command {words[1]})")
            continue
        known = group | {opt for param in command.params for opt in param.opts}
        options = {w.split("=")[0] for w in words[2:] if w.startswith("-") and w[1:2].isalpha()}
        options |= {w.split("=")[0] for w in words[2:] if w.startswith("--")}
        if unknown := sorted(options - known - {"--help"}):
            wrong.append(f"{page}: {line} (no {', '.join(unknown)})")
    assert not wrong, "\n".join(wrong)
