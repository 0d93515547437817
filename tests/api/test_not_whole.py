"""A log not read whole is told in the error of a step that fails after reading it: the
lost part is likely why (trials, samples or a window cut off)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from impplan_cli.api.errors import compute_errors
from impplan_cli.api.identify import identify
from impplan_cli.errors import ImpplanError, InputError, SignalError
from impplan_cli.signals.not_whole import read_not_whole, tells_not_whole

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _cut(src: Path, folder: Path, fraction: float) -> Path:
    data = src.read_bytes()
    out = folder / f"cut-{src.name}"
    out.write_bytes(data[: int(len(data) * fraction)])
    return out


def test_identify_on_a_log_cut_short_says_so_beside_what_failed(tmp_path: Path) -> None:
    """Half the identification log is gone, and with it the trials at other stiffnesses: the
    error names the cut as well as the stiffness values."""
    cut = _cut(SAMPLES / "identify.mcap", tmp_path, 0.5)
    with pytest.raises(InputError) as caught:
        identify([cut])
    message = caught.value.message
    assert "not separately identifiable" in message
    assert f"Note: what was read of {cut.name}: truncated (cut short at byte" in message
    assert str(caught.value) == message  # the exception's text is the whole line
    # the whole log fits, without any note
    assert identify([SAMPLES / "identify.mcap"]).logs[0].recovered == ()


@pytest.mark.parametrize(("log", "fraction"), [("walk-rough.mcap", 0.3), ("walk-rough.bag", 0.8)])
def test_an_error_after_the_log_is_read_names_what_was_lost(
    tmp_path: Path, log: str, fraction: float
) -> None:
    """A window past where a cut log ends (MCAP and ROS 1) is empty: the error gives the cut
    too. On the whole log the same window has samples."""
    cut = _cut(SAMPLES / log, tmp_path, fraction)
    read = compute_errors(cut)
    assert read.data.recovered
    end = read.window[1]
    with pytest.raises(SignalError) as caught:
        compute_errors(cut, start_s=end + 1.0, end_s=end + 3.0)
    assert "empty window" in caught.value.message
    assert f"Note: what was read of {cut.name}:" in caught.value.message
    assert compute_errors(SAMPLES / log, start_s=end + 1.0, end_s=end + 3.0).data.recovered == ()
    with pytest.raises(SignalError) as whole:
        compute_errors(SAMPLES / log, start_s=2000.0, end_s=2500.0)
    assert "empty window" in whole.value.message
    assert "Note:" not in whole.value.message


def test_a_bag_folder_with_a_copy_of_its_storage_file_says_why_time_goes_back(
    tmp_path: Path,
) -> None:
    import shutil

    bag = tmp_path / "walk"
    shutil.copytree(SAMPLES / "walk-rough-ros2-mcap", bag)
    storage = next(bag.glob("*.mcap"))
    shutil.copy(storage, bag / f"{storage.stem}_1.mcap")
    with pytest.raises(SignalError) as caught:
        compute_errors(bag)
    assert "timestamps go backwards" in caught.value.message
    assert (
        f"Note: what was read of walk: metadata.yaml does not list {storage.stem}_1.mcap"
        in caught.value.message
    )


def test_a_note_the_message_gives_already_is_not_repeated(tmp_path: Path) -> None:
    cut = _cut(SAMPLES / "walk-rough.mcap", tmp_path, 0.03)
    with pytest.raises(ImpplanError) as caught:
        compute_errors(cut)
    assert "read 0 messages by scanning" in caught.value.message
    assert "Note:" not in caught.value.message
    # nothing of it is readable: the hint is to copy it again, not to record something
    assert "copy the log again" in caught.value.message
    assert "record some data" not in caught.value.message


def test_a_whole_log_without_messages_asks_for_data(tmp_path: Path) -> None:
    from mcap.writer import Writer

    empty = tmp_path / "empty.mcap"
    with empty.open("wb") as f:
        writer = Writer(f)
        writer.start()
        writer.finish()
    with pytest.raises(ImpplanError, match=r"log has no messages; record some data first$"):
        compute_errors(empty)


def test_the_command_prints_it_on_its_one_error_line(tmp_path: Path) -> None:
    cut = _cut(SAMPLES / "identify.mcap", tmp_path, 0.5)
    done = subprocess.run(
        [sys.executable, "-m", "impplan_cli", "identify", str(cut)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("Error: ")
    assert f"what was read of {cut.name}" in lines[0]
    assert "Traceback" not in done.stderr


def test_only_the_logs_read_within_the_call_are_told() -> None:
    from impplan_cli.logs.recover import Recovery

    lost = (Recovery("truncated", "cut short at byte 10"),)
    read_not_whole("outside.mcap", lost)  # no call around it: nothing kept

    @tells_not_whole
    def step(fail: bool) -> None:
        read_not_whole("inside.mcap", lost)
        read_not_whole("whole.mcap", ())
        if fail:
            raise InputError("no trials found")

    step(False)
    with pytest.raises(InputError) as caught:
        step(True)
    assert caught.value.message == (
        "no trials found. Note: what was read of inside.mcap: cut short at byte 10"
    )
