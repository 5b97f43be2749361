"""Processing statistics of the node / offline replay and their ``/diagnostics`` key-value list. ROS-free.

Keys (all values strings in the message): ``mode``, ``weights``, ``rate_hz/<event>`` (events per
second over the last ``RATE_WINDOW_S``), ``count/<event>`` (since start), ``timing_ms/last/<stage>``
and ``timing_ms/mean/<stage>`` (exponential mean, factor 0.1), ``queue_depth``,
``last_reject_reason``, ``last_invalid_reason``, and the last job's ``last/status``,
``last/source_stamp_ns``, ``last/confidence``, ``last/inlier_keypoints``, ``last/latency_ms``,
``last/pose_source`` (``RegistrationRecord.pose_source``: "network", "initial_guess" when the odometry
prior won, "local_map", "network+local_map", "global+local_map" (the odometry's jump recovery), "network+search" (pair
mode's search of outdoor-size pairs), "network+rescale" (pair mode's network registration at another input scale),
"network+turn" (the same with the source turned about its camera's vertical axis),
"fpfh_sc2" / "fpfh_ransac" (pair mode's classical fallback), "fpfh_ransac+exhaustive" (its exhaustive last step,
``fallback.exhaustive_iterations``), "" without a pose),
``last/pose`` (the record's pose source -> target as "x y z qx qy qz qw", refused ones included, so that a user can
see what the rule refused; "" without a pose) and, in odometry mode,
``last/odometry_status`` ("initial", "chained", "predicted" / "held" when the scan's pose comes from
the motion model, not a measurement, or "relocalized" when the local map restarted there or a jump was recovered) and ``last/pose_std_m`` (the largest translation standard deviation
of the published odometry pose) (the diagnostics published right after each job therefore identify
that job's outcome). ``count/predicted`` counts scans whose odometry came from the motion model, and
``count/reverse_confirmed`` the accepted pairs that the registration the other way round confirmed
(``RegistrationRecord.reverse_confirmed``; pair mode, ``confirmed_max_inlier_rms``).
``count/pose_source/<source>`` counts the accepted results by the method that produced their pose
(``RegistrationRecord.pose_source``: pair mode "network", "network+search" (the search of outdoor-size pairs),
"network+rescale" (the network at another input scale), "network+turn" (the network with the source turned) or
"fpfh_sc2" / "fpfh_ransac", the classical fallback, or "fpfh_ransac+exhaustive", its exhaustive last step;
odometry also
"local_map", "network+local_map", "global+local_map", "initial_guess"), so a user sees how often the fallback carries
the pair mode and how often the odometry recovered from a jump.

Relocalisation (:class:`Relocalizations`, docs/NODE.md "Relocalisation"): ``relocalize/{references, requests,
accepted, rejected, invalid, timeouts}`` (since start), ``relocalize/last_status`` and ``relocalize/last_reason``.
"""
from __future__ import annotations

import collections
import threading
import time
from typing import Any

import numpy as np

RATE_WINDOW_S = 5.0
EVENTS = ("received_source", "received_target", "received_points", "bad_messages", "sync_drops",
          "queue_drops", "processed", "accepted", "rejected", "invalid", "errors", "resets", "predicted",
          "reverse_confirmed")
RATE_EVENTS = ("received_source", "received_target", "received_points", "processed")
OK, WARN = 0, 1


