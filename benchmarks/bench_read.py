"""Reading speed: ``impplan errors`` against the I/O limit and the plain library iteration.

Generates a 1-hour, 400 Hz walking log (measured and reference PoseStamped and
TwistStamped: 4 topics x 1.44 M messages, about 730 MB of messages) in bare
MCAP (uncompressed chunks, and zstd chunks), ROS 2 sqlite3, ROS 1 and ROS 2 mcap, cached under
``bench_output/read/`` so reruns skip generation. ``IMPPLAN_BENCH_SCALE``
(default 1.0) scales the duration. Then, per format, in the same run:

- (a) reading the file's bytes once: from a warm page cache (after one warm-up read: a
  memory copy), and cold (the file's pages dropped from the cache first, with
  ``posix_fadvise(DONTNEED)``: the storage's own read speed, the I/O limit of a log that is
  not already in memory);
- (b) the library's raw iteration: rosbags' ``AnyReader.messages()`` (bare MCAP:
  the mcap reader's ``iter_messages()``), without deserialising;
- (c) deserialising every message with rosbags, timed on the first 10 % and
  extrapolated;
- ``impplan errors LOG --json`` end to end as a subprocess, with its peak RSS,
  and again on a log a quarter as long (streaming: memory beyond the output
  arrays must not grow with the log's length); and cold, in turn with cold (a), the best
  of three of each (the storage's speed drifts from run to run).

The 4x target is judged against (a) cold, the I/O limit: a warm read is a memory copy
(about 0.1 s for 730 MB here), which no command that starts an interpreter and imports
numpy comes within 4x of; that ratio is printed too.

Also the fast path's own working memory (tracemalloc peak minus its output
arrays) for both lengths, and a cProfile of ``compute_errors`` on the MCAP log
grouped by module, to show where the time goes.
"""

from __future__ import annotations

import cProfile
import json
import os
import pstats
import subprocess
import sys
import time
import tracemalloc
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import Compression, LogWriter

OUT = Path("bench_output/read")
RATE_HZ = 400
T0_NS = 1_700_000_000_000_000_000
FORMATS: list[tuple[str, LogFormat, str]] = [
    ("mcap", LogFormat.MCAP, "walk_raw.mcap"),
    ("mcap-zstd", LogFormat.MCAP, "walk.mcap"),
    ("ros2-sqlite3", LogFormat.ROS2_SQLITE3, "walk_sqlite"),
    ("ros1", LogFormat.ROS1, "walk.bag"),
    ("ros2-mcap", LogFormat.ROS2_MCAP, "walk_ros2mcap"),
]
COMPRESSION: dict[str, Compression] = {"walk_raw.mcap": "none"}
"""Bare MCAP twice: uncompressed chunks (the ~730 MB of the issue) and zstd (the writer default)."""
TOPICS = [
    ("/state/pose", "geometry_msgs/msg/PoseStamped"),
    ("/state/twist", "geometry_msgs/msg/TwistStamped"),
    ("/base_ref/pose", "geometry_msgs/msg/PoseStamped"),
    ("/base_ref/twist", "geometry_msgs/msg/TwistStamped"),
]
BLOCK = 100_000


# -- generating ---------------------------------------------------------------------------------


def _template(log: LogWriter, handle: int, msgtype: str) -> tuple[bytes, int, list[int]]:
    """One serialised message, the offset of its stamp and of its float64 fields."""
    marks = [1000.5 + k for k in range(7)]
    sec, nsec = 0x5A3C1E2F, 0x2B1D3C4E
    t = sec * 1_000_000_000 + nsec
    if msgtype.endswith("PoseStamped"):
        msg = log.pose_stamped(t, "odom", marks[:3], marks[3:7])
        n_fields = 7
    else:
        msg = log.twist_stamped(t, "odom", marks[:3], marks[3:6])
        n_fields = 6
    raw = log.serialize(handle, msg)
    stamp_at = raw.find(np.array([sec, nsec], dtype="<u4").tobytes())
    offsets = [raw.find(np.float64(m).tobytes()) for m in marks[:n_fields]]
    if stamp_at < 0 or min(offsets) < 0:
        raise RuntimeError(f"cannot locate the fields of {msgtype}")
    return raw, stamp_at, offsets


