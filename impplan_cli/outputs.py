"""Safe outputs: never overwrite without ``force``, never leave half a file.

Everything impplan writes goes through :func:`atomic_output`: the content is
written to a temporary sibling and renamed into place only when complete.
``force`` replaces a previous output, never anything else: a file is not replaced by a
directory or the other way round, a directory only when it holds nothing the new
output does not (or, bag for bag, only the old bag's own files; it is moved aside until the
new one is in place), no output is a symbolic link or the working directory or one of its
parents, no two outputs of one command overlap (:func:`check_outputs`), and, while
:func:`inputs_guarded` is active (a command-line run), no output may be, contain or lie
inside a file or bag directory the command read (:func:`note_input`).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar, Token
from pathlib import Path

from impplan_cli.errors import ConfigError, OutputExistsError

_INPUTS: ContextVar[set[Path] | None] = ContextVar("impplan_inputs", default=None)
_OUTPUTS: ContextVar[set[Path] | None] = ContextVar("impplan_outputs", default=None)
_GROUP: ContextVar[list[_Pending] | None] = ContextVar("impplan_group", default=None)
_SCRATCH: dict[Path, Path] = {}  # temporary outputs being written -> their final path
_OLD = ".previous"  # a replaced output directory is moved into the scratch under this name


def remove_scratch() -> None:
    """Remove every temporary output being written (for a signal handler that then exits);
    a previous output already moved aside to be replaced is put back first."""
    for scratch, path in list(_SCRATCH.items()):
        old = scratch / _OLD
        if old.exists() and not (path.exists() or path.is_symlink()):
            os.replace(old, path)
        shutil.rmtree(scratch, ignore_errors=True)


@contextmanager
def inputs_guarded() -> Iterator[None]:
    """Within this context, no output may replace a file noted by :func:`note_input`."""
    token, written = _INPUTS.set(set()), _OUTPUTS.set(set())
    try:
        yield
    finally:
        _INPUTS.reset(token)
        _OUTPUTS.reset(written)


def note_input(path: str | Path) -> None:
    """Record that ``path`` (a file or a bag directory) is an input of the running command."""
    inputs = _INPUTS.get()
    if inputs is not None:
        inputs.add(Path(os.path.realpath(path)))


def _check_not_input(path: Path) -> None:
    """Refuse an output that is, holds or lies inside an input, or holds the working
    directory (which replacing would pull from under the shell)."""
    target = Path(os.path.realpath(path))
    for what, paths in (("an input", _INPUTS.get()), ("another output", _OUTPUTS.get())):
        for other in paths or ():
            inside = target in other.parents or other in target.parents
            if other == target or inside or same_file(other, target):
                raise ConfigError(
                    f"the output would replace {what} of this command",
                    value=str(other),
                    path=path,
                    hint="choose another output path",
                )
    here = Path(os.path.realpath(os.getcwd()))
    if target == here or target in here.parents:
        raise ConfigError(
            "the output would replace the working directory",
            path=path,
            hint="give a new directory name for this output",
        )


def same_file(a: str | Path, b: str | Path) -> bool:
    """``a`` and ``b`` are one file or directory (by path, symlink or hard link)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _check_kind(path: Path, *, directory: bool) -> None:
    """An existing ``path`` must be what the output is: a directory or not."""
    if not (path.exists() or path.is_symlink()):
        return
    _check_special(path)
    is_dir = path.is_dir() and not path.is_symlink()
    if is_dir and not directory:
        raise ConfigError(
            "the output is a directory", path=path, hint="give a file name for this output"
        )
    if directory and not is_dir:
        raise ConfigError(
            "the output exists and is not a directory",
            path=path,
            hint="choose a new directory name for this output",
        )


