"""Batches of raw messages handed from the container readers to the layout decoder.

A container reader (MCAP chunks, ROS 1 chunks, sqlite rows) yields
:class:`Batch` objects: one byte buffer and, per topic, where each message's
payload lies in it, with its log time and the keys that fix the order the
library path would yield it in. Batches are bounded in size, so reading streams.
"""

from __future__ import annotations

import collections
import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

U8Array = NDArray[np.uint8]
IntArray = NDArray[np.int64]

T = TypeVar("T")
R = TypeVar("R")

BATCH_BYTES = 16 << 20
"""Aim for this many buffer bytes per batch."""


class GiveUp(Exception):
    """The container is not what the fast path reads exactly: use the library path."""


@dataclass
class TopicPart:
    """Messages of one topic in a batch, in the container's order.

    Attributes:
        log_ns: (n,) log times, integer ns.
        start: (n,) payload starts in the batch buffer.
        length: (n,) payload lengths.
        minor: (n,) tie-break rank after the log time (ROS 1: the connection's
            position), or None for all zero.
    """

    log_ns: IntArray
    start: IntArray
    length: IntArray
    minor: IntArray | None = None

    def shifted(self, offset: int) -> TopicPart:
        """The same messages with starts moved by ``offset``."""
        return TopicPart(self.log_ns, self.start + offset, self.length, self.minor)


@dataclass
class Batch:
    """A buffer and the messages in it, per topic.

    Attributes:
        buf: The bytes.
        topics: Per topic, the messages.
        major: Primary order key (the storage file of a split ROS 2 bag): the library
            yields all of one file before the next.
    """

    buf: U8Array
    topics: dict[str, TopicPart] = field(default_factory=dict)
    major: int = 0


class BatchBuilder:
    """Collect pieces (decompressed chunks, row blobs) into batches of about ``target`` bytes."""

    def __init__(self, *, target: int = BATCH_BYTES, major: int = 0) -> None:
        self.target = target
        self.major = major
        self._pieces: list[U8Array] = []
        self._parts: dict[str, list[TopicPart]] = {}
        self._size = 0

    def add(self, piece: U8Array, parts: dict[str, TopicPart]) -> Iterator[Batch]:
        """Add one piece with its messages (starts relative to the piece); yields full batches."""
        for topic, part in parts.items():
            self._parts.setdefault(topic, []).append(part.shifted(self._size))
        self._pieces.append(piece)
        self._size += len(piece)
        if self._size >= self.target:
            yield self._take()

    def flush(self) -> Iterator[Batch]:
        """Yield what is left."""
        if self._pieces:
            yield self._take()

    def _take(self) -> Batch:
        buf = self._pieces[0] if len(self._pieces) == 1 else np.concatenate(self._pieces)
        topics = {t: concat_parts(parts) for t, parts in self._parts.items()}
        self._pieces, self._parts, self._size = [], {}, 0
        return Batch(buf, topics, self.major)


def prefetch(items: Iterable[T], load: Callable[[T], R], *, ahead: int = 2) -> Iterator[R]:
    """``load(item)`` for each item in order, run up to ``ahead`` items early in a thread.

    Reading and decompressing (which release the GIL) then overlap the numpy work
    on the previous items. An exception in ``load`` is raised where its result is due.
    """
    from concurrent.futures import Future, ThreadPoolExecutor

    source = iter(items)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="impplan-read") as pool:
        pending: collections.deque[Future[R]] = collections.deque(
            pool.submit(load, item) for item in itertools.islice(source, ahead)
        )
        while pending:
            done = pending.popleft()
            for item in itertools.islice(source, 1):
                pending.append(pool.submit(load, item))
            yield done.result()


