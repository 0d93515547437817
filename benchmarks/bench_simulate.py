"""``impplan simulate walk-rough --duration 3600`` against rosbags' writer alone.

The baseline is rosbags' ROS 2 writer (mcap storage) writing the same number of messages,
of the same sizes and topics, already serialised: the cost of the container alone. The
target is that simulating, serialising and writing the whole log takes at most 3 times as
long. ``IMPPLAN_BENCH_SCALE`` scales the duration (default 1.0: one hour at 400 Hz).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return path.stat().st_size


def rosbags_alone(path: Path, sample_log: Path, samples: int) -> tuple[float, float, int]:
    """Write ``samples`` times one message per topic of ``sample_log`` (same payloads) with
    rosbags' ROS 2 writer; returns wall and CPU seconds and the number of messages."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from impplan_cli.logs.reader import open_log

    store = get_typestore(Stores.ROS2_HUMBLE)
    payloads: dict[str, tuple[str, bytes]] = {}
    with open_log(sample_log) as log:
        for msg in log.messages():
            if msg.topic not in payloads:
                payloads[msg.topic] = (log.topics[msg.topic].msgtype, msg.data)
    per_sample = [(t, d) for t, (_, d) in payloads.items() if t != "/impplan_truth"]
    wall, cpu = time.perf_counter(), time.process_time()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {t: writer.add_connection(t, m, typestore=store) for t, (m, _) in payloads.items()}
        writer.write(conns["/impplan_truth"], 0, payloads["/impplan_truth"][1])
        order = [(conns[t], d) for t, d in per_sample]
        t_ns = 1_700_000_000_000_000_000
        for _ in range(samples):
            for conn, data in order:
                writer.write(conn, t_ns, data)
            t_ns += 2_500_000
    return time.perf_counter() - wall, time.process_time() - cpu, samples * len(order) + 1


def main() -> None:
    """Print the simulate and baseline timings (wall and CPU) and their ratios."""
    from impplan_cli.api.simulate import simulate

    scale = float(os.environ.get("IMPPLAN_BENCH_SCALE", "1.0"))
    duration = 3600.0 * scale
    scratch = Path(tempfile.mkdtemp(prefix="impplan-bench-"))
    try:
        probe = scratch / "probe.mcap"
        simulate("walk-rough", probe, duration_s=1.0)
        samples = round(duration * 400) + 1
        wall, cpu, count = rosbags_alone(scratch / "baseline", probe, samples)
        shutil.rmtree(scratch / "baseline")
        print(
            f"   rosbags' writer alone (ros2, mcap storage), {count} messages: "
            f"{wall:.1f} s wall, {cpu:.1f} s CPU"
        )
        for label, name in (("mcap", "walk.mcap"), ("ros2-mcap", "walk-ros2")):
            path = scratch / name
            w0, c0 = time.perf_counter(), time.process_time()
            result = simulate("walk-rough", path, fmt=label, duration_s=duration)
            w1, c1 = time.perf_counter() - w0, time.process_time() - c0
            print(
                f"   simulate walk-rough --duration {duration:g} --format {label}: "
                f"{w1:.1f} s wall, {c1:.1f} s CPU, {result.samples} samples, "
                f"{sum(result.messages.values())} messages, {_size(path) / 1e6:.0f} MB"
            )
            print(
                f"   ratio simulate ({label}) / rosbags writer: {w1 / wall:.2f} wall, "
                f"{c1 / cpu:.2f} CPU (target <= 3)"
            )
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