def _check_special(path: Path) -> None:
    """Refuse an output that is a device, a named pipe or a socket: ``--force`` would put a
    file in its place (run as root, in place of ``/dev/null``)."""
    import stat

    try:
        mode = os.lstat(path).st_mode
    except OSError:  # nothing there
        return
    kinds = (
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISSOCK, "a socket"),
    )
    special = next((name for test, name in kinds if test(mode)), None)
    if special is not None:
        raise ConfigError(
            f"the output is {special}, not a file",
            path=path,
            hint="give a file name for this output (to discard it, leave the option out)",
        )


def _bag_files(path: Path) -> set[Path]:
    """The storage files a ROS 2 bag directory's ``metadata.yaml`` lists (none if it is not one)."""
    try:
        import yaml

        info = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        names = info["rosbag2_bagfile_information"]["relative_file_paths"]
        return {Path(str(name)) for name in names} | {Path("metadata.yaml")}
    except Exception:  # not a bag's metadata: nothing is known to be the bag's
        return set()


def _check_no_strangers(path: Path, new: Path) -> None:
    """An existing output directory holds nothing the new one (``new``) does not, or, when both
    are ROS 2 bags, nothing but the old bag's own files (a bag of another storage format)."""
    ours = {p.relative_to(new) for p in new.rglob("*")}
    if (new / "metadata.yaml").is_file():
        ours |= _bag_files(path)
    others: list[str] = []
    for p in path.rglob("*"):  # stops at the fourth stranger (the folder may be large)
        if p.relative_to(path) not in ours:
            others.append(str(p.relative_to(path)))
            if len(others) > 3:
                break
    if others:
        shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
        raise ConfigError(
            "the output directory holds files this output would not replace",
            value=shown,
            path=path,
            hint="--force replaces a previous output only; choose a new or empty directory",
        )


def _check_link(path: Path) -> None:
    """Refuse a symbolic link as an output: replacing the link, or writing through it, would
    both surprise someone."""
    if path.is_symlink():
        what = "a directory" if path.is_dir() else "a file" if path.exists() else "nothing"
        raise ConfigError(
            f"the output is a symbolic link to {what}",
            path=path,
            hint=f"give the path it points to ({os.path.realpath(path)}) or a new name",
        )


def check_writable(path: str | Path, *, force: bool) -> Path:
    """Raise :class:`OutputExistsError` if ``path`` exists and ``force`` is false (an empty
    directory is as good as none: a directory output may be written into it)."""
    path = Path(path)
    _check_link(path)
    _check_special(path)
    empty_dir = path.is_dir() and not any(path.iterdir())
    if (path.exists() or path.is_symlink()) and not force and not empty_dir:
        raise OutputExistsError(path)
    return path


def check_outputs(*paths: str | Path | None, force: bool) -> None:
    """:func:`check_writable` for every output of one command (None: not asked for), and no
    two of them the same or one inside the other; for commands to call before any work."""
    given = [Path(p) for p in paths if p]
    real = [Path(os.path.realpath(os.path.abspath(p))) for p in given]
    for i, a in enumerate(real):  # first: --force would not help
        for j, b in enumerate(real[:i]):
            if a == b or a in b.parents or b in a.parents:
                raise ConfigError(
                    "two outputs of this command would overlap",
                    value=f"{given[j]} and {given[i]}",
                    path=given[i],
                    hint="give each output a path of its own",
                )
    for path in given:
        check_writable(path, force=force)


