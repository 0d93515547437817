"""Safe outputs: ``--force`` replaces a previous output and nothing else."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from impplan_cli.errors import ConfigError, OutputExistsError
from impplan_cli.outputs import atomic_output, inputs_guarded, note_input, write_text


def _tree(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in path.rglob("*") if p.is_file()}


def _write_dir(path: Path, files: dict[str, str], *, force: bool) -> None:
    with atomic_output(path, force=force, directory=True) as tmp:
        tmp.mkdir()
        for name, text in files.items():
            (tmp / name).write_text(text)


def test_file_written_whole_and_not_overwritten(tmp_path: Path) -> None:
    out = tmp_path / "sub" / "a.json"
    write_text(out, "1", force=False)
    with pytest.raises(OutputExistsError):
        write_text(out, "2", force=False)
    write_text(out, "3", force=True)
    assert out.read_text() == "3"

    def fail_halfway() -> None:
        with atomic_output(out, force=True) as tmp:
            tmp.write_text("half")
            raise RuntimeError

    with pytest.raises(RuntimeError):
        fail_halfway()
    assert out.read_text() == "3"
    assert sorted(p.name for p in out.parent.iterdir()) == ["a.json"]  # no scratch left


def test_directory_replaced_only_when_it_holds_a_previous_output(tmp_path: Path) -> None:
    out = tmp_path / "report"
    _write_dir(out, {"report.html": "1", "summary.json": "1"}, force=False)
    _write_dir(out, {"report.html": "2", "summary.json": "2"}, force=True)
    assert _tree(out) == {"report.html": b"2", "summary.json": b"2"}
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match=r"holds files .*notes\.txt"):
        _write_dir(out, {"report.html": "3", "summary.json": "3"}, force=True)
    assert _tree(out) == {"report.html": b"2", "summary.json": b"2", "notes.txt": b"mine"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_a_file_and_a_directory_do_not_replace_each_other(tmp_path: Path) -> None:
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "log.mcap").write_bytes(b"x")
    with pytest.raises(ConfigError, match="is a directory"):
        write_text(folder, "text", force=True)
    plain = tmp_path / "plain.txt"
    plain.write_text("keep")
    with pytest.raises(ConfigError, match="not a directory"):
        _write_dir(plain, {"a": "b"}, force=True)
    assert (folder / "log.mcap").read_bytes() == b"x"
    assert plain.read_text() == "keep"
    # refused before any work is done
    ran: list[Path] = []

    def enter() -> None:
        with atomic_output(folder, force=True) as tmp:
            ran.append(tmp)

    with pytest.raises(ConfigError, match="is a directory"):
        enter()
    assert ran == []


def test_inputs_are_never_replaced_while_guarded(tmp_path: Path) -> None:
    log = tmp_path / "run" / "walk.mcap"
    log.parent.mkdir()
    log.write_bytes(b"log")
    link = tmp_path / "link.mcap"
    link.symlink_to(log)
    with inputs_guarded():
        note_input(log)
        for target in (log, link, log.parent, tmp_path, Path(os.path.relpath(log))):
            with pytest.raises(ConfigError, match="would replace an input"):
                write_text(target, "schedule", force=True)
        bag = tmp_path / "bag"
        bag.mkdir()
        (bag / "metadata.yaml").write_text("m")
        note_input(bag)  # a ROS 2 bag is noted as its directory: nothing inside it is written
        with pytest.raises(ConfigError, match="would replace an input"):
            write_text(bag / "metadata.yaml", "params", force=True)
        with pytest.raises(ConfigError, match="would replace an input"):
            write_text(bag / "new.json", "x", force=False)
        assert (bag / "metadata.yaml").read_text() == "m"
        write_text(tmp_path / "other.json", "ok", force=True)  # anything else is fine
    assert log.read_bytes() == b"log"
    write_text(tmp_path / "run" / "walk.mcap", "now allowed", force=True)  # outside the guard


@pytest.mark.slow
def test_command_line_refuses_to_replace_its_input(tmp_path: Path) -> None:

    impplan = [sys.executable, "-m", "impplan_cli"]
    log = tmp_path / "walk.mcap"
    sim = [*impplan, "simulate", "walk-rough", "-o", str(log), "--duration", "1"]
    subprocess.run(sim, capture_output=True, check=True)
    before = log.read_bytes()
    errors = subprocess.run(
        [*impplan, "errors", str(log), "--json"], capture_output=True, check=True
    )
    (tmp_path / "e.json").write_bytes(errors.stdout)
    plan = [*impplan, "plan", "--errors", str(tmp_path / "e.json"), "--inertia-log", str(log)]
    plan += ["--b", "0.04,0.04,0.04,0.5,0.5,0.5", "--force", "-o"]
    for target in (log, tmp_path / "e.json"):
        got = subprocess.run([*plan, str(target)], capture_output=True, text=True, check=False)
        assert got.returncode == 2
        assert got.stderr.count("\n") == 1
        assert "would replace an input" in got.stderr
    assert log.read_bytes() == before
    assert json.loads((tmp_path / "e.json").read_bytes()) == json.loads(errors.stdout)


def test_usage_errors_are_one_line(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "impplan_cli", "errors", str(tmp_path), "--frame", "foo"]
    got = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert got.returncode == 2
    assert got.stderr.count("\n") == 1
    assert "'--frame'" in got.stderr
    assert "impplan errors --help" in got.stderr


def test_sigterm_leaves_no_partial_output(tmp_path: Path) -> None:
    out = tmp_path / "big"
    cmd = [sys.executable, "-m", "impplan_cli", "simulate", "walk-rough", "-o", str(out)]
    cmd += ["--format", "ros2-sqlite3", "--duration", "900"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):  # writing has begun
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Terminated." in err
    assert list(tmp_path.iterdir()) == []


def test_debug_anywhere_on_the_line_gives_the_traceback(tmp_path: Path) -> None:
    missing = str(tmp_path / "missing.mcap")
    for args in (["--debug", "errors", missing], ["errors", missing, "--debug"]):
        got = subprocess.run(
            [sys.executable, "-m", "impplan_cli", *args],
            capture_output=True,
            text=True,
            check=False,
        )
        assert got.returncode == 2
        assert "Traceback" in got.stderr
        assert got.stderr.rstrip().endswith("no such file or directory; check the path")


def test_the_working_directory_is_never_an_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    here = tmp_path / "out"
    here.mkdir()
    monkeypatch.chdir(here)
    for target in (Path("."), Path(".."), here):
        with pytest.raises(ConfigError, match="working directory"):
            _write_dir(target, {"a": "b"}, force=True)
    assert here.is_dir()
    assert list(here.iterdir()) == []


def test_a_replaced_directory_comes_back_when_the_rename_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "report"
    _write_dir(out, {"report.html": "old"}, force=False)
    real = os.replace

    def failing(src: str | Path, dst: str | Path) -> None:
        if Path(dst) == out and Path(src).name == "report":  # the new output into place
            raise OSError("disk full")
        real(src, dst)

    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError, match="disk full"):
        _write_dir(out, {"report.html": "new"}, force=True)
    assert _tree(out) == {"report.html": b"old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_two_outputs_of_one_command_never_overlap(tmp_path: Path) -> None:
    with inputs_guarded():
        write_text(tmp_path / "r.json", "first", force=False)
        for target in (tmp_path / "r.json", tmp_path / "r.json" / "x.png", tmp_path):
            with pytest.raises(ConfigError, match="would replace another output"):
                write_text(target, "second", force=True)
    assert (tmp_path / "r.json").read_text() == "first"


def test_an_output_where_none_can_be_written_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "f.txt").write_text("a file")
    with pytest.raises(ConfigError, match="cannot write the output there"):
        write_text(tmp_path / "f.txt" / "x.png", "x", force=False)


def test_an_empty_directory_takes_a_directory_output_without_force(tmp_path: Path) -> None:
    out = tmp_path / "report"
    out.mkdir()
    _write_dir(out, {"report.html": "1"}, force=False)
    assert _tree(out) == {"report.html": b"1"}
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ConfigError, match="is a directory"):  # a file output is refused still
        write_text(empty, "x", force=False)


def test_a_symlink_to_a_directory_is_not_taken_for_the_directory(tmp_path: Path) -> None:
    real = tmp_path / "real"
    _write_dir(real, {"a": "1"}, force=False)
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    with pytest.raises(ConfigError, match="symbolic link to a directory") as err:
        _write_dir(link, {"a": "2"}, force=True)
    assert str(real) in (err.value.hint or "")
    assert _tree(real) == {"a": b"1"}
    assert link.is_symlink()


@pytest.mark.parametrize("force", [False, True])
def test_symbolic_links_are_refused_as_outputs_with_what_they_point_to(
    tmp_path: Path, force: bool
) -> None:
    real_file = tmp_path / "real.json"
    real_file.write_text("keep")
    (tmp_path / "real_dir").mkdir()
    cases = {
        "to a file": (tmp_path / "file_link", real_file),
        "to a directory": (tmp_path / "dir_link", tmp_path / "real_dir"),
        "to nothing": (tmp_path / "dangling", tmp_path / "missing.json"),
    }
    for what, (link, target) in cases.items():
        link.symlink_to(target)
        with pytest.raises(ConfigError, match=f"symbolic link {what}") as err:
            write_text(link, "new", force=force)
        assert str(target) in (err.value.hint or "")
        assert link.is_symlink()
    assert real_file.read_text() == "keep"
    assert not (tmp_path / "missing.json").exists()


def test_overlapping_outputs_of_one_command_are_refused_before_any_work(tmp_path: Path) -> None:
    from impplan_cli.outputs import check_outputs

    log = tmp_path / "s.mcap"
    for pair in ((log, log), (tmp_path / "bag", tmp_path / "bag" / "metadata.yaml")):
        with pytest.raises(ConfigError, match="two outputs of this command would overlap"):
            check_outputs(*pair, None, force=False)
    check_outputs(log, None, tmp_path / "truth.json", force=False)
    assert list(tmp_path.iterdir()) == []


def test_overlap_is_named_before_an_existing_output(tmp_path: Path) -> None:
    from impplan_cli.outputs import check_outputs

    log = tmp_path / "s.mcap"
    log.write_bytes(b"old")
    with pytest.raises(ConfigError, match="would overlap"):
        check_outputs(log, log, force=False)