def _values(i0: int, n: int, seed: int) -> dict[str, NDArray[np.float64]]:
    """Reference and measured states for samples i0 .. i0 + n (seeded, smooth plus noise)."""
    t = (i0 + np.arange(n)) / RATE_HZ
    rng = np.random.default_rng(seed + i0)
    p_ref = np.column_stack([0.5 * t, 0.02 * np.sin(2 * np.pi * t), 0.45 + 0 * t])
    v_ref = np.column_stack([0.5 + 0 * t, 0.04 * np.pi * np.cos(2 * np.pi * t), 0 * t])
    q_ref = Rotation.from_euler("z", 0.3 * np.sin(0.5 * t)[:, None]).as_quat()
    w_ref = np.column_stack([0 * t, 0 * t, 0.15 * np.cos(0.5 * t)])
    x = rng.normal(scale=[0.01, 0.01, 0.005, 0.02, 0.01, 0.03], size=(n, 6))
    xdot = rng.normal(scale=[0.1, 0.1, 0.05, 0.3, 0.2, 0.1], size=(n, 6))
    q_meas = (Rotation.from_rotvec(x[:, 3:]) * Rotation.from_quat(q_ref)).as_quat()
    return {
        "/state/pose": np.column_stack([p_ref + x[:, :3], q_meas]),
        "/state/twist": np.column_stack([v_ref + xdot[:, :3], w_ref + xdot[:, 3:]]),
        "/base_ref/pose": np.column_stack([p_ref, q_ref]),
        "/base_ref/twist": np.column_stack([v_ref, w_ref]),
    }


