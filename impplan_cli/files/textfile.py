"""Input text files (YAML, JSON): read as UTF-8, parsed strictly, bad input as one line.

YAML mappings may not repeat a key: PyYAML keeps the last silently, which turns a profile
with ``measured:`` twice into one that reads the wrong topic without a word. Numbers are read
as YAML 1.2 and JSON read them: PyYAML (YAML 1.1) takes ``1e6`` and ``1.0e6`` for strings, since
its floats need a dot and a signed exponent; here they are floats in every YAML input.

Every text input has a size cap (:data:`MAX_TEXT_BYTES`, read no further than that: a
``/dev/zero`` given as a file is refused, not read until memory runs out) and a nesting cap
(documents nested deeper than Python's recursion allows, ``[[[[...`` 50 000 deep, are one clear
error, not a RecursionError).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from impplan_cli.errors import ConfigError, InputError
from impplan_cli.outputs import note_input

MAX_TEXT_BYTES = 256 << 20
"""The largest text input read (bytes): a schedule of an hour at 400 Hz is about 100 MB."""


def read_text(path: str | Path, *, limit: int = MAX_TEXT_BYTES) -> str:
    """The text of an input file; a one-line InputError when it cannot be read or is larger
    than ``limit`` bytes (read no further than that)."""
    path = Path(path)
    note_input(path)
    try:
        with path.open("rb") as f:
            raw = f.read(limit + 1)
        if len(raw) > limit:
            raise InputError(
                "the file is larger than a text input may be",
                value=f"over {limit >> 20} MiB",
                path=path,
                hint="give the input file itself (not a device or a log)",
            )
        return raw.decode("utf-8-sig")  # a byte-order mark (as some editors write) is no text
    except FileNotFoundError:
        raise InputError("no such file", path=path, hint="check the path") from None
    except UnicodeDecodeError as err:
        raise InputError(
            "cannot read the file",
            value="not UTF-8 text",
            path=path,
            hint=f"byte {err.start} is not UTF-8: give a text file, saved as UTF-8",
        ) from None
    except OSError as err:
        raise InputError("cannot read the file", value=err.strerror, path=path) from None


def parse_yaml(text: str, *, path: str | Path, what: str = "not valid YAML") -> Any:
    """YAML text parsed with PyYAML's safe loader, refusing repeated keys.

    Raises:
        ConfigError: ``what``, with the line and the problem.
    """
    import yaml

    try:
        data = yaml.load(text, Loader=_loader())  # a SafeLoader subclass
        _check_expansion(data, what, path)
        return data
    except RecursionError:
        raise _too_deep(what, path) from None
    except ValueError as err:  # e.g. an integer of more digits than Python converts
        raise ConfigError(what, value=str(err).split(":")[0][:100], path=path) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        where = f"line {mark.line + 1}: {problem}" if mark is not None else problem
        raise ConfigError(what, value=where, path=path) from None


MAX_YAML_VALUES = 10_000_000
"""The most values a YAML input may hold once its aliases are expanded: a few kilobytes of
nested aliases (``&a [*b, *b, ...]``) make billions, which every later step (a message that
shows the value, a copy) would expand."""


def _check_expansion(data: Any, what: str, path: str | Path) -> None:
    """Raise ConfigError if ``data`` holds itself or, with its aliases expanded, more than
    :data:`MAX_YAML_VALUES` values (counted once per shared list or mapping)."""
    sizes: dict[int, int] = {}
    active: set[int] = set()
    stack: list[tuple[Any, bool]] = [(data, False)]
    while stack:
        node, done = stack.pop()
        if not isinstance(node, (list, dict)):
            continue
        key = id(node)
        children = list(node.values()) + list(node) if isinstance(node, dict) else node
        if done:
            active.discard(key)
            size = 1 + sum(sizes.get(id(c), 1) for c in children)
            sizes[key] = size
            if size > MAX_YAML_VALUES:
                raise ConfigError(
                    what,
                    value=f"its aliases expand to more than {MAX_YAML_VALUES:,} values",
                    path=path,
                    hint="write the values out, or use fewer aliases (*name)",
                )
            continue
        if key in active:
            raise ConfigError(
                what, value="an alias refers to itself", path=path, hint="remove the loop"
            )
        if key in sizes:
            continue
        active.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in children)


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file (:func:`parse_yaml`)."""
    return parse_yaml(read_text(path), path=path)


def load_json(path: str | Path) -> Any:
    """Parse a JSON file (:func:`parse_json`)."""
    return parse_json(read_text(path), path=path)


def parse_json(text: str, *, path: str | Path, what: str = "not valid JSON") -> Any:
    """JSON text parsed strictly.

    Raises:
        ConfigError: ``what``, with the line on a syntax error; nesting too deep; a number
            too long to convert.
    """
    if not text.strip():
        raise ConfigError(what, value="the file is empty", path=path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        where = f"line {err.lineno} column {err.colno}: {err.msg}"
        raise ConfigError(what, value=where, path=path) from None
    except RecursionError:
        raise _too_deep(what, path) from None
    except ValueError as err:  # e.g. an integer of more digits than Python converts
        raise ConfigError(what, value=str(err).split(":")[0][:100], path=path) from None


def kind_of(value: Any) -> str:
    """What a parsed JSON/YAML value is, in the words of those formats (for messages):
    ``"a list"``, ``"empty or null"``, ..."""
    if value is None:
        return "empty or null"
    kinds: tuple[tuple[Any, str], ...] = (
        (bool, "true or false"),
        (int | float, "a number"),
        (str, "a text"),
        (list, "a list"),
        (dict, "a mapping"),
    )
    return next((name for cls, name in kinds if isinstance(value, cls)), type(value).__name__)


def _too_deep(what: str, path: str | Path) -> ConfigError:
    return ConfigError(
        what,
        value="nested too deeply",
        path=path,
        hint="inputs nest lists and mappings a few levels deep",
    )


_LOADER: Any = None
MERGE_TAG = "tag:yaml.org,2002:merge"
FLOAT_TAG = "tag:yaml.org,2002:float"
YAML12_FLOAT = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")
"""YAML 1.2 core schema floats (``1e6``, ``2E-3``, ``-1.5e+2``); integers match PyYAML's own
int resolver first, which stays in force."""


def _loader() -> Any:
    """A SafeLoader whose mappings refuse a repeated key (built once, on first use)."""
    global _LOADER
    if _LOADER is None:
        import yaml

        class UniqueKeys(yaml.SafeLoader):
            pass

        def mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> Any:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                # A merge key (<<) brings keys that the mapping's own may override; any key
                # that is not a plain scalar is left to the loader.
                if not isinstance(key_node, yaml.ScalarNode):
                    continue
                key = "<<" if key_node.tag == MERGE_TAG else loader.construct_object(key_node)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"the key {key!r} is given twice", key_node.start_mark
                    )
                seen.add(key)
            return loader.construct_mapping(node)

        UniqueKeys.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
        UniqueKeys.add_implicit_resolver(FLOAT_TAG, YAML12_FLOAT, list("-+.0123456789"))
        _LOADER = UniqueKeys
    return _LOADER
