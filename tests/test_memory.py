"""Base pages where the host takes free pages back (impplan_cli.memory)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from impplan_cli.memory import free_page_reporting, prefer_base_pages


def _device(root: Path, name: str, device: str, bits: set[int]) -> None:
    dev = root / name
    dev.mkdir(parents=True)
    (dev / "device").write_text(device + "\n")
    (dev / "features").write_text("".join("1" if i in bits else "0" for i in range(64)) + "\n")


def test_free_page_reporting_is_read_from_the_balloon_features(tmp_path: Path) -> None:
    _device(tmp_path, "virtio0", "0x0002", {5})  # a block device with bit 5: not the balloon
    assert not free_page_reporting(tmp_path)
    _device(tmp_path, "virtio1", "0x0005", {1, 2})  # balloon without reporting
    assert not free_page_reporting(tmp_path)
    _device(tmp_path, "virtio2", "0x0005", {1, 5})
    assert free_page_reporting(tmp_path)


def test_no_virtio_or_unreadable_entries_mean_no_reporting(tmp_path: Path) -> None:
    assert not free_page_reporting(tmp_path / "absent")
    (tmp_path / "virtio0").mkdir()  # no device file
    (tmp_path / "virtio1").mkdir()
    (tmp_path / "virtio1" / "device").write_text("not hex")
    assert not free_page_reporting(tmp_path)
    assert not prefer_base_pages(tmp_path)


def _thp_after(root: Path, env: dict[str, str]) -> tuple[str, str]:
    code = (
        "import sys; from pathlib import Path; from impplan_cli.memory import prefer_base_pages;"
        f"r = prefer_base_pages(Path({str(root)!r}));"
        "line = [s for s in open('/proc/self/status') if s.startswith('THP_enabled')];"
        "print(r, line[0].split()[1] if line else 'none')"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    return out[0], out[1]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux only")
def test_prefer_base_pages_turns_huge_pages_off_for_the_process(tmp_path: Path) -> None:
    _device(tmp_path, "virtio0", "0x0005", {5})
    env = {k: v for k, v in os.environ.items() if k != "IMPPLAN_HUGEPAGES"}
    applied, thp = _thp_after(tmp_path, env)
    if thp == "none":
        pytest.skip("this kernel does not show THP_enabled")
    assert (applied, thp) == ("True", "0")
    # Otherwise the child keeps what it inherits (this process may have turned it off).
    status = Path("/proc/self/status").read_text().splitlines()
    inherited = [s.split()[1] for s in status if s.startswith("THP_enabled")]
    assert _thp_after(tmp_path, {**env, "IMPPLAN_HUGEPAGES": "1"}) == ("False", inherited[0])
    assert _thp_after(tmp_path / "absent", env) == ("False", inherited[0])


def _refaults(root: Path) -> tuple[str, int]:
    """Page faults of touching 8 MB again after freeing it, in a child."""
    code = (
        "import resource; from pathlib import Path; import numpy as np;"
        "from impplan_cli.memory import prefer_base_pages;"
        f"r = prefer_base_pages(Path({str(root)!r}));"
        "a = np.ones(1 << 20); del a;"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt;"
        "b = np.ones(1 << 20);"
        "print(r, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)"
    )
    env = {k: v for k, v in os.environ.items() if k != "IMPPLAN_HUGEPAGES"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_with_base_pages_freed_memory_is_reused_without_faults(tmp_path: Path) -> None:
    _device(tmp_path, "virtio0", "0x0005", {5})
    applied, faults = _refaults(tmp_path)
    if applied != "True":
        pytest.skip("prctl(PR_SET_THP_DISABLE) is not allowed here")
    assert faults < 50  # 8 MB of fresh base pages are 2048 faults; glibc's own setting
    # (nothing applied) trims the heap after the free and faults a few hundred times here.