def generate(path: Path, fmt: LogFormat, n: int, compression: Compression | None = None) -> None:
    """Write ``n`` messages per topic: one template per topic, stamps and values patched in."""
    tmp = path.with_name(path.name + ".partial")
    if tmp.is_dir():
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    elif tmp.exists():
        tmp.unlink()
    with LogWriter(tmp, fmt, compression=compression) as log:
        handles = [log.add_topic(topic, msgtype) for topic, msgtype in TOPICS]
        templates = [_template(log, h, mt) for h, (_, mt) in zip(handles, TOPICS, strict=True)]
        write = log.write_raw
        for i0 in range(0, n, BLOCK):
            m = min(BLOCK, n - i0)
            t_ns = T0_NS + (i0 + np.arange(m, dtype=np.int64)) * (1_000_000_000 // RATE_HZ)
            values = _values(i0, m, seed=7)
            blobs = []
            for (topic, _), (raw, stamp_at, offsets) in zip(TOPICS, templates, strict=True):
                buf = np.tile(np.frombuffer(raw, dtype=np.uint8), (m, 1))
                sec, nsec = np.divmod(t_ns, 1_000_000_000)
                buf[:, stamp_at : stamp_at + 8] = (
                    np.column_stack([sec, nsec]).astype("<u4").view(np.uint8)
                )
                vals = np.ascontiguousarray(values[topic], dtype="<f8").view(np.uint8)
                for j, off in enumerate(offsets):
                    buf[:, off : off + 8] = vals[:, 8 * j : 8 * j + 8]
                size = len(raw)
                data = buf.tobytes()
                blobs.append([data[k * size : (k + 1) * size] for k in range(m)])
            for k, t in enumerate(t_ns.tolist()):
                for h, blob in zip(handles, blobs, strict=True):
                    write(h, t, blob[k])
    tmp.rename(path)


def log_path(name: str, fmt: LogFormat, n: int) -> Path:
    """The cached log of ``n`` messages per topic, generated when missing."""
    stem, dot, ext = name.partition(".")
    path = OUT / f"{stem}_{n}{dot}{ext}"
    if not path.exists():
        OUT.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        generate(path, fmt, n, COMPRESSION.get(name))
        print(f"   generated {path} in {time.perf_counter() - start:.0f} s", flush=True)
    return path


# -- measuring ----------------------------------------------------------------------------------


def files_of(path: Path) -> list[Path]:
    """The files of a log (a ROS 2 bag is a directory)."""
    return sorted(f for f in path.iterdir() if f.is_file()) if path.is_dir() else [path]


@dataclass(frozen=True)
class Timing:
    """Wall-clock and CPU seconds of one measurement (CPU: user + system).

    The machine is shared: wall-clock time includes waiting for a core, CPU time
    does not, so ratios are given for both.
    """

    wall: float
    cpu: float


class _Clock:
    def __enter__(self) -> _Clock:
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.timing = Timing(time.perf_counter() - self.wall, time.process_time() - self.cpu)


def evict(path: Path) -> None:
    """Drop the log's pages from the page cache (clean pages; the next read is the storage's)."""
    for f in files_of(path):
        fd = os.open(f, os.O_RDONLY)
        try:
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
        finally:
            os.close(fd)


COLD_RUNS = 3


def cold_pair(path: Path, samples: int) -> tuple[Timing, Timing, Timing]:
    """(a), :func:`floor` and ``impplan errors`` from the storage: the best of ``COLD_RUNS``
    of each, taken in turn (the storage's speed drifts), each after the log's pages were
    dropped."""
    a: list[Timing] = []
    low: list[Timing] = []
    err: list[Timing] = []
    for _ in range(COLD_RUNS):
        evict(path)
        a.append(read_bytes(path))
        evict(path)
        low.append(floor(path, samples))
        evict(path)
        err.append(run_errors(path)[0])
    return tuple(min(runs, key=lambda t: t.wall) for runs in (a, low, err))  # type: ignore[return-value]


OUTPUT_BYTES_PER_SAMPLE = 2 * (8 + 7 * 8) + 2 * (8 + 6 * 8)
"""What the signals of one sample of the benchmark log take as arrays: two poses (stamp,
position, quaternion) and two twists (stamp, linear, angular), int64 and float64."""

_FLOOR = """
import sys
import numpy as np
from impplan_cli.memory import prefer_base_pages
prefer_base_pages()
block = bytearray(16 << 20)
for name in sys.argv[2:]:
    with open(name, "rb", buffering=0) as f:
        while f.readinto(block):
            pass
np.ones(int(sys.argv[1]), np.uint8)
"""


def floor(path: Path, samples: int) -> Timing:
    """A fresh process that imports numpy, reads the log's bytes once and first touches as
    much new memory as ``impplan errors``'s signal arrays take (with the command line's
    page settings), and decodes nothing: what any reader that builds those arrays pays
    before its first message."""
    files = [str(f) for f in files_of(path)]
    size = str(samples * OUTPUT_BYTES_PER_SAMPLE)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", _FLOOR, size, *files], check=True)
    return Timing(time.perf_counter() - start, float("nan"))


def read_bytes(path: Path) -> Timing:
    """(a) Reading every byte of the log once."""
    block = bytearray(16 << 20)
    with _Clock() as clock:
        for f in files_of(path):
            with f.open("rb", buffering=0) as fh:
                while fh.readinto(block):
                    pass
    return clock.timing


def raw_iteration(path: Path, fmt: LogFormat) -> tuple[Timing, int]:
    """(b) The library's raw iteration over every message (opening included), and the count."""
    count = 0
    with _Clock() as clock:
        if fmt is LogFormat.MCAP:
            from mcap.reader import make_reader

            with path.open("rb") as f:
                for _ in make_reader(f).iter_messages():
                    count += 1
        else:
            from rosbags.highlevel import AnyReader

            with AnyReader([path]) as reader:
                for _ in reader.messages():
                    count += 1
    return clock.timing, count


def deserialise(path: Path, fmt: LogFormat, total: int, share: float = 0.1) -> Timing:
    """(c) Iterating and deserialising every message with rosbags, extrapolated from a share."""
    from rosbags.typesys import Stores, get_typestore

    limit = max(1, int(total * share))
    with _Clock() as clock:
        if fmt is LogFormat.MCAP:
            from mcap.reader import make_reader

            store = get_typestore(Stores.ROS2_HUMBLE)
            types = dict(TOPICS)
            with path.open("rb") as f:
                for i, (_, channel, message) in enumerate(make_reader(f).iter_messages()):
                    store.deserialize_cdr(message.data, types[channel.topic])
                    if i + 1 >= limit:
                        break
        else:
            from rosbags.highlevel import AnyReader

            with AnyReader([path]) as reader:
                for i, (conn, _, data) in enumerate(reader.messages()):
                    reader.deserialize(data, conn.msgtype)
                    if i + 1 >= limit:
                        break
    scale = total / limit
    return Timing(clock.timing.wall * scale, clock.timing.cpu * scale)


def compile_package() -> None:
    """Write the package's bytecode, as an installed copy has it.

    ``pip install`` compiles a package's modules when it installs them, and an editable
    install writes their bytecode on the first import; with ``PYTHONDONTWRITEBYTECODE`` set,
    every start would compile them from source again (about 0.05 s), which no installed
    copy does.
    """
    import compileall

    import impplan_cli

    compileall.compile_dir(Path(impplan_cli.__file__).parent, quiet=1)


def run_errors(path: Path) -> tuple[Timing, int, dict[str, Any]]:
    """``impplan errors LOG --json`` as a subprocess under ``/usr/bin/time``.

    Returns its wall and CPU seconds, its peak RSS (bytes) and its JSON output.
    """
    import tempfile

    cmd = [sys.executable, "-m", "impplan_cli", "errors", str(path), "--json"]
    with tempfile.NamedTemporaryFile("r") as usage:
        proc = subprocess.run(
            ["/usr/bin/time", "-o", usage.name, "-f", "%e %U %S %M", *cmd],
            capture_output=True,
            check=False,
        )
        if proc.returncode:
            raise RuntimeError(f"impplan errors failed: {proc.stderr.decode()[-500:]}")
        wall, user, system, peak_kb = usage.read().split()[-4:]
    timing = Timing(float(wall), float(user) + float(system))
    return timing, int(peak_kb) * 1024, json.loads(proc.stdout)


def fast_working_memory(path: Path) -> tuple[int, int]:
    """Peak traced memory of the fast path's extraction and the bytes of its output arrays."""
    from impplan_cli.logs.reader import open_log
    from impplan_cli.signals.fastpath import extract_fast
    from impplan_cli.signals.load import resolve_profile
    from impplan_cli.signals.profile import TRACKING_KEYS

    with open_log(path) as log:
        prof = resolve_profile(log, None, needed=("measured.pose", "reference.pose"))
        specs = {k: s for k in TRACKING_KEYS if (s := prof.get(k)) is not None}
        tracemalloc.start()
        fast = extract_fast(log, specs, time=prof.time)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    if set(fast) != set(specs):
        raise RuntimeError(f"fast path read only {sorted(fast)} of {sorted(specs)}")
    out = sum(a.nbytes for s in fast.values() for a in vars(s).values() if hasattr(a, "nbytes"))
    return peak, out


def profile_errors(path: Path) -> None:
    """Where ``compute_errors`` spends its time, grouped by module."""
    from impplan_cli.api.errors import compute_errors

    prof = cProfile.Profile()
    start = time.perf_counter()
    prof.enable()
    compute_errors(path)
    prof.disable()
    wall = time.perf_counter() - start
    stats = pstats.Stats(prof)
    groups: dict[str, float] = {}
    for (file, _, _), (_, _, tottime, _, _) in stats.stats.items():  # type: ignore[attr-defined]
        groups[_group(file)] = groups.get(_group(file), 0.0) + tottime
    print(f"   profile of compute_errors({path.name}): {wall:.2f} s in process")
    for name, seconds in sorted(groups.items(), key=lambda kv: -kv[1])[:7]:
        print(f"     {name:<36} {seconds:7.2f} s  {100 * seconds / wall:5.1f} %")
    top = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:6]  # type: ignore[attr-defined]
    print("   top functions by own time:")
    for (file, line, func), (_, _, tottime, _, _) in top:
        print(f"     {tottime:7.3f} s  {_group(file)}:{func} (line {line})")