class Stats:
    """Thread-safe counters, recent event times (for rates), stage timings and last reasons."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counts: collections.Counter = collections.Counter()
        self.pose_sources: collections.Counter = collections.Counter()
        self._events: dict[str, collections.deque] = collections.defaultdict(collections.deque)
        self.timings: dict[str, float] = {}
        self.mean_timings: dict[str, float] = {}
        self.last_reject_reason = ""
        self.last_invalid_reason = ""
        self.last: dict[str, Any] = {}

    def count(self, key: str, n: int = 1) -> None:
        """Add ``n`` events ``key`` (one of EVENTS)."""
        now = time.monotonic()
        with self._lock:
            self.counts[key] += n
            q = self._events[key]
            q.extend([now] * min(n, 1000))
            while q and q[0] < now - RATE_WINDOW_S:
                q.popleft()

    def reason(self, rejected: bool, text: str) -> None:
        """Remember the last reject (``rejected=True``) or invalid-input reason."""
        with self._lock:
            if rejected:
                self.last_reject_reason = text
            else:
                self.last_invalid_reason = text

    def record_timings(self, timings: dict[str, float]) -> None:
        """Stage timings (ms) of one job."""
        with self._lock:
            self.timings = dict(timings)
            for k, v in timings.items():
                old = self.mean_timings.get(k)
                self.mean_timings[k] = v if old is None else 0.9 * old + 0.1 * v

    def record(self, record: Any) -> None:
        """Account one processed :class:`regtr_core.inference.records.RegistrationRecord`."""
        self.count("processed")
        if record.status in ("accepted", "rejected", "invalid"):
            self.count(record.status)
        if record.status in ("rejected", "invalid"):
            self.reason(record.status == "rejected", record.reason)
        if record.odometry is not None and record.odometry.status in ("predicted", "held"):
            self.count("predicted")
        if getattr(record, "reverse_confirmed", False):
            self.count("reverse_confirmed")
        if record.status == "accepted" and record.pose_source:
            with self._lock:
                self.pose_sources[record.pose_source] += 1
        self.record_timings({**record.timings_ms, "latency": record.latency_ms})
        with self._lock:
            self.last = {"status": record.status, "source_stamp_ns": record.source_stamp_ns,
                         "confidence": f"{record.confidence:.4f}", "inlier_keypoints": record.inlier_keypoints,
                         "latency_ms": f"{record.latency_ms:.2f}",
                         "pose_source": record.pose_source, "pose": pose_text(record.pose)}
            state = record.odometry
            if state is not None:
                self.last["odometry_status"] = state.status
                self.last["pose_std_m"] = f"{float(np.sqrt(np.max(np.diag(state.covariance)[:3]))):.4f}"

    def values(self, extra: list[tuple[str, Any]], queue_depth: int) -> tuple[int, str, list[tuple[str, Any]]]:
        """(level OK/WARN, message, key-value list) for a DiagnosticStatus."""
        now = time.monotonic()
        with self._lock:
            out = list(extra)
            out += [(f"rate_hz/{k}", f"{sum(1 for t in self._events[k] if t >= now - RATE_WINDOW_S) / RATE_WINDOW_S:.3f}")
                    for k in RATE_EVENTS]
            out += [(f"count/{k}", self.counts.get(k, 0)) for k in EVENTS]
            out += [(f"count/pose_source/{k}", n) for k, n in sorted(self.pose_sources.items())]
            out += [(f"timing_ms/last/{k}", f"{v:.2f}") for k, v in self.timings.items()]
            out += [(f"timing_ms/mean/{k}", f"{v:.2f}") for k, v in self.mean_timings.items()]
            out += [(f"last/{k}", v) for k, v in self.last.items()]
            out += [("queue_depth", queue_depth), ("last_reject_reason", self.last_reject_reason),
                    ("last_invalid_reason", self.last_invalid_reason)]
            problems = any(self.counts.get(k, 0) for k in ("rejected", "invalid", "errors", "bad_messages"))
            message = self.last_reject_reason or self.last_invalid_reason or "ok"
        return (WARN if problems else OK), message, out


def pose_text(pose: Any) -> str:
    """(4, 4) pose -> "x y z qx qy qz qw" (``last/pose``); "" for None."""
    if pose is None:
        return ""
    from scipy.spatial.transform import Rotation

    pose = np.asarray(pose, dtype=np.float64)
    return " ".join(f"{v:.6g}" for v in (*pose[:3, 3], *Rotation.from_matrix(pose[:3, :3]).as_quat()))


def pose_from_text(text: str) -> Any:
    """"x y z qx qy qz qw" (``last/pose``) -> (4, 4) float64 pose; None for ""."""
    if not text:
        return None
    from scipy.spatial.transform import Rotation

    values = [float(v) for v in text.split()]
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = Rotation.from_quat(values[3:]).as_matrix(), values[:3]
    return pose


class Relocalizations:
    """Thread-safe counts and the last outcome of the node's relocalisations: ``references`` received,
    service ``requests``, ``timeouts`` (the service answered before the registration ended), and the
    ``accepted`` / ``rejected`` / ``invalid`` registrations."""

    KEYS = ("references", "requests", "accepted", "rejected", "invalid", "timeouts")

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counts: collections.Counter = collections.Counter()
        self.last_status = ""
        self.last_reason = ""

    def count(self, key: str) -> None:
        """One more ``key`` (one of KEYS)."""
        with self._lock:
            self.counts[key] += 1

    def record(self, record: Any) -> None:
        """Account one relocalisation :class:`regtr_core.inference.records.RegistrationRecord`."""
        with self._lock:
            self.counts[record.status] += 1
            self.last_status, self.last_reason = record.status, record.reason

    def values(self) -> list[tuple[str, Any]]:
        """``/diagnostics`` key-values ``relocalize/...``."""
        with self._lock:
            return ([(f"relocalize/{k}", self.counts.get(k, 0)) for k in self.KEYS]
                    + [("relocalize/last_status", self.last_status), ("relocalize/last_reason", self.last_reason)])


def parse_values(status: Any) -> dict[str, str]:
    """KeyValue list of a DiagnosticStatus -> dict."""
    return {kv.key: kv.value for kv in status.values}
