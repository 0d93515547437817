"""requirements.lock agrees with pyproject.toml, and the environment under test is the lock's."""

from __future__ import annotations

import re
import sys
from importlib import metadata
from pathlib import Path

from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
_PIN = re.compile(r"^([A-Za-z0-9_.\-]+)==(\S+?)\s*(?:;\s*([^#]+?))?\s*(?:#\s*via (.*))?$")


def _pins(text: str) -> list[tuple[str, Version, Marker | None, set[str]]]:
    """(name, version, marker, what requires it) for every pinned line of a lock's text."""
    pins = []
    for line in text.splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        match = _PIN.match(line.strip())
        assert match, f"requirements.lock: a line that is not an exact pin: {line!r}"
        name, version, marker, via = match.groups()
        sources = {s.strip() for s in via.split(",")} if via else set()
        pins.append(
            (canonicalize_name(name), Version(version), Marker(marker) if marker else None, sources)
        )
    return pins


def _declared(pyproject: dict[str, object]) -> list[Requirement]:
    """Every requirement pyproject.toml declares: runtime, each extra, and the build's."""
    project = pyproject["project"]
    assert isinstance(project, dict)
    reqs = list(project["dependencies"])
    for extra in project.get("optional-dependencies", {}).values():
        reqs += extra
    build = pyproject["build-system"]
    assert isinstance(build, dict)
    return [Requirement(r) for r in [*reqs, *build["requires"]]]


def lock_disagreements(pyproject_text: str, lock_text: str) -> list[str]:
    """What one of the two files has and the other lacks, or a pin outside its declared range."""
    declared = _declared(tomllib.loads(pyproject_text))
    pins = _pins(lock_text)
    locked: dict[str, list[Version]] = {}
    for name, version, _, _ in pins:
        locked.setdefault(name, []).append(version)
    problems = []
    for req in declared:
        name = canonicalize_name(req.name)
        if name not in locked:
            problems.append(f"{req.name} is declared in pyproject.toml but not in the lock")
            continue
        problems += [
            f"{req.name}=={v} is outside pyproject.toml's {req.specifier}"
            for v in locked[name]
            if not req.specifier.contains(v, prereleases=True)
        ]
    direct = {canonicalize_name(r.name) for r in declared}
    problems += [
        f"{name} is locked as a direct dependency but pyproject.toml does not declare it"
        for name, _, _, via in pins
        if "impplan (pyproject.toml)" in via and name not in direct
    ]
    return problems


def test_pyproject_and_lock_agree() -> None:
    problems = lock_disagreements(
        (ROOT / "pyproject.toml").read_text(), (ROOT / "requirements.lock").read_text()
    )
    assert not problems, "; ".join(problems) + ": run `make lock` and commit requirements.lock"


def test_the_check_catches_each_kind_of_disagreement() -> None:
    pyproject = (ROOT / "pyproject.toml").read_text()
    lock = (ROOT / "requirements.lock").read_text()
    assert not lock_disagreements(pyproject, lock)
    # a dependency added to pyproject.toml and not locked
    added = pyproject.replace('"click>=8.1",', '"click>=8.1",\n    "somethingnew>=1",')
    assert lock_disagreements(added, lock) == [
        "somethingnew is declared in pyproject.toml but not in the lock"
    ]
    # an extra added with a dependency the lock lacks
    extra = pyproject.replace(
        "[project.optional-dependencies]", '[project.optional-dependencies]\ndocs = ["sphinx>=7"]'
    )
    assert lock_disagreements(extra, lock) == [
        "sphinx is declared in pyproject.toml but not in the lock"
    ]
    # a dependency removed from pyproject.toml but still locked as a direct one
    removed = pyproject.replace('"click>=8.1",', "")
    assert lock_disagreements(removed, lock) == [
        "click is locked as a direct dependency but pyproject.toml does not declare it"
    ]
    # a range raised past the locked version
    raised = pyproject.replace('"click>=8.1",', '"click>=99",')
    assert lock_disagreements(raised, lock) == [
        f"click=={_version_of(lock, 'click')} is outside pyproject.toml's >=99"
    ]


def _version_of(lock: str, name: str) -> Version:
    return next(v for n, v, _, _ in _pins(lock) if n == name)


def test_environment_is_the_locks() -> None:
    """Each pin that applies to this Python and platform is the version installed: make test runs
    on what a fresh clone installs, not on what someone installed by hand."""
    wrong = []
    for name, version, marker, _ in _pins((ROOT / "requirements.lock").read_text()):
        if marker is not None and not marker.evaluate():
            continue
        try:
            have = Version(metadata.version(name))
        except metadata.PackageNotFoundError:
            wrong.append(f"{name} is not installed")
            continue
        if have != version:
            wrong.append(f"{name} {have} installed, {version} locked")
    assert not wrong, "; ".join(wrong) + ": recreate .venv (make clean; make test)"