def _group(file: str) -> str:
    for marker in ("impplan_cli/", "rosbags/", "mcap/", "numpy/", "scipy/"):
        if marker in file:
            tail = file.split(marker, 1)[1]
            if marker == "impplan_cli/":
                return "impplan_cli/" + tail
            return marker.rstrip("/")
    return "builtins/other" if file in ("~", "") else "other"


# -- report -------------------------------------------------------------------------------------


def split_errors(path: Path) -> dict[str, Timing]:
    """``compute_errors``' stages timed in process: open, read signals, align, errors."""
    from impplan_cli.core.tracking.errors import ErrorSeries
    from impplan_cli.logs.reader import open_log
    from impplan_cli.signals.align import align
    from impplan_cli.signals.extract import extract
    from impplan_cli.signals.load import resolve_profile
    from impplan_cli.signals.profile import TRACKING_KEYS

    stages: dict[str, Timing] = {}
    with _Clock() as clock:
        log = open_log(path)
        prof = resolve_profile(log, None, needed=("measured.pose", "reference.pose"))
        specs = {k: s for k in TRACKING_KEYS if (s := prof.get(k)) is not None}
    stages["open"] = clock.timing
    with _Clock() as clock:
        series: Any = extract(log, specs, time=prof.time)
    stages["read"] = clock.timing
    log.close()
    with _Clock() as clock:
        a = align(
            log.start_ns,
            series["measured.pose"],
            series["reference.pose"],
            series.get("measured.twist"),
            series.get("reference.twist"),
        )
    stages["align"] = clock.timing
    with _Clock() as clock:  # as the command takes them: block by block
        inputs = (a.p_meas, a.q_meas, a.p_ref, a.q_ref, a.v_meas, a.w_meas, a.v_ref, a.w_ref)
        ErrorSeries(inputs).maxima(a.t, valid=a.valid)
    stages["errors"] = clock.timing
    return stages


