"""msg_tools.sync: approximate-time pairing with the message_filters policy."""
from __future__ import annotations

import threading

import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from msg_tools import SyncError
from msg_tools.bags import from_rclpy
from msg_tools.sync import ApproximateTimeSynchronizer, stamp_to_ns, synchronize

MS = 1_000_000


def cloud(stamp_ns: int, frame: str = "f") -> PointCloud2:
    return PointCloud2(header=Header(frame_id=frame, stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)))


def test_exact_stamps_pair_with_messages_and_callback():
    sync = ApproximateTimeSynchronizer(queue_size=5, slop=0.01)
    got = []
    sync.registerCallback(lambda a, b, tag: got.append((a.header.frame_id, b.header.frame_id, tag)), "x")
    assert sync.add(0, cloud(10**9, "src")) == []
    out = sync.add(1, cloud(10**9, "tgt"))
    assert len(out) == 1 and got == [("src", "tgt", "x")]
    assert sync.pending() == [0, 0] and sync.stats.matched == 1


def test_within_slop_strict_boundary_and_closest_first():
    sync = ApproximateTimeSynchronizer(queue_size=10, slop=0.05)
    assert sync.add(0, (100 * MS, "a100")) == []
    assert sync.add(0, (130 * MS, "a130")) == []
    # 140 is within slop of both; the closest (130) is taken
    assert sync.add(1, (140 * MS, "b140")) == [("a130", "b140")]
    # |150 - 100| == slop exactly: candidate but not strictly below slop -> no match
    assert sync.add(1, (150 * MS, "b150")) == []
    assert sync.add(1, (149 * MS, "b149")) == [("a100", "b149")]
    assert sync.pending() == [0, 1]


def test_out_of_order_arrival():
    events = [(0, (300 * MS, "a3")), (0, (100 * MS, "a1")), (1, (105 * MS, "b1")), (0, (200 * MS, "a2")),
              (1, (298 * MS, "b3")), (1, (201 * MS, "b2"))]
    assert list(synchronize(events, queue_size=5, slop=0.01)) == [("a1", "b1"), ("a3", "b3"), ("a2", "b2")]


def test_drops_beyond_queue_size_and_replacement_counted():
    sync = ApproximateTimeSynchronizer(queue_size=2, slop=0.001)
    for k in range(5):
        sync.add(0, (k * 1000 * MS, f"a{k}"))
    assert sync.pending() == [2, 0]
    assert sync.stats.dropped == [3, 0] and sync.stats.received == [5, 0]
    # the oldest stamps were evicted: only 3 s and 4 s can still pair
    assert sync.add(1, (0, "b0")) == []
    assert sync.add(1, (3000 * MS, "b3")) == [("a3", "b3")]
    # a repeated stamp replaces the queued message
    sync.add(1, (9000 * MS, "old"))
    sync.add(1, (9000 * MS, "new"))
    assert sync.stats.replaced == [0, 1]
    assert sync.add(0, (9000 * MS, "a9")) == [("a9", "new")]
    # an arrival older than a full queue is dropped at once and cannot pair
    sync.add(0, (20000 * MS, "x"))
    sync.add(0, (21000 * MS, "y"))
    sync.add(0, (1 * MS, "late"))
    assert sync.stats.dropped[0] == 5
    assert sync.add(1, (1 * MS, "b-late")) == []


def test_deterministic_for_arrival_order():
    events = []
    for k in range(60):  # jittered stamps, interleaved arrival
        events.append((k % 2, ((k // 2) * 100 * MS + (k * 7919 % 13) * MS, f"m{k}")))
    first = list(synchronize(events, queue_size=4, slop=0.02))
    for _ in range(3):
        assert list(synchronize(events, queue_size=4, slop=0.02)) == first
    assert len(first) > 10


def test_three_inputs_and_threads():
    sync = ApproximateTimeSynchronizer(queue_size=50, slop=0.02, num_inputs=3)
    results, lock = [], threading.Lock()

    def on_set(a, b, c):
        with lock:
            results.append((a, b, c))

    sync.registerCallback(on_set)

    def feed(index: int) -> None:
        for k in range(40):
            sync.add(index, (k * 100 * MS + index * MS, (index, k)))

    threads = [threading.Thread(target=feed, args=(i,)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    assert sorted(r[0][1] for r in results) == list(range(40))
    assert all(a[1] == b[1] == c[1] for a, b, c in results)


def test_stamps_from_messages_of_both_libraries_and_errors():
    msg = cloud(1_500_000_000)
    assert stamp_to_ns(msg.header.stamp) == 1_500_000_000
    assert stamp_to_ns(from_rclpy(msg).header.stamp) == 1_500_000_000
    sync = ApproximateTimeSynchronizer(3, 0.1)
    assert sync.add(0, from_rclpy(msg)) == []
    assert len(sync.add(1, msg)) == 1
    with pytest.raises(SyncError, match="header.stamp"):
        sync.add(0, object())
    with pytest.raises(SyncError, match="integer nanoseconds"):
        sync.add(0, (1.5, "float seconds"))
    with pytest.raises(SyncError, match="out of range"):
        sync.add(2, (0, "x"))
    for bad in [dict(queue_size=0, slop=0.1), dict(queue_size=1, slop=-1), dict(queue_size=1, slop=float("nan")),
                dict(queue_size=1, slop=0.1, num_inputs=1)]:
        with pytest.raises(SyncError):
            ApproximateTimeSynchronizer(**bad)
    assert issubclass(SyncError, ValueError)


def test_callback_unregister_and_reentrant_add():
    sync = ApproximateTimeSynchronizer(5, 0.01)
    seen = []

    def chain(a, b):
        seen.append((a, b))
        if a == "a1":
            sync.add(0, (2 * 10**9, "a2"))  # re-entrant add from the callback

    cid = sync.registerCallback(chain)
    sync.add(1, (2 * 10**9, "b2"))
    sync.add(0, (10**9, "a1"))
    sync.add(1, (10**9, "b1"))
    assert seen == [("a1", "b1"), ("a2", "b2")]
    sync.unregister_callback(cid)
    sync.add(0, (5 * 10**9, "a5"))
    assert sync.add(1, (5 * 10**9, "b5")) == [("a5", "b5")] and len(seen) == 2
