"""Input text files: strict YAML (no repeated keys), with anchors and merge keys."""

from __future__ import annotations

from pathlib import Path

import pytest

from impplan_cli.errors import ConfigError
from impplan_cli.files.textfile import load_yaml, parse_yaml


def test_anchors_aliases_and_merge_keys_load() -> None:
    text = (
        "base: &b {topic: /state, frame: body}\n"
        "twist: *b\n"
        "other:\n  <<: *b\n  frame: world\n"
        "both: {<<: [*b, {extra: 1}], topic: /x}\n"
    )
    data = parse_yaml(text, path="p.yaml")
    assert data["twist"] == {"topic": "/state", "frame": "body"}
    assert data["other"] == {"topic": "/state", "frame": "world"}  # its own key overrides
    assert data["both"] == {"topic": "/x", "frame": "body", "extra": 1}


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("a: 1\nb: 2\na: 3\n", "line 3: the key 'a' is given twice"),
        ("m:\n  x: 1\n  x: 2\n", "line 3: the key 'x' is given twice"),
        ("- {t: 0, t: 1}\n", "line 1: the key 't' is given twice"),
        ("a: [1, 2\n", "line 2"),
    ],
)
def test_repeated_keys_and_syntax_errors_name_the_line(
    tmp_path: Path, text: str, line: str
) -> None:
    path = tmp_path / "f.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_yaml(path)
    assert line in str(err.value)
    assert str(path) in str(err.value)


def test_a_merge_key_given_twice_is_refused() -> None:
    with pytest.raises(ConfigError, match="line 4: the key '<<' is given twice"):
        parse_yaml("base: &b {x: 1}\nd:\n  <<: *b\n  <<: {y: 1}\n", path="p.yaml")
