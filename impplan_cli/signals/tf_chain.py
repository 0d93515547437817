"""A pose from tf transforms that are not one stored pair: inverted, or chained.

A profile (or ``--signal KEY=/tf@PARENT,CHILD``) names the transform from PARENT to CHILD.
Where a tf topic holds that pair, :class:`impplan_cli.signals.extract` reads it directly. Where
it holds the pair the other way round, or a path of pairs between the two frames, this
module composes it: the path is found on the pairs of the topic's first messages and of its
static sibling (``/tf_static`` for ``/tf``). As tf2 looks a chain up, the samples are those
of the path's most frequent moving link, inside the span where every other moving link has
samples on both sides; the other links are interpolated there (positions linearly,
orientations by slerp).

Every frame name is compared without a leading slash.
"""

from __future__ import annotations

import array
import collections
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.simulation.walking import quat_multiply
from impplan_cli.errors import SignalError
from impplan_cli.logs.reader import Log
from impplan_cli.signals.clock import ClockCounter
from impplan_cli.signals.profile import TF_TYPES, SignalSpec, TimeSource
from impplan_cli.signals.screen import Window, screen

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
    from impplan_cli.signals.messages import TF_MESSAGES, first_tf_pairs

    parent, child = (spec.parent or "").lstrip("/"), (spec.child or "").lstrip("/")
    if (parent, child) in set(first_tf_pairs(log, spec.topic)):  # the usual case, at once
        return None
    moving = set(first_tf_pairs(log, spec.topic, limit=max(PLAN_MESSAGES, TF_MESSAGES)))
    if (parent, child) in moving:
        return None
    static = _static_pairs(log, spec.topic)
    path = _path(parent, child, moving | set(static))
    if path is None:
        return None
    chain = Chain(tuple(path), {pair: static[pair] for pair in static if pair not in moving})
    if all((link.parent, link.child) in chain.static for link in chain.links):
        raise SignalError(
            f"the path {chain.describe()} for the {spec.topic}@{parent},{child} signal holds "
            "static transforms only: it does not move",
            path=log.path,
            hint="name a transform that moves (impplan inspect lists the tf pairs)",
        )
    return chain