@contextmanager
def atomic_output(
    path: str | Path, *, force: bool, directory: bool = False, rewrites_input: bool = False
) -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s content to; rename it into place on success.

    Args:
        path: The final output, a file or (with ``directory``) a directory.
        force: Replace an existing output.
        directory: The output is a directory (e.g. a ROS 2 bag); the yielded path does not
            exist yet, so that writers that refuse existing paths can create it.
        rewrites_input: The output is meant to replace an input (``check --update``).

    On an exception the temporary output is removed and ``path`` is left untouched.
    """
    given = Path(path)  # the most telling refusal first: "exists" is the one --force lifts
    if not rewrites_input:
        _check_not_input(given)
    _check_link(given)
    _check_kind(given, directory=directory)
    check_writable(given, force=force)
    path = Path(os.path.abspath(given))  # "." and "dir/.." have a name and a parent
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    except OSError as err:
        raise ConfigError(
            "cannot write the output there",
            value=f"{type(err).__name__}: {err.strerror or err}",
            path=given,
            hint="check that its folder is a writable directory",
        ) from None
    tmp = scratch / path.name
    _SCRATCH[scratch] = path
    group = _GROUP.get()
    pending = _Pending(given, path, tmp, scratch, directory)
    deferred = False
    try:
        yield tmp
        if not (tmp.exists() or directory):
            tmp.touch()
        if group is not None:  # put in place with the group's other outputs
            group.append(pending)
            deferred = True
        else:
            _commit(pending)
    finally:
        if not deferred:
            _discard(pending)


class _Pending:
    """An output written to its scratch folder, to be put in place."""

    def __init__(self, given: Path, path: Path, tmp: Path, scratch: Path, directory: bool) -> None:
        self.given, self.path, self.tmp, self.scratch, self.directory = (
            given,
            path,
            tmp,
            scratch,
            directory,
        )


def _commit(out: _Pending) -> None:
    """Put an output in place; a previous one it replaces is kept aside in its scratch folder
    (until :func:`_discard`), so that :func:`_undo` can put it back."""
    given, path, tmp, scratch = out.given, out.path, out.tmp, out.scratch
    _check_kind(given, directory=out.directory)  # it may have appeared meanwhile
    if path.is_dir() and not path.is_symlink():
        _check_no_strangers(given, tmp)
    if path.exists() and not path.is_symlink():
        os.replace(path, scratch / _OLD)  # aside, not deleted, until the new one is in
        try:
            os.replace(tmp, path)
        except OSError:
            os.replace(scratch / _OLD, path)
            raise
    else:
        os.replace(tmp, path)
    if (written := _OUTPUTS.get()) is not None:
        written.add(Path(os.path.realpath(path)))


def _undo(out: _Pending) -> None:
    """Take a committed output away again, putting back what it replaced."""
    if out.path.is_dir() and not out.path.is_symlink():
        shutil.rmtree(out.path, ignore_errors=True)
    else:
        out.path.unlink(missing_ok=True)
    if (out.scratch / _OLD).exists():
        os.replace(out.scratch / _OLD, out.path)


def _discard(out: _Pending) -> None:
    shutil.rmtree(out.scratch, ignore_errors=True)
    _SCRATCH.pop(out.scratch, None)


@contextmanager
def output_group() -> Iterator[None]:
    """The outputs of one command, written all or none.

    Within this context, every :func:`atomic_output` is written to its temporary folder and
    put in place only when the context ends without an error, together with the others; on an
    error none is (and an output already put in place is taken away again, what it replaced
    put back). Nested groups join the outer one.
    """
    if _GROUP.get() is not None:
        yield
        return
    pending: list[_Pending] = []
    token: Token[list[_Pending] | None] | None = _GROUP.set(pending)
    try:
        yield
        _GROUP.reset(token)  # type: ignore[arg-type]
        token = None
        done: list[_Pending] = []
        try:
            for out in pending:
                _commit(out)
                done.append(out)
        except BaseException:
            for out in reversed(done):
                _undo(out)
            raise
    finally:
        if token is not None:
            _GROUP.reset(token)
        for out in pending:
            _discard(out)


def write_text(path: str | Path, text: str, *, force: bool, rewrites_input: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically (``rewrites_input``: see :func:`atomic_output`)."""
    with atomic_output(path, force=force, rewrites_input=rewrites_input) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes(path: str | Path, data: bytes, *, force: bool) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_output(path, force=force) as tmp:
        tmp.write_bytes(data)
    return Path(path)
