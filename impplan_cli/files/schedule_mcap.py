"""Read back the series of a schedule that :func:`impplan_cli.files.schedule_write.write_schedule`
wrote as MCAP: the gains, bounds and inertia topics and the ``/impplan/schedule`` state, held
between their messages. :func:`impplan_cli.files.schedule_read.read_schedule` checks them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.errors import ConfigError, InputError, LogError
from impplan_cli.files.schedule_format import (
    BOUNDS_TOPIC,
    GAINS_TOPIC,
    INERTIA_TOPIC,
    MATRIX_GAINS_TOPIC,
    MATRIX_INERTIA_TOPIC,
    MATRIX_LAYOUT,
    OPTIONAL,
    STATE_TOPIC,
)

FloatArray = NDArray[np.float64]

HINT = "write it with `impplan plan -o NAME.mcap`"


def _values(messages: list[Any], size: int, topic: str, path: Path) -> tuple[Any, FloatArray]:
    """Stamps (ns) and the ``size`` doubles of each ``std_msgs/Float64MultiArray`` message.

    The doubles are a CDR message's last ``8 size`` bytes, after their count (a uint32, maybe
    followed by 4 bytes of alignment): checked per message.
    """
    stamps = np.array([m.t_ns for m in messages], np.int64)
    out = np.empty((len(messages), size))
    n = 8 * size
    for i, message in enumerate(messages):
        data = bytes(message.data)
        counts = {
            int.from_bytes(data[k - 4 : k], "little") for k in (len(data) - n, len(data) - n - 4)
        }
        if data[:2] != b"\x00\x01" or len(data) < n + 8 or size not in counts:
            raise ConfigError(
                f"{topic} must hold {size} values per message (little-endian CDR)",
                value=f"message {i + 1}",
                path=path,
                hint=HINT,
            )
        out[i] = np.frombuffer(data, "<f8", count=size, offset=len(data) - n)
    return stamps, out


def read_mcap_series(path: str | Path) -> dict[str, Any]:
    """The fields of a schedule MCAP: ``t``, ``ts``, ``zeta``, ``constraint``, ``d_intrinsic``,
    ``inputs`` and the (N, 6) series ``m``, ``b``, ``d``, ``k`` and those of the state topic.

    Raises:
        InputError: No such file.
        ConfigError: Not a schedule written by impplan (topics, metadata, values missing).
    """
    from impplan_cli.logs.reader import open_log

    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", path=path, hint="check the path")
    try:
        with open_log(path) as log:
            meta = log.metadata.get("impplan_schedule")
            missing = [t for t in (GAINS_TOPIC, BOUNDS_TOPIC, INERTIA_TOPIC) if t not in log.topics]
            if meta is None or missing:
                raise ConfigError(
                    "not a schedule MCAP (no impplan_schedule metadata or "
                    + (", ".join(missing) or "metadata")
                    + ")",
                    path=path,
                    hint=HINT,
                )
            by_topic: dict[str, list[Any]] = {t: [] for t in log.topics}
            wanted = [GAINS_TOPIC, BOUNDS_TOPIC, INERTIA_TOPIC, STATE_TOPIC]
            wanted += [t for t in (MATRIX_GAINS_TOPIC, MATRIX_INERTIA_TOPIC) if t in log.topics]
            for message in log.messages(wanted):
                by_topic[message.topic].append(message)
    except LogError as err:
        raise ConfigError(f"not a readable MCAP ({err})", path=path, hint=HINT) from None
    layout = meta.get("state_layout", "t").split()
    unknown = [name for name in layout[1:] if name not in OPTIONAL]
    if layout[:1] != ["t"] or unknown:
        raise ConfigError("unknown state layout", value=" ".join(layout), path=path, hint=HINT)
    stamps, gains = _values(by_topic[GAINS_TOPIC], 12, GAINS_TOPIC, path)
    if not len(stamps):
        raise ConfigError(f"the schedule has no {GAINS_TOPIC} messages", path=path, hint=HINT)
    out: dict[str, Any] = {"k": gains[:, :6], "d": gains[:, 6:]}
    for name, topic in (("b", BOUNDS_TOPIC), ("m", INERTIA_TOPIC)):
        t_held, held = _values(by_topic[topic], 6, topic, path)
        if not len(t_held) or t_held[0] > stamps[0]:
            raise ConfigError(f"{topic} starts after the gains", path=path, hint=HINT)
        out[name] = held[np.searchsorted(t_held, stamps, side="right") - 1]
    t0_ns = int(meta.get("t0_ns", "0") or 0)
    t = (stamps - t0_ns) / 1e9
    if by_topic.get(STATE_TOPIC):
        t_state, state = _values(
            by_topic[STATE_TOPIC], 1 + 6 * (len(layout) - 1), STATE_TOPIC, path
        )
        if not np.array_equal(t_state, stamps):
            raise ConfigError(f"{STATE_TOPIC} and the gains have other stamps", path=path)
        t = state[:, 0]
        for i, name in enumerate(layout[1:]):
            block = state[:, 1 + 6 * i : 7 + 6 * i]
            if name == "feasible":
                out[name] = block != 0
            elif name == "limit":
                out[name] = block.astype(np.int64)
            else:
                out[name] = block
    out["t"] = np.asarray(t, np.float64)
    if "matrix_layout" in meta:
        out["matrices"] = _matrices(meta["matrix_layout"], by_topic, stamps, path)
    try:
        out["ts"] = float(meta["ts"])
        out["zeta"] = float(meta.get("zeta", "1.0"))
        out["d_intrinsic"] = json.loads(meta.get("d_intrinsic", "null"))
        out["inputs"] = json.loads(meta.get("inputs", "{}"))
    except (KeyError, ValueError):
        raise ConfigError("the schedule's metadata is not readable", path=path, hint=HINT) from None
    constraint = meta.get("constraint")
    out["constraint"] = None if constraint in (None, "None") else constraint
    return out


def _matrices(
    layout: str, by_topic: dict[str, list[Any]], stamps: Any, path: Path
) -> dict[str, FloatArray]:
    """A coupled schedule's ``K``, ``D`` (per gains sample) and ``Lambda`` (held), (N, 6, 6)."""
    if layout != MATRIX_LAYOUT:
        raise ConfigError("unknown matrix layout", value=layout, path=path, hint=HINT)
    t_gains, gains = _values(by_topic.get(MATRIX_GAINS_TOPIC, []), 72, MATRIX_GAINS_TOPIC, path)
    if not np.array_equal(t_gains, stamps):
        raise ConfigError(f"{MATRIX_GAINS_TOPIC} and the gains have other stamps", path=path)
    t_lam, lam = _values(by_topic.get(MATRIX_INERTIA_TOPIC, []), 36, MATRIX_INERTIA_TOPIC, path)
    if not len(t_lam) or t_lam[0] > stamps[0]:
        raise ConfigError(f"{MATRIX_INERTIA_TOPIC} starts after the gains", path=path, hint=HINT)
    held = lam[np.searchsorted(t_lam, stamps, side="right") - 1]
    n = len(stamps)
    return {
        "K": gains[:, :36].reshape(n, 6, 6),
        "D": gains[:, 36:].reshape(n, 6, 6),
        "Lambda": held.reshape(n, 6, 6),
    }