def _static_pairs(log: Log, topic: str) -> dict[tuple[str, str], tuple[float, ...]]:
    """The latest value of each pair on the tf topic's static sibling (``/robot1/tf`` ->
    ``/robot1/tf_static``; another robot's static transforms are not this one's)."""
    from impplan_cli.signals.messages import member, pose_values, tf_pairs

    sibling = topic.rstrip("/") + "_static"
    topics = [
        name
        for name, info in log.topics.items()
        if info.msgtype in TF_TYPES and name.rstrip("/") == sibling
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
    """Collects the path's moving links while the tf topic is read; composes them at the end.

    Each moving link is kept as compact arrays (its stamps and seven values per sample), so
    an hour's /tf at 400 Hz takes about 90 MB per link.
    """

    def __init__(self, key: str, spec: SignalSpec, time: TimeSource, chain: Chain) -> None:
        self.key, self.spec, self.time, self.chain = key, spec, time, chain
        pairs = [(link.parent, link.child) for link in chain.links]
        self.moving = [pair for pair in pairs if pair not in chain.static]
        self.t = {pair: array.array("q") for pair in self.moving}
        self.values = {pair: array.array("d") for pair in self.moving}
        self.clocks = {pair: ClockCounter() for pair in self.moving}
        self.parent_of = {c: p for p, c in pairs}  # a tf tree gives each frame one parent
        self.reparented: tuple[str, str, str, int] | None = None

    def add(self, msg: Any, log_t_ns: int, log: Log) -> None:
        """Take one tf message: append the samples of the path's moving links it holds."""
        from impplan_cli.signals.messages import header_stamp_ns, member, pose_values, tf_pairs

        for tf, pair in zip(member(msg, "transforms"), tf_pairs(msg), strict=True):
            if pair not in self.t:
                old = self.parent_of.get(pair[1])
                if old is not None and old != pair[0] and self.reparented is None:
                    self.reparented = (pair[1], old, pair[0], log_t_ns)
                continue
            try:
                values = pose_values(tf)
                stamp = header_stamp_ns(tf) if self.time == "header" else None
            except (AttributeError, KeyError, TypeError, ValueError):
                raise SignalError(
                    f"a transform {pair[0]} -> {pair[1]} on {self.spec.topic} has no usable "
                    f"translation and rotation (for the {self.key} signal)",
                    value=f"t = {(log_t_ns - log.start_ns) / 1e9:.6f} s",
                    path=log.path,
                    hint="repair those messages, or name another transform",
                ) from None
            self.clocks[pair].add_one(log_t_ns, stamp)
            self.t[pair].append(stamp or log_t_ns)
            self.values[pair].extend(values)

    def finish(self, log: Log, window: Window | None = None) -> Any:
        """The composed poses on the most frequent moving link's samples, as
        :class:`~impplan_cli.signals.extract.StampedPoses`."""
        from impplan_cli.signals.series import StampedPoses, backwards_error, bad_sample_error

        where = f"{self.spec.topic} ({self.chain.describe()})"
        if self.reparented is not None:
            frame, old, new, at_ns = self.reparented
            raise SignalError(
                f"frame {frame} changes its parent from {old} to {new} on {self.spec.topic}, so "
                f"the path {self.chain.describe()} does not hold over the whole log",
                value=f"at t = {(at_ns - log.start_ns) / 1e9:.6f} s",
                path=log.path,
                hint="name a transform that does not pass through it",
            )
        driver = max(self.moving, key=lambda pair: len(self.t[pair]))
        series = {}
        for pair in self.moving:
            t = np.frombuffer(self.t[pair], dtype=np.int64)
            if len(t) == 0:
                raise SignalError(
                    f"no samples of {pair[0]} -> {pair[1]} for the {self.key} signal on {where}",
                    path=log.path,
                    hint="check the frames with `impplan inspect`",
                )
            if np.any(np.diff(t) < 0):
                raise backwards_error(f"{where}, in {pair[0]} -> {pair[1]}", t, log)
            values = np.frombuffer(self.values[pair], dtype=np.float64).reshape(-1, 7)
            screened = screen("pose", t, values, None)
            if screened.bad_row is not None:
                raise bad_sample_error(self.key, self.spec.topic, screened, t, log)
            series[pair] = (t, screened.values)
        t_d = series[driver][0]
        lo = max(int(series[p][0][0]) for p in self.moving)
        hi = min(int(series[p][0][-1]) for p in self.moving)
        keep = (t_d >= lo) & (t_d <= hi)
        if not keep.any():
            raise SignalError(
                f"the links of {where} never have samples at the same time, for the {self.key} "
                "signal",
                path=log.path,
                hint="check the frames with `impplan inspect`",
            )
        t_ns = t_d[keep]
        rows = [
            _at(series[pair], t_ns)
            if pair in series
            else np.tile(np.asarray(self.chain.static[pair], np.float64), (len(t_ns), 1))
            for pair in ((link.parent, link.child) for link in self.chain.links)
        ]
        composed = compose(np.hstack(rows), self.chain.links)
        screened = screen("pose", t_ns, composed, window)
        if screened.bad_row is not None:
            raise bad_sample_error(self.key, self.spec.topic, screened, t_ns, log)
        clock = self.clocks[driver].clock()
        out = screened.values
        via = self.chain.describe()
        return StampedPoses(t_ns, out[:, :3], out[:, 3:], screened.skipped, clock, via)


def _at(link: tuple[NDArray[np.int64], FloatArray], t_ns: NDArray[np.int64]) -> FloatArray:
    """A link's (N, 7) values at times ``t_ns`` inside its span: positions interpolated
    linearly, orientations by slerp (of a stamp given twice, the last sample)."""
    from impplan_cli.core.geometry.rotations import slerp

    t, values = link
    last = np.r_[t[1:] != t[:-1], True]
    t, values = t[last], values[last]
    ts, td = (t - t[0]).astype(np.float64), (t_ns - t[0]).astype(np.float64)
    p = np.column_stack([np.interp(td, ts, values[:, j]) for j in range(3)])
    q = slerp(ts, values[:, 3:], td)
    return np.column_stack([p, q])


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
