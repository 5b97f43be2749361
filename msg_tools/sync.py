"""Approximate-time pairing of message streams, with the policy of the Python
``message_filters.ApproximateTimeSynchronizer`` (ROS 2).

Policy (same observable behaviour as upstream, for a given arrival order):

* each input keeps a queue ``{stamp_ns: message}``; a message with a stamp already queued on that
  input replaces the queued one (keeping its queue position); when a queue holds more than
  ``queue_size`` entries the one with the oldest stamp is dropped;
* on arrival of a message with stamp ``t`` on input ``i``, every other input's queued stamps with
  ``|s - t| <= slop`` are candidates, ordered by ``|s - t|`` (ties: queue order); the first
  combination (``itertools.product`` order) whose ``max - min < slop`` (strict) and whose messages
  are all still queued is emitted and removed from the queues; at most one set per arrival.

Unlike upstream, dropped and replaced messages are counted (:attr:`stats`), a message without
``header.stamp`` raises :class:`SyncError` (upstream logs and ignores it), and the callback may call
:meth:`add` again (re-entrant lock). Usable from rclpy callbacks (thread-safe) and offline
(:func:`synchronize`).
"""
from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator

from msg_tools.errors import SyncError


def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``-like (sec, nanosec), an rclpy ``Time`` or an int."""
    if hasattr(stamp, "nanoseconds"):
        return int(stamp.nanoseconds)
    if hasattr(stamp, "sec") and hasattr(stamp, "nanosec"):
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    if isinstance(stamp, bool) or not hasattr(stamp, "__index__"):
        raise SyncError(f"stamp must be integer nanoseconds or a Time message, got {type(stamp).__name__}")
    return int(stamp)


@dataclass
class SyncStats:
    """Counters per input: ``received``, ``dropped`` (evicted by queue_size unmatched), ``replaced``
    (overwritten by a later message with the same stamp); ``matched`` = number of emitted sets."""

    received: list[int]
    dropped: list[int]
    replaced: list[int]
    matched: int = 0


@dataclass
class _Callback:
    fn: Callable[..., Any]
    args: tuple = field(default_factory=tuple)


class ApproximateTimeSynchronizer:
    """Pairs ``num_inputs`` streams by header stamp (``slop`` in seconds, ``queue_size`` per input)."""

    def __init__(self, queue_size: int, slop: float, num_inputs: int = 2) -> None:
        if int(queue_size) < 1:
            raise SyncError(f"queue_size must be >= 1, got {queue_size}")
        if not (slop >= 0.0 and slop != float("inf")):
            raise SyncError(f"slop must be a finite number of seconds >= 0, got {slop}")
        if int(num_inputs) < 2:
            raise SyncError(f"num_inputs must be >= 2, got {num_inputs}")
        self.queue_size = int(queue_size)
        self.slop_ns = int(slop * 1e9)  # same truncation as rclpy Duration(seconds=slop)
        self.num_inputs = int(num_inputs)
        self._queues: list[dict[int, Any]] = [{} for _ in range(self.num_inputs)]
        self._callbacks: dict[int, _Callback] = {}
        self._next_id = 0
        self._lock = threading.RLock()
        zeros = [0] * self.num_inputs
        self.stats = SyncStats(list(zeros), list(zeros), list(zeros))

    def registerCallback(self, fn: Callable[..., Any], *args: Any) -> int:  # noqa: N802 (upstream name)
        """Call ``fn(msg_0, ..., msg_{n-1}, *args)`` for each emitted set; returns an id for removal."""
        with self._lock:
            self._next_id += 1
            self._callbacks[self._next_id] = _Callback(fn, args)
            return self._next_id

    register_callback = registerCallback

    def unregister_callback(self, callback_id: int) -> None:
        with self._lock:
            self._callbacks.pop(callback_id, None)

    def pending(self) -> list[int]:
        """Queued (not yet matched) messages per input."""
        with self._lock:
            return [len(q) for q in self._queues]

    def add(self, index: int, item: Any) -> list[tuple]:
        """Queue ``item`` on input ``index`` and return the emitted sets (zero or one tuple).

        ``item`` is a message with ``header.stamp``, or a pair ``(stamp, payload)`` with the stamp as
        integer nanoseconds or a Time message; emitted sets hold the messages / payloads.
        """
        if not 0 <= int(index) < self.num_inputs:
            raise SyncError(f"input index {index} out of range 0..{self.num_inputs - 1}")
        stamp, payload = self._split(item)
        with self._lock:
            emitted = self._add_locked(int(index), stamp, payload)
            for msgs in emitted:
                for cb in list(self._callbacks.values()):
                    cb.fn(*msgs, *cb.args)
            return emitted

    @staticmethod
    def _split(item: Any) -> tuple[int, Any]:
        if isinstance(item, tuple) and len(item) == 2:
            return stamp_to_ns(item[0]), item[1]
        header = getattr(item, "header", None)
        if header is None or not hasattr(header, "stamp"):
            raise SyncError(f"{type(item).__name__} has no header.stamp; pass (stamp_ns, payload)")
        return stamp_to_ns(header.stamp), item

    def _add_locked(self, index: int, stamp: int, payload: Any) -> list[tuple]:
        queues, stats = self._queues, self.stats
        mine = queues[index]
        stats.received[index] += 1
        if stamp in mine:
            stats.replaced[index] += 1
        mine[stamp] = payload
        while len(mine) > self.queue_size:
            del mine[min(mine)]
            stats.dropped[index] += 1
        candidates = []
        for j, queue in enumerate(queues):
            if j == index:
                continue
            near = [(abs(s - stamp), s) for s in queue if abs(s - stamp) <= self.slop_ns]
            if not near:
                return []
            near.sort(key=lambda pair: pair[0])  # stable: ties keep queue order
            candidates.append([s for _, s in near])
        for combo in itertools.product(*candidates):
            stamps = list(combo)
            stamps.insert(index, stamp)
            if max(stamps) - min(stamps) < self.slop_ns and all(
                    s in q for s, q in zip(stamps, queues)):
                msgs = tuple(q.pop(s) for s, q in zip(stamps, queues))
                stats.matched += 1
                return [msgs]
        return []


def synchronize(events: Iterable[tuple[int, Any]], queue_size: int, slop: float,
                num_inputs: int = 2) -> Iterator[tuple]:
    """Offline replay: feed ``(index, item)`` events in arrival order, yield the emitted sets."""
    sync = ApproximateTimeSynchronizer(queue_size, slop, num_inputs)
    for index, item in events:
        yield from sync.add(index, item)