def run_ahead(source: Iterator[T], *, depth: int = 1) -> Iterator[T]:
    """The items of ``source``, each produced in a thread while the one before is used.

    Reading, decompressing and locating a batch (file reads and numpy copies, which
    release the GIL) then overlap decoding the previous one, on a second core. At most
    ``depth`` items wait. An exception in ``source`` is raised where its item is due; when
    the consumer stops early, the thread stops after the item it is on and closes
    ``source`` (in the thread that ran it).
    """
    import queue
    import threading

    box: queue.Queue[tuple[bool, Any]] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def offer(entry: tuple[bool, Any]) -> bool:
        while not stop.is_set():
            try:
                box.put(entry, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in source:
                if not offer((True, item)):
                    return
            offer((False, None))
        except BaseException as err:
            offer((False, err))
        finally:
            close = getattr(source, "close", None)
            if close is not None:
                close()

    worker = threading.Thread(target=produce, name="impplan-read", daemon=True)
    worker.start()
    try:
        while True:
            more, item = box.get()
            if not more:
                if item is not None:
                    raise item
                return
            yield item
    finally:
        stop.set()
        worker.join()


def concat_parts(parts: list[TopicPart]) -> TopicPart:
    """One part from several of the same topic, in order."""
    if len(parts) == 1:
        return parts[0]
    minor = None
    if any(p.minor is not None for p in parts):
        minor = np.concatenate(
            [p.minor if p.minor is not None else np.zeros(len(p.log_ns), np.int64) for p in parts]
        )
    return TopicPart(
        np.concatenate([p.log_ns for p in parts]),
        np.concatenate([p.start for p in parts]),
        np.concatenate([p.length for p in parts]),
        minor,
    )


def gather_bytes(buf: U8Array, pos: IntArray, size: int) -> U8Array:
    """(n, size) bytes at each position (the caller checked the bounds)."""
    out: U8Array = gather_fields(buf, pos, [(0, "u1", size)])[0]
    return out


Runs = list[tuple[int, int, int]] | None
Field = tuple[int, str, int]
"""``(offset, dtype, count)``: ``count`` values of ``dtype`` at ``offset`` from each position."""


SPAN_BYTES = 96
"""Fields whose bytes lie within this span of one another are gathered in one copy."""


def gather_fields(
    buf: U8Array,
    pos: IntArray,
    fields: Sequence[Field],
    runs: Runs | str = "find",
    *,
    out: Sequence[Any] = (),
) -> list[Any]:
    """For each field, an (n, count) array of its values at ``pos + offset``.

    The caller checked that every field lies within ``buf``. Messages of one
    topic usually sit at a constant stride inside a chunk (the topics repeat in
    the same pattern), so the positions are split into runs of constant stride;
    each run is then copied from one strided view of ``buf`` that holds the bytes
    wanted as one opaque value per message (any alignment, one copy each).
    Irregular positions are gathered byte-wise with fancy indexing. Where the
    messages lie far apart (strides of at least twice :data:`SPAN_BYTES`, or
    irregular), fields within :data:`SPAN_BYTES` of each other are gathered
    together, as one span per message, and then cut apart: each message's bytes
    are then read from the (uncached) buffer once rather than once per field. ``runs`` (from
    :func:`find_runs`) saves finding them again. ``out[i]``, where given and not
    None, is a C-contiguous (n, count) array of field i's dtype to write the values into
    (it is then what is returned for that field).
    """
    n = len(pos)
    types = [np.dtype(dtype) for _, dtype, _ in fields]
    sizes = [count * t.itemsize for (_, _, count), t in zip(fields, types, strict=True)]
    dests = [*out, *[None] * (len(fields) - len(out))]
    for dest, (_, _, count), t in zip(dests, fields, types, strict=True):
        if dest is not None and (
            dest.shape != (n, count) or dest.dtype != t or not dest.flags.c_contiguous
        ):
            raise ValueError(f"out must be C-contiguous ({n}, {count}) {t}; got {dest.shape}")
    if n == 0:
        return [
            dest if dest is not None else np.empty((0, count), t)
            for dest, (_, _, count), t in zip(dests, fields, types, strict=True)
        ]
    if isinstance(runs, str):
        runs = find_runs(pos)
    raws = [
        np.empty(n, dtype=f"V{max(size, 1)}") if dest is None or not size else _opaque(dest)
        for size, dest in zip(sizes, dests, strict=True)
    ]
    offsets = [off for off, _, _ in fields]
    # Clustering pays where the messages lie far apart; side by side, fields are read directly.
    dense = runs is not None and all(stride < 2 * SPAN_BYTES for _, _, stride in runs)
    for lo, hi, members in _spans(offsets, sizes, SPAN_BYTES if not dense else 0):
        whole = len(members) == 1
        into = raws[members[0]] if whole else np.empty(n, dtype=f"V{hi - lo}")
        _gather_span(buf, pos, lo, hi - lo, runs, into)
        if whole:
            continue
        for i in members:  # cut the span apart (it is compact, and in cache)
            raws[i][:] = np.ndarray(
                (n,), f"V{sizes[i]}", buffer=into, offset=offsets[i] - lo, strides=(hi - lo,)
            )
    return [
        dest if dest is not None else raw.view(np.uint8)[: n * size].view(t).reshape(n, count)
        for raw, (_, _, count), t, size, dest in zip(raws, fields, types, sizes, dests, strict=True)
    ]


def _spans(
    offsets: Sequence[int], sizes: Sequence[int], limit: int
) -> list[tuple[int, int, list[int]]]:
    """Fields (of non-zero size) grouped into spans of at most ``limit`` bytes (a field longer
    than that alone): ``(first byte, stop, members)``."""
    spans: list[tuple[int, int, list[int]]] = []
    for i in sorted((i for i, size in enumerate(sizes) if size), key=lambda i: offsets[i]):
        lo, hi = offsets[i], offsets[i] + sizes[i]
        if spans and max(hi, spans[-1][1]) - spans[-1][0] <= limit:
            first, stop, members = spans[-1]
            spans[-1] = (first, max(stop, hi), [*members, i])
        else:
            spans.append((lo, hi, [i]))
    return spans


def _gather_span(buf: U8Array, pos: IntArray, off: int, size: int, runs: Runs, into: Any) -> None:
    """``size`` bytes at ``pos + off`` into ``into`` (n opaque values of ``size`` bytes)."""
    if runs is None:
        into.view(np.uint8)[:] = _fancy(buf, pos + off, size).reshape(-1)
        return
    for a, b, stride in runs:
        into[a:b] = np.ndarray(
            (b - a,), f"V{size}", buffer=buf, offset=int(pos[a]) + off, strides=(stride,)
        )


def _opaque(dest: Any) -> Any:
    """A C-contiguous (n, ...) array as n opaque values (one per row), sharing its memory."""
    n = len(dest)
    return dest.reshape(n, -1).view(np.uint8).view(f"V{dest[0].nbytes}").reshape(n)


def find_runs(pos: IntArray) -> Runs:
    """``(first, stop, stride)`` of the runs of constant stride, or None when they are short."""
    n = len(pos)
    if n < 64:
        return None
    step = np.diff(pos)
    cuts = np.flatnonzero(step[1:] != step[:-1]) + 2
    if len(cuts) > n // 32 or np.any(step < 0):
        return None
    bounds = [0, *cuts.tolist(), n]
    return [
        (a, b, int(pos[a + 1] - pos[a]) if b - a > 1 else 1)
        for a, b in itertools.pairwise(bounds)
        if b > a
    ]


def _fancy(buf: U8Array, pos: IntArray, size: int) -> U8Array:
    out: U8Array = buf[pos[:, None] + np.arange(size)]
    return out
