"""Approximate-time pairing of two stamped streams (message_filters is not available as a wheel).

Like message_filters.ApproximateTimeSynchronizer for two inputs, but message-agnostic: callers
feed (stamp_ns, item) for stream 0 or 1 and get back the matched pairs. When an item arrives, the
other stream's queued item with the closest stamp within `slop_ns` is taken (ties: the older one);
the pair is emitted and removed, and every queued item older than the pair's stamps is dropped
as stale (streams are assumed time-ordered, so nothing older can still be matched). Each queue
keeps at most `queue_size` items; the oldest is evicted beyond that. Drops are counted.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Generic, TypeVar

A = TypeVar('A')
B = TypeVar('B')


@dataclass
class SyncCounters:
    """What happened to the items fed so far."""

    matched_pairs: int = 0
    evicted: list[int] = field(default_factory=lambda: [0, 0])   # queue overflow, per stream
    stale: list[int] = field(default_factory=lambda: [0, 0])     # older than a matched pair


class ApproximateStampSync(Generic[A, B]):
    """Pairs items of stream 0 (type A) and stream 1 (type B) whose stamps differ <= slop_ns."""

    def __init__(self, queue_size: int = 10, slop_ns: int = 50_000_000,
                 callback: Callable[[A, B], None] | None = None) -> None:
        if queue_size < 1:
            raise ValueError(f'queue_size must be >= 1, got {queue_size}')
        if slop_ns < 0:
            raise ValueError(f'slop_ns must be >= 0, got {slop_ns}')
        self.queue_size = int(queue_size)
        self.slop_ns = int(slop_ns)
        self.callback = callback
        self.counters = SyncCounters()
        self._queues: tuple[deque, deque] = (deque(), deque())

    def add(self, stream: int, stamp_ns: int, item) -> list[tuple[A, B]]:
        """Feeds one item; returns the pairs (stream-0 item, stream-1 item) it completed (0/1)."""
        if stream not in (0, 1):
            raise ValueError(f'stream must be 0 or 1, got {stream}')
        stamp_ns = int(stamp_ns)
        mine, other = self._queues[stream], self._queues[1 - stream]
        best = None
        for k, (other_stamp, _) in enumerate(other):
            delta = abs(other_stamp - stamp_ns)
            if delta <= self.slop_ns and (best is None or delta < best[0]):
                best = (delta, k)
        if best is None:
            mine.append((stamp_ns, item))
            # Keep the queue ordered by stamp even if an item arrives late.
            if len(mine) > 1 and mine[-2][0] > stamp_ns:
                ordered = sorted(mine, key=lambda entry: entry[0])
                mine.clear()
                mine.extend(ordered)
            while len(mine) > self.queue_size:
                mine.popleft()
                self.counters.evicted[stream] += 1
            return []
        other_stamp, other_item = other[best[1]]
        del other[best[1]]
        self._drop_older(0, min(stamp_ns, other_stamp))
        self._drop_older(1, min(stamp_ns, other_stamp))
        pair = (item, other_item) if stream == 0 else (other_item, item)
        self.counters.matched_pairs += 1
        if self.callback is not None:
            self.callback(*pair)
        return [pair]

    def _drop_older(self, stream: int, stamp_ns: int) -> None:
        queue = self._queues[stream]
        while queue and queue[0][0] < stamp_ns:
            queue.popleft()
            self.counters.stale[stream] += 1

    def pending(self, stream: int) -> int:
        """How many items of a stream wait for a partner."""
        return len(self._queues[stream])

    def clear(self) -> None:
        for queue in self._queues:
            queue.clear()


class ExactStampJoin:
    """Joins N streams whose items carry the same stamp (outputs copy their image's header).

    add() returns the complete tuple (stream order) once every stream has an item with that
    stamp; the stamps older than a completed one are dropped as stale (a frame some stage
    skipped never completes). At most queue_size stamps wait; the oldest is evicted beyond that.
    """

    def __init__(self, streams: int, queue_size: int = 10) -> None:
        if streams < 2:
            raise ValueError(f'streams must be >= 2, got {streams}')
        if queue_size < 1:
            raise ValueError(f'queue_size must be >= 1, got {queue_size}')
        self.streams = int(streams)
        self.queue_size = int(queue_size)
        self.completed = 0
        self.dropped = 0  # stamps evicted or gone stale before they completed
        self._pending: dict[int, list] = {}

    def add(self, stream: int, stamp_ns: int, item) -> tuple | None:
        if not 0 <= stream < self.streams:
            raise ValueError(f'stream must be in [0, {self.streams - 1}], got {stream}')
        stamp_ns = int(stamp_ns)
        slots = self._pending.setdefault(stamp_ns, [None] * self.streams)
        slots[stream] = (item,)  # wrapped: None is a valid item
        if all(slot is not None for slot in slots):
            del self._pending[stamp_ns]
            stale = [s for s in self._pending if s < stamp_ns]
            for s in stale:
                del self._pending[s]
            self.dropped += len(stale)
            self.completed += 1
            return tuple(slot[0] for slot in slots)
        while len(self._pending) > self.queue_size:
            del self._pending[min(self._pending)]
            self.dropped += 1
        return None

    def pending(self) -> int:
        """Stamps waiting for a stream."""
        return len(self._pending)
