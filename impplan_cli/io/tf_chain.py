"""A pose from tf transforms that are not one stored pair: inverted, or chained.

A profile (or ``--signal KEY=/tf@PARENT,CHILD``) names the transform from PARENT to CHILD.
Where a tf topic holds that pair, :class:`impplan_cli.io.signals` reads it directly. Where
it holds the pair the other way round, or a path of pairs between the two frames (with
static links from the log's ``tf_static`` topics), this module composes it: the path is
found on the pairs of the topic's first messages and the static topics, and a sample is
taken whenever one of the path's links on the tf topic changes, with the others held at
their latest values (tf2 interpolates them instead; at the rate of a state estimator's
transforms the two differ by less than one link's step).

Every frame name is compared without a leading slash.
"""

from __future__ import annotations

import collections
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.walking import quat_multiply
from impplan_cli.errors import SignalError
from impplan_cli.io.clock import CLOCK_SAMPLES, Clock
from impplan_cli.io.profile import TF_TYPES, SignalSpec, TimeSource
from impplan_cli.io.reader import Log
from impplan_cli.io.screen import Window, screen

FloatArray = NDArray[np.float64]

PLAN_MESSAGES = 2000
"""How many of a tf topic's first messages the path between two frames is looked for in."""


@dataclass(frozen=True)
class Link:
    """One step of a path: the stored pair ``parent -> child``, used as it is or inverted."""

    parent: str
    child: str
    inverted: bool

    def text(self) -> str:
        """The step as it is walked (``a -> b``)."""
        return (
            f"{self.child} -> {self.parent}" if self.inverted else f"{self.parent} -> {self.child}"
        )


@dataclass(frozen=True)
class Chain:
    """The path from a signal's parent frame to its child frame.

    Attributes:
        links: The steps, from the parent frame on.
        static: The values (x, y, z, qx, qy, qz, qw) of the pairs that come from tf_static
            topics, by pair.
    """

    links: tuple[Link, ...]
    static: Mapping[tuple[str, str], tuple[float, ...]]

    def describe(self) -> str:
        """The path, for the output's ``signals`` (``map -> odom -> base_link``)."""
        frames = [self.links[0].text().split(" -> ")[0]]
        frames += [link.text().split(" -> ")[1] for link in self.links]
        return " -> ".join(frames)


def plan_chain(log: Log, spec: SignalSpec) -> Chain | None:
    """The path from ``spec.parent`` to ``spec.child`` when the tf topic does not hold that
    pair itself (None where it does, or where no path joins them: reading then says which
    pairs there are)."""
    from impplan_cli.io.signals import first_tf_pairs

    parent, child = (spec.parent or "").lstrip("/"), (spec.child or "").lstrip("/")
    moving = set(first_tf_pairs(log, spec.topic, limit=PLAN_MESSAGES))
    if (parent, child) in moving:
        return None
    static = _static_pairs(log, exclude=spec.topic)
    path = _path(parent, child, moving | set(static))
    if path is None:
        return None
    return Chain(tuple(path), {pair: static[pair] for pair in static if pair not in moving})


def _static_pairs(log: Log, *, exclude: str) -> dict[tuple[str, str], tuple[float, ...]]:
    """The latest value of each pair on the log's tf_static topics."""
    from impplan_cli.io.signals import member, pose_values, tf_pairs

    topics = [
        name
        for name, info in log.topics.items()
        if info.msgtype in TF_TYPES and name != exclude and name.rstrip("/").endswith("tf_static")
    ]
    out: dict[tuple[str, str], tuple[float, ...]] = {}
    if not topics:
        return out
    try:
        for msg in log.messages(topics):
            decoded = log.decode(msg.topic, msg.data)
            for tf, pair in zip(member(decoded, "transforms"), tf_pairs(decoded), strict=True):
                out[pair] = pose_values(tf)
    except Exception:  # unreadable static transforms: the path is looked for without them
        return {}
    return out


def _path(start: str, goal: str, pairs: Iterable[tuple[str, str]]) -> list[Link] | None:
    """The shortest path of links from frame ``start`` to frame ``goal`` (breadth first)."""
    steps: dict[str, list[tuple[str, Link]]] = collections.defaultdict(list)
    for p, c in sorted(pairs):
        steps[p].append((c, Link(p, c, inverted=False)))
        steps[c].append((p, Link(p, c, inverted=True)))
    came: dict[str, tuple[str, Link] | None] = {start: None}
    queue = collections.deque([start])
    while queue:
        frame = queue.popleft()
        if frame == goal:
            path: list[Link] = []
            while (back := came[frame]) is not None:
                frame, link = back
                path.append(link)
            return path[::-1] or None
        for nxt, link in steps[frame]:
            if nxt not in came:
                came[nxt] = (frame, link)
                queue.append(nxt)
    return None


