"""Page size of the process's memory: base pages on VMs that report free pages to the host.

A virtio balloon with free page reporting (``VIRTIO_BALLOON_F_REPORTING``) hands every
free block of huge-page size back to the host a few seconds after it is freed. The first
touch of a transparent huge page on such a block then waits for the host to back 2 MB at
once: on a 2-core VM of this kind, touching 400 MB of new memory takes about 3 s with
huge pages and 0.2 s with base pages, and reading an hour-long log allocates several
hundred MB. :func:`prefer_base_pages` turns transparent huge pages off for this process
(and its children) there, and does nothing elsewhere. The command line calls it at
start-up; ``IMPPLAN_HUGEPAGES=1`` keeps huge pages.

With base pages every 4 kB of fresh memory costs a page fault, and glibc's malloc hands
large freed blocks back to the kernel (``munmap``, or trimming the heap), so a loop that
allocates and frees arrays of a few hundred kB (the estimators on each trial set) faults
on every call: 20 to 30 % of their time here. :func:`prefer_base_pages` therefore also
has malloc serve blocks up to 64 MiB from its heap and keep up to 256 MiB of freed heap
for reuse (``mallopt``). Peak memory can grow a little (blocks freed inside the heap are
reused, not returned): about 80 MB on ``impplan errors`` of an hour-long log.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

VIRTIO_DEVICES = Path("/sys/bus/virtio/devices")
_BALLOON = 5  # virtio device id of the memory balloon
_F_REPORTING = 5  # feature bit: free page reporting
_PR_SET_THP_DISABLE = 41
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 64 << 20
"""Blocks at least this large are mapped on their own (and unmapped when freed), bytes."""
TRIM_THRESHOLD = 256 << 20
"""Freed heap beyond this much is handed back to the kernel, bytes."""


def free_page_reporting(devices: Path = VIRTIO_DEVICES) -> bool:
    """Whether a virtio balloon with free page reporting is bound under ``devices``."""
    try:
        entries = list(devices.iterdir())
    except OSError:
        return False
    for dev in entries:
        try:
            if int((dev / "device").read_text().strip(), 16) != _BALLOON:
                continue
            features = (dev / "features").read_text().strip()
        except (OSError, ValueError):
            continue
        # One character per feature bit, bit 0 first.
        if len(features) > _F_REPORTING and features[_F_REPORTING] == "1":
            return True
    return False


def prefer_base_pages(devices: Path = VIRTIO_DEVICES) -> bool:
    """Turn transparent huge pages off for this process where free pages are reported,
    and keep freed memory for reuse (see the module's docstring).

    Returns:
        True when the setting was applied (Linux, free page reporting on, and
        ``IMPPLAN_HUGEPAGES`` not set to 1).
    """
    if not sys.platform.startswith("linux") or os.environ.get("IMPPLAN_HUGEPAGES") == "1":
        return False
    if not free_page_reporting(devices):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        applied = int(libc.prctl(_PR_SET_THP_DISABLE, 1, 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False
    mallopt = getattr(libc, "mallopt", None)  # glibc's; other C libraries keep their own
    if applied and mallopt is not None:
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    return applied
