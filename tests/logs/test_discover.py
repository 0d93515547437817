"""Finding the logs in folders: every format, a ROS 2 bag once, files that are not logs."""

from __future__ import annotations

import shutil
from pathlib import Path

from impplan_cli.logs.discover import find_logs, is_url, local_log
from impplan_cli.logs.formats import detect_format

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def test_a_folder_gives_each_log_once_a_bag_as_one(fleet: tuple[Path, list[Path]]) -> None:
    folder, logs = fleet
    found = find_logs([str(folder)])
    assert sorted(found.logs) == sorted(str(p) for p in logs)
    assert found.searched
    assert not found.bad  # README.md and notes.json are not logs, and not bad ones
    formats = {detect_format(p).value for p in found.logs}
    assert formats == {"mcap", "ros1", "ros2-sqlite3", "ros2-mcap"}


def test_the_sample_logs_folder_holds_its_eight_logs() -> None:
    """Logs written by the simulator's writers, zstd-compressed bags, an expected/ folder of
    JSON beside them."""
    found = find_logs([str(SAMPLES)])
    names = [Path(p).name for p in found.logs]
    assert names == sorted(names)
    assert set(names) == {
        "bound-change-ros2-sqlite3",
        "crawl.bag",
        "identify.mcap",
        "push-ros2-mcap",
        "walk-rough-ros2-mcap",
        "walk-rough-ros2-sqlite3",
        "walk-rough.bag",
        "walk-rough.mcap",
    }
    assert not found.bad


def test_a_log_given_twice_is_read_once_and_bad_inputs_are_listed(tmp_path: Path) -> None:
    walk = SAMPLES / "walk-rough.mcap"
    (tmp_path / "hidden").mkdir()
    shutil.copy(walk, tmp_path / "renamed.dat")  # a log by its bytes, whatever its name
    shutil.copy(walk, tmp_path / "hidden" / ".old.mcap")  # hidden: not searched
    (tmp_path / "fake.mcap").write_text("not an mcap file")
    (tmp_path / "empty").mkdir()
    found = find_logs([str(walk), str(SAMPLES / "walk-rough.mcap"), str(tmp_path), "nowhere.bag"])
    assert found.logs == (str(walk), str(tmp_path / "renamed.dat"))
    bad = dict(found.bad)
    assert set(bad) == {str(tmp_path / "fake.mcap"), "nowhere.bag"}
    assert "not a log impplan reads" in bad[str(tmp_path / "fake.mcap")]
    assert "no such file" in bad["nowhere.bag"]
    assert find_logs([str(tmp_path / "empty")]).bad[0][1].endswith("no logs in this folder")


def test_urls_are_fetched_by_fsspec_under_the_logs_name(tmp_path: Path) -> None:
    url = (SAMPLES / "crawl.bag").resolve().as_uri()
    assert is_url(url)
    assert is_url("simplecache::s3://bucket/walk.mcap")
    assert not is_url("C:/logs/walk.mcap")
    assert find_logs([url]).logs == (url,)
    with local_log(url) as path:
        assert Path(path).name == "crawl.bag"
        assert Path(path).read_bytes() == (SAMPLES / "crawl.bag").read_bytes()
        copy = Path(path)
    assert not copy.exists()