class ChainCollector:
    """Collects a chained (or inverted) transform's samples while the tf topic is read."""

    def __init__(self, key: str, spec: SignalSpec, time: TimeSource, chain: Chain) -> None:
        self.key, self.spec, self.time, self.chain = key, spec, time, chain
        self.latest: dict[tuple[str, str], tuple[int, tuple[float, ...]]] = {
            pair: (0, values) for pair, values in chain.static.items()
        }
        self.wanted = {(link.parent, link.child) for link in chain.links}
        self.t_ns: list[int] = []
        self.rows: list[list[float]] = []
        self.on_receive = 0
        self.offsets: list[int] = []

    def add(self, msg: Any, log_t_ns: int, log: Log) -> None:
        """Take one tf message: update the path's links it holds; a sample when one changed."""
        from impplan_cli.io.signals import header_stamp_ns, member, pose_values, tf_pairs

        changed = False
        for tf, pair in zip(member(msg, "transforms"), tf_pairs(msg), strict=True):
            if pair in self.wanted:
                stamp = header_stamp_ns(tf) if self.time == "header" else None
                self.latest[pair] = (stamp or 0, pose_values(tf))
                changed = True
        if not changed or not self.wanted <= self.latest.keys():
            return
        # The composed transform holds as of its newest link: a sample when that advances
        # (links stamped apart would otherwise take turns, and their stamps go back and forth).
        stamp = max(t for t, _ in self.latest.values())
        if stamp and self.t_ns and stamp <= self.t_ns[-1]:
            self.rows[-1] = self._row()  # the same instant, with the newer link values
            return
        if stamp:
            if len(self.offsets) < CLOCK_SAMPLES:
                self.offsets.append(stamp - log_t_ns)
        else:
            self.on_receive += 1
        self.t_ns.append(stamp or log_t_ns)
        self.rows.append(self._row())

    def _row(self) -> list[float]:
        """The latest values of the path's links, in order."""
        return [v for link in self.chain.links for v in self.latest[(link.parent, link.child)][1]]

    def finish(self, log: Log, window: Window | None = None) -> Any:
        """The composed poses, as :class:`~impplan_cli.io.signals.StampedPoses`."""
        from impplan_cli.io.signals import StampedPoses, bad_sample_error

        if not self.t_ns:
            raise SignalError(
                f"no samples of {self.chain.describe()} for the {self.key} signal on "
                f"{self.spec.topic}",
                path=log.path,
                hint="its links never appeared together (check the frames with `impplan inspect`)",
            )
        t_ns = np.asarray(self.t_ns, dtype=np.int64)  # never decreasing (see add)
        values = compose(np.asarray(self.rows, dtype=np.float64), self.chain.links)
        screened = screen("pose", t_ns, values, window)
        if screened.bad_row is not None:
            raise bad_sample_error(self.key, self.spec.topic, screened, t_ns, log)
        offset = int(np.median(self.offsets)) if self.offsets else None
        clock = Clock(len(t_ns), self.on_receive, offset)
        out = screened.values
        via = self.chain.describe()
        return StampedPoses(t_ns, out[:, :3], out[:, 3:], screened.skipped, clock, via)


def compose(rows: FloatArray, links: tuple[Link, ...]) -> FloatArray:
    """(N, 7) poses (x, y, z, qx, qy, qz, qw) of the path's end in its start's frame, from
    (N, 7 * len(links)) link values: each link's pose of its child in its parent, inverted
    where the link is walked backwards, composed in order."""
    n = len(rows)
    p = np.zeros((n, 3))
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    for i, link in enumerate(links):
        pi, qi = rows[:, 7 * i : 7 * i + 3], _unit(rows[:, 7 * i + 3 : 7 * i + 7])
        if link.inverted:
            qi = qi * np.array([-1.0, -1.0, -1.0, 1.0])  # the conjugate
            pi = -_rotate(qi, pi)
        p = p + _rotate(q, pi)
        q = quat_multiply(q, qi)
    return np.column_stack([p, q])


def _unit(q: FloatArray) -> FloatArray:
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    out: FloatArray = np.divide(q, norm, out=np.full_like(q, np.nan), where=norm > 0)
    return out


def _rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    """(N, 3) vectors ``v`` rotated by unit quaternions ``q`` (NaN where ``q`` is; the
    composed pose's check then names the sample)."""
    u, w = q[:, :3], q[:, 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