@dataclass(frozen=True)
class Row:
    """The figures of one format."""

    name: str
    size: int
    a: Timing
    b: Timing
    c: Timing
    err: Timing
    peak: int
    peak_small: int
    stages: dict[str, Timing]
    a_cold: Timing
    floor_cold: Timing
    err_cold: Timing


def _verdict(row: Row, attr: str) -> str:
    """Against (b) warm, and (MCAP, ROS 1) within 4x of (a) cold, both taken cold."""
    err, b = getattr(row.err, attr), getattr(row.b, attr)
    sqlite = row.name.startswith("ros2-sqlite3")
    near_io = row.err_cold.wall <= 4 * row.a_cold.wall
    ok = err <= (1.0 if sqlite else 0.25) * b and (sqlite or near_io)
    return "met" if ok and row.peak < 1.5e9 else "NOT met"


def report(rows: list[Row]) -> None:
    """The table: seconds (wall / CPU), ratios, peak memory, stages."""
    print()
    print(
        f"   {'format':<14}{'MB':>5}{'(a) s':>7}{'(b) s wall/cpu':>16}{'(c) s*':>8}"
        f"{'errors wall/cpu':>17}{'err/(b) w/c':>13}{'err/(a) w/c':>13}"
        f"{'peak MB':>8}{'1/4':>6}  wall  cpu"
    )
    for r in rows:
        print(
            f"   {r.name:<14}{r.size / 1e6:5.0f}{r.a.wall:7.2f}{r.b.wall:9.1f}/{r.b.cpu:6.1f}"
            f"{r.c.wall:8.0f}{r.err.wall:10.1f}/{r.err.cpu:6.1f}"
            f"{r.err.wall / r.b.wall:7.2f}/{r.err.cpu / r.b.cpu:5.2f}"
            f"{r.err.wall / r.a.wall:7.0f}/{r.err.cpu / max(r.a.cpu, 1e-3):5.0f}"
            f"{r.peak / 1e6:8.0f}{r.peak_small / 1e6:6.0f}"
            f"  {_verdict(r, 'wall'):<8} {_verdict(r, 'cpu')}"
        )
    print("   targets: MCAP, ROS 1: errors <= 0.25x (b) and <= 4x (a); sqlite3 <= 1.0x (b);")
    print("   err/(a) above is against (a) warm, a memory copy; the verdict takes (a) cold,")
    print("   the I/O limit. Cold, both from the storage:")
    for r in rows:
        print(
            f"   {r.name:<14}(a) cold {r.a_cold.wall:6.2f} s, errors cold {r.err_cold.wall:6.2f} s:"
            f" {r.err_cold.wall / r.a_cold.wall:5.1f}x (a) cold (4x: "
            f"{'met' if r.err_cold.wall <= 4 * r.a_cold.wall else 'NOT met'})"
        )
    print("   The floor: a process that imports numpy, reads the log once and first touches")
    print("   the memory of the signal arrays, decoding nothing (cold, against 4x (a) cold):")
    for r in rows:
        low, a = r.floor_cold.wall, r.a_cold.wall
        print(
            f"   {r.name:<14}floor {low:6.2f} s = {low / a:4.1f}x (a) cold,"
            f" leaving {4 * a - low:6.2f} s of the 4x for decoding"
        )
    print("   peak < 1.5 GB. (c) timed on the first 10 % and extrapolated.")
    print(f"   Cold: best of {COLD_RUNS} of (a) and of errors, in turn, pages dropped each time.")
    print()
    print("   compute_errors in process, CPU s per stage (wall in brackets):")
    for r in rows:
        text = "  ".join(f"{k} {t.cpu:5.2f} ({t.wall:5.2f})" for k, t in r.stages.items())
        print(f"   {r.name:<14}{text}")


