"""The shipped ``sample_logs/``: what they are, how to regenerate them, and how to verify them.

Regenerate all of them (and their README) with::

    python -m impplan_cli.api.sample_logs sample_logs --force

and check that the shipped files still hold exactly what the simulator writes with::

    python -m impplan_cli.api.sample_logs sample_logs --verify

Verification compares the decoded data, not the container bytes: every sample of every
signal (stamps exactly, values to 1e-9 relative), the first message of each topic in full,
and the ground-truth metadata.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from impplan_cli.api.simulate import SimulateResult, simulate
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.writers import Compression
from impplan_cli.outputs import write_text

FIG7_B0 = [0.06, 0.055, 0.05, math.pi / 6, math.pi / 6, math.pi / 6]
FIG7_TIGHT = [0.02, 0.02, 0.02, math.pi / 6, math.pi / 6, math.pi / 6]


@dataclass(frozen=True)
class SampleSpec:
    """One shipped sample log.

    Attributes:
        file: Its name in ``sample_logs/`` (a directory for ROS 2 bags).
        scenario: The scenario.
        fmt: The container format.
        seed: The seed.
        duration_s: The duration, s (None: the scenario's own).
        overrides: Parameter overrides, shaped like a ``--config`` file.
        compression: Container compression.
        about: One line on what it is for.
    """

    file: str
    scenario: str
    fmt: LogFormat
    seed: int
    duration_s: float | None
    compression: Compression | None
    about: str
    overrides: dict[str, Any] = field(default_factory=dict)


SAMPLES: tuple[SampleSpec, ...] = (
    SampleSpec(
        "walk-rough.mcap",
        "walk-rough",
        LogFormat.MCAP,
        1,
        12.0,
        "zstd",
        "walking on rough terrain with the reference gains; `impplan errors` reads it (demo)",
    ),
    SampleSpec(
        "walk-rough.bag",
        "walk-rough",
        LogFormat.ROS1,
        1,
        4.0,
        "bz2",
        "the first 4 s of walk-rough.mcap as a ROS 1 bag",
    ),
    SampleSpec(
        "walk-rough-ros2-sqlite3",
        "walk-rough",
        LogFormat.ROS2_SQLITE3,
        1,
        4.0,
        "zstd",
        "the first 4 s of walk-rough.mcap as a ROS 2 bag, sqlite3 storage",
    ),
    SampleSpec(
        "walk-rough-ros2-mcap",
        "walk-rough",
        LogFormat.ROS2_MCAP,
        1,
        4.0,
        "zstd",
        "the first 4 s of walk-rough.mcap as a ROS 2 bag, mcap storage",
    ),
    SampleSpec(
        "identify.mcap",
        "identify",
        LogFormat.MCAP,
        1,
        None,
        "zstd",
        "the identification procedure, one displacement per axis and stiffness, once each",
        {
            "identify": {
                "displacements": {"x": [0.035], "y": [0.035], "z": [0.15]},
                "repetitions": 1,
                "ramp_s": 0.2,
                "hold_s": 0.2,
                "free_s": 1.6,
            }
        },
    ),
    SampleSpec(
        "crawl.bag",
        "crawl",
        LogFormat.ROS1,
        1,
        10.0,
        "bz2",
        "walking, a transition and crawling, the inertia changing (paper Fig. 4)",
        {"crawl": {"walking_s": 3.0, "transition_s": 3.0}},
    ),
    SampleSpec(
        "bound-change-ros2-sqlite3",
        "bound-change",
        LogFormat.ROS2_SQLITE3,
        1,
        12.0,
        "zstd",
        "the Fig. 7 bounds, tightened at 4 s and reset at 8 s",
        {
            "bound-change": {
                "schedule": [
                    {"t_s": 0.0, "b": FIG7_B0},
                    {"t_s": 4.0, "b": FIG7_TIGHT},
                    {"t_s": 8.0, "b": FIG7_B0},
                ]
            }
        },
    ),
    SampleSpec(
        "push-ros2-mcap",
        "push",
        LogFormat.ROS2_MCAP,
        1,
        12.0,
        "zstd",
        "a 170 N push and an obstacle, low gains then high gains (paper Fig. 2)",
        {
            "push": {
                "step_forces": [{"axis": "y", "start_s": 1.0, "duration_s": 1.0, "force": 170.0}],
                "obstacles": [
                    {
                        "axis": "z",
                        "start_s": 3.0,
                        "end_s": 5.5,
                        "stiffness": 20000.0,
                        "surface": 0.46,
                        "side": 1.0,
                        "ramp_s": 0.5,
                    }
                ],
            }
        },
    ),
)
"""Every shipped sample log."""

REGENERATE = "python -m impplan_cli.api.sample_logs sample_logs --force"
VERIFY = "python -m impplan_cli.api.sample_logs sample_logs --verify"


def write_samples(directory: str | Path, *, force: bool = False) -> list[SimulateResult]:
    """Write every sample log and the README into ``directory``."""
    directory = Path(directory)
    results = [
        simulate(
            spec.scenario,
            directory / spec.file,
            fmt=spec.fmt,
            seed=spec.seed,
            duration_s=spec.duration_s,
            overrides=spec.overrides,
            compression=spec.compression,
            force=force,
        )
        for spec in SAMPLES
    ]
    write_text(directory / "README.md", readme_text(results), force=force)
    return results


def _fmt(values: Sequence[float], digits: int = 6) -> str:
    return "[" + ", ".join(f"{v:.{digits}g}" for v in values) + "]"


def readme_text(results: Sequence[SimulateResult]) -> str:
    """The README of ``sample_logs/`` for the written ``results`` (in :data:`SAMPLES` order)."""
    lines = [
        "# Sample logs",
        "",
        "Simulated logs with known ground truth, written by `impplan simulate` (see",
        "[docs/simulate.md](../docs/simulate.md)). This file is generated; regenerate everything",
        "with",
        "",
        "```sh",
        REGENERATE,
        "```",
        "",
        f"and check the shipped files against the simulator with `{VERIFY}`",
        "(`tests/test_sample_logs.py` does the same in CI).",
        "",
        "All logs are at 400 Hz with sensor noise on. Each holds `/odom`, `/base_ref/pose`,",
        "`/base_ref/twist`, `/impedance/gains`, `/impedance/inertia` and `/impplan_truth`, and",
        "those of scenarios with events (all but walk-rough) `/experiment/event`; the MCAP files",
        "and ROS 2 bags also carry the truth as metadata",
        "`impplan_truth` (key `json`). ROS 2 bag directories are compressed with zstd (sqlite3:",
        "the whole file; mcap storage: per chunk), ROS 1 bags with bz2.",
        "",
        "| file | scenario | format | seed | duration | samples | what for |",
        "|---|---|---|---|---|---|---|",
    ]
    for spec, res in zip(SAMPLES, results, strict=True):
        name = spec.file + ("/" if spec.fmt not in {LogFormat.MCAP, LogFormat.ROS1} else "")
        lines.append(
            f"| `{name}` | {spec.scenario} | {spec.fmt.value} ({spec.compression}) | {spec.seed} "
            f"| {res.duration_s:g} s | {res.samples} | {spec.about} |"
        )
    lines += [
        "",
        "## Ground truth",
        "",
        "`x0_max` and `xdot0_max` are the largest absolute noise-free errors over the log (axes",
        "x y z roll pitch yaw; m, rad, m/s, rad/s); `impplan errors` finds them again from the",
        "measured state up to the sensor noise. `m` is the task-space inertia diagonal (kg,",
        "kg m^2), `d_intrinsic` the robot's intrinsic damping (N s/m, N m s/rad).",
        "",
    ]
    for spec, res in zip(SAMPLES, results, strict=True):
        truth = res.truth
        lines += [
            f"### `{spec.file}`",
            "",
            f"- `x0_max` = {_fmt(truth['x0_max'])}",
            f"- `xdot0_max` = {_fmt(truth['xdot0_max'])}",
            f"- `m` = {_fmt(truth['m'], 12)}, `d_intrinsic` = {_fmt(truth['d_intrinsic'], 12)}",
        ]
        lines += _extra_truth(truth)
        if spec.overrides:
            lines.append(f"- parameters changed from the defaults: `{json.dumps(spec.overrides)}`")
        lines.append("")
    return "\n".join(lines)


def _extra_truth(truth: dict[str, Any]) -> list[str]:
    out = []
    if "trials" in truth:
        trials = truth["trials"]
        out.append(
            f"- {len(trials)} trials (damping gain 0), each released at rest: "
            + ", ".join(f"{t['axis']} k={t['k']:g} x0={t['x0']:g}" for t in trials)
        )
    if "m_phases" in truth:
        out.append(f"- `m` while crawling = {_fmt(truth['m_phases']['crawling'], 12)}")
    if "bounds" in truth:
        out.append(
            "- bounds `b`: " + "; ".join(f"{b['t_s']:g} s: {_fmt(b['b'])}" for b in truth["bounds"])
        )
    for contact in truth.get("contacts", []):
        out.append(
            f"- {contact['label']} ({contact['axis']}): largest contact force "
            f"{contact['force_max']:.4g}, mean {contact['force_mean']:.4g}"
        )
    return out


# -- verification ------------------------------------------------------------------------------


def _close(a: Any, b: Any, rtol: float, atol: float) -> bool:
    """Whether two decoded values agree: numbers to a tolerance, JSON texts by value."""
    if isinstance(a, bool) or isinstance(b, bool):
        return bool(a == b)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return bool(abs(a - b) <= atol + rtol * abs(b))
    if isinstance(a, str) and isinstance(b, str):
        if a == b:
            return True
        try:
            return _close(json.loads(a), json.loads(b), rtol, atol)
        except ValueError:
            return False
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], rtol, atol) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_close(x, y, rtol, atol) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _custom_data(path: Path) -> dict[str, str]:
    import yaml

    meta = path / "metadata.yaml"
    if not meta.is_file():
        return {}
    doc = yaml.safe_load(meta.read_text())
    return dict(doc.get("rosbag2_bagfile_information", {}).get("custom_data") or {})


SIGNALS: dict[str, tuple[str, str | None]] = {
    "measured.pose": ("/odom", None),
    "measured.twist": ("/odom", "body"),
    "reference.pose": ("/base_ref/pose", None),
    "reference.twist": ("/base_ref/twist", "world"),
    "gains": ("/impedance/gains", None),
    "inertia": ("/impedance/inertia", None),
    "events": ("/experiment/event", None),
    "truth": ("/impplan_truth", None),
}
"""Signal key -> (topic, twist frame) of everything a simulated log holds."""


def _arrays(series: Any) -> dict[str, Any]:
    import numpy as np

    return {k: v for k, v in vars(series).items() if isinstance(v, (np.ndarray, tuple, str))}


def _firsts(log: Any) -> list[Any]:
    """The first message of every topic, by topic name."""
    first: dict[str, Any] = {}
    for msg in log.messages():
        first.setdefault(msg.topic, msg)
        if len(first) == len(log.topics):
            break
    return [first[t] for t in sorted(first)]


def compare_logs(
    path: str | Path, expected: str | Path, *, rtol: float = 1e-9, atol: float = 1e-12
) -> list[str]:
    """The differences between the data of two simulated logs (empty when they agree).

    Compared: the topics with their types and counts, every sample of every signal (stamps
    exactly, values to ``rtol``/``atol``, texts as JSON), the first message of each topic in
    full (frames, covariances, layouts), and the truth metadata.
    """
    import numpy as np

    from impplan_cli.logs.reader import open_log
    from impplan_cli.logs.writers import to_plain
    from impplan_cli.signals.extract import extract
    from impplan_cli.signals.profile import SignalSpec

    problems: list[str] = []
    with open_log(path) as got, open_log(expected) as want:
        if got.format is not want.format:
            problems.append(f"format {got.format.value} != {want.format.value}")
        g_topics = {n: (i.msgtype, i.count) for n, i in got.topics.items()}
        w_topics = {n: (i.msgtype, i.count) for n, i in want.topics.items()}
        if g_topics != w_topics:
            return [*problems, f"topics {g_topics} != {w_topics}"]
        if not _close(got.metadata, want.metadata, rtol, atol):
            problems.append("metadata differ")
        specs = {
            key: SignalSpec(topic, frame=frame)
            for key, (topic, frame) in SIGNALS.items()
            if topic in w_topics
        }
        series = [extract(log, specs) for log in (got, want)]
        for key in specs:
            a, b = (_arrays(s[key]) for s in series)
            for name in b:
                x, y = a[name], b[name]
                if name == "t_ns":
                    same = np.array_equal(x, y)
                elif isinstance(y, np.ndarray):
                    same = x.shape == y.shape and bool(np.allclose(x, y, rtol=rtol, atol=atol))
                else:
                    same = _close(x, y, rtol, atol)
                if not same:
                    problems.append(f"{SIGNALS[key][0]}: {key} {name} differ")
        for ma, mb in zip(_firsts(got), _firsts(want), strict=True):
            if ma.data != mb.data and not _close(
                to_plain(got.decode(ma.topic, ma.data)),
                to_plain(want.decode(mb.topic, mb.data)),
                rtol,
                atol,
            ):
                problems.append(f"{mb.topic}: messages differ")
    if not _close(_custom_data(Path(path)), _custom_data(Path(expected)), rtol, atol):
        problems.append("ROS 2 custom data differ")
    return problems


def verify_samples(directory: str | Path, *, scratch: str | Path | None = None) -> list[str]:
    """Regenerate every sample in a scratch directory and compare it with ``directory``.

    Args:
        directory: The shipped samples.
        scratch: An empty directory to regenerate them in (a temporary one when None).

    Returns:
        One line per difference (empty when the shipped samples are up to date).
    """
    directory = Path(directory)
    if scratch is not None:
        return _verify(directory, Path(scratch))
    with tempfile.TemporaryDirectory(prefix="impplan-samples-") as tmp:
        return _verify(directory, Path(tmp))


def _verify(directory: Path, scratch: Path) -> list[str]:
    problems: list[str] = []
    results = write_samples(scratch)
    for spec in SAMPLES:
        shipped = directory / spec.file
        if not shipped.exists():
            problems.append(f"{spec.file}: missing")
            continue
        problems += [f"{spec.file}: {p}" for p in compare_logs(shipped, scratch / spec.file)]
    readme = directory / "README.md"
    if not readme.is_file() or readme.read_text(encoding="utf-8") != readme_text(results):
        problems.append("README.md: not what the samples give; regenerate it")
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m impplan_cli.api.sample_logs DIR [--verify] [--force]``."""
    parser = argparse.ArgumentParser(
        prog="python -m impplan_cli.api.sample_logs",
        description=__doc__.split("\n")[0] if __doc__ else None,
    )
    parser.add_argument("directory", nargs="?", default="sample_logs")
    parser.add_argument("--verify", action="store_true", help="compare instead of writing")
    parser.add_argument("--force", action="store_true", help="overwrite existing samples")
    args = parser.parse_args(argv)
    from impplan_cli.errors import ImpplanError

    try:
        if args.verify:
            problems = verify_samples(args.directory)
            for line in problems:
                print(line, file=sys.stderr)
            print("sample logs up to date" if not problems else f"{len(problems)} differences")
            return 1 if problems else 0
        for res in write_samples(args.directory, force=args.force):
            print(f"{res.path}: {res.scenario}, {res.format.value}, {res.samples} samples")
    except ImpplanError as err:
        print(f"Error: {err.message}", file=sys.stderr)
        return err.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
