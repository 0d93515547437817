"""numba's cache of impplan's compiled loops follows every source they are compiled from:
the digest's module list is complete, and a loop whose callee changed in another module is
compiled again instead of loaded stale (which plain numba does: shown too)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from impplan_cli import jitcache

PACKAGE = Path(jitcache.PACKAGE)
DECORATORS = {"compiled", "inlined", "reassociated", "njit", "jit"}


def _defines_loops(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef):
            for dec in node.decorator_list:
                target = dec.func if isinstance(dec, ast.Call) else dec
                name = (
                    target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
                )
                if name in DECORATORS:
                    return True
    return False


def _imported(path: Path) -> set[str]:
    """The impplan modules ``path`` imports, as paths relative to the package."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.module.startswith("impplan_cli.")
        ):
            rel = node.module.removeprefix("impplan_cli.").replace(".", "/")
            out.add(f"{rel}/__init__.py" if (PACKAGE / rel).is_dir() else f"{rel}.py")
    return out


def test_the_digest_covers_every_module_compiled_loops_come_from() -> None:
    defining = {str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py") if _defines_loops(p)}
    assert defining, "no compiled loops found: the decorators' names changed?"
    listed = set(jitcache.SOURCES)
    assert defining <= listed
    for name in listed:
        assert _imported(PACKAGE / name) <= listed | {"jitcache.py"}, name


CALLEE = "import numba\n\n@numba.njit(cache=True)\ndef value():\n    return {value}\n"
CALLER = (
    "import numba\nfrom callee import value\n\n"
    "@numba.njit(cache=True)\ndef twice():\n    return 2 * value()\n"
)
RUN = """
import sys
sys.path.insert(0, {folder!r})
if {stamped}:
    from impplan_cli import jitcache
    jitcache.PACKAGE = {folder!r}
    jitcache.SOURCES = ("callee.py", "caller.py")
    jitcache.use_source_stamps()
import caller
print(caller.twice())
"""


def _twice(folder: Path, stamped: bool) -> int:
    script = textwrap.dedent(RUN.format(folder=str(folder), stamped=stamped))
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, env=env
    )
    return int(done.stdout.split()[-1])


def _edit_callee(folder: Path, value: int) -> None:
    caller = folder / "caller.py"
    stamp = caller.stat()
    (folder / "callee.py").write_text(CALLEE.format(value=value))
    os.utime(caller, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))  # the caller untouched


def test_a_loop_whose_callee_changed_is_compiled_again(tmp_path: Path) -> None:
    for stamped in (False, True):
        folder = tmp_path / ("stamped" if stamped else "plain")
        folder.mkdir()
        (folder / "callee.py").write_text(CALLEE.format(value=1))
        (folder / "caller.py").write_text(CALLER)
        assert _twice(folder, stamped) == 2  # compiled and cached
        assert any((folder / "__pycache__").glob("caller.*.nbi"))
        _edit_callee(folder, 5)
        # plain numba loads the caller's cached code, the old callee's inside it
        assert _twice(folder, stamped) == (10 if stamped else 2)