def main() -> None:
    """Generate (or reuse) the logs, measure, print the table."""
    scale = float(os.environ.get("IMPPLAN_BENCH_SCALE", "1.0"))
    n = max(1000, round(3600 * scale * RATE_HZ))
    quarter = n // 4
    only = os.environ.get("IMPPLAN_BENCH_FORMATS")
    print(f"   scale {scale}: {n} messages per topic, {4 * n} in all", flush=True)
    compile_package()
    rows = []
    for name, fmt, file in FORMATS:
        if only and name not in only.split(","):
            continue
        path = log_path(file, fmt, n)
        small = log_path(file, fmt, quarter)
        size = sum(f.stat().st_size for f in files_of(path))
        t_a_cold, t_floor_cold, t_err_cold = cold_pair(path, n)
        t_a = read_bytes(path)  # warm now
        t_b, count = raw_iteration(path, fmt)
        t_c = deserialise(path, fmt, count)
        t_err, peak, result = run_errors(path)
        if result["samples"] < n * 0.99:
            raise RuntimeError(f"impplan errors used only {result['samples']} samples")
        _, peak_small, _ = run_errors(small)
        stages = split_errors(path)
        cold = {"a_cold": t_a_cold, "floor_cold": t_floor_cold, "err_cold": t_err_cold}
        rows.append(Row(name, size, t_a, t_b, t_c, t_err, peak, peak_small, stages, **cold))
        print(
            f"   {name}: {size / 1e6:.0f} MB, (a) {t_a.wall:.2f} s, (b) {t_b.wall:.1f} s"
            f" (cpu {t_b.cpu:.1f}), (c) {t_c.wall:.0f} s, errors {t_err.wall:.1f} s"
            f" (cpu {t_err.cpu:.1f}), peak {peak / 1e6:.0f} MB"
            f" ({peak_small / 1e6:.0f} MB at 1/4 length)",
            flush=True,
        )
        work, out = fast_working_memory(path)
        work_small, out_small = fast_working_memory(small)
        print(
            f"     fast path working memory beyond its outputs: {(work - out) / 1e6:.0f} MB"
            f" (outputs {out / 1e6:.0f} MB); at 1/4 length {(work_small - out_small) / 1e6:.0f} MB"
            f" (outputs {out_small / 1e6:.0f} MB)",
            flush=True,
        )
    report(rows)
    if not only or "mcap" in only.split(","):
        print()
        profile_errors(log_path(FORMATS[0][2], FORMATS[0][1], n))


if __name__ == "__main__":
    main()
