"""The node's PointCloud2 inputs: a subscription whose reliability follows what the publishers offer, and a
watch that says when matched publishers' clouds do not arrive (docs/NODE.md, "Large clouds over DDS").

* :func:`choose_reliability`: the ``auto`` rule, as ``ros2 bag record`` adapts: reliable while every
  publisher of the topic is reliable (then nothing a reliable publisher sends is lost to a best-effort
  reader), best effort as soon as one is not (a reliable reader would not match it); none without publishers.
* :class:`InputHealth` (ROS-free, thread-safe): messages, DDS-reported losses and silence of one input,
  the warning they call for (logged when it starts, then at most once per ``WARN_EVERY_S``) and its
  ``/diagnostics`` key-values.
* :class:`CloudInput`: the rclpy side: (re)creates the subscription per the rule, counts lost samples
  (``message_lost`` events) and logs the warning.
"""
from __future__ import annotations

import collections
import threading
import time
from typing import Any, Callable, Optional, Sequence

AUTO, RELIABLE, BEST_EFFORT = "auto", "reliable", "best_effort"
CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
RELIABILITY_CHOICES = (AUTO, BEST_EFFORT, RELIABLE)
POLL_PERIOD_S = 0.25
WARN_EVERY_S = 30.0
LOSS_WINDOW_S = 5.0
LOSS_WARN_FRACTION = 0.05
PROFILE_HINT = ("a best-effort publisher's clouds larger than Fast DDS's 512 KiB shared-memory segment are lost "
                "on one host: export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/regtr_ros/config/fastdds.xml for the "
                "publisher (the driver) too, or publish reliable; between hosts raise net.core.rmem_max "
                "(docs/NODE.md, Large clouds over DDS)")


def choose_reliability(offered: Sequence[str]) -> Optional[str]:
    """Reliability of the subscription for publishers offering ``offered`` ("reliable" / "best_effort" each):
    "reliable" when every one is reliable, "best_effort" when any is not, None without publishers."""
    if not offered:
        return None
    return RELIABLE if all(r == RELIABLE for r in offered) else BEST_EFFORT


class InputHealth:
    """What arrived on one input topic and whether that calls for a warning.

    A warning is due while publishers are matched and either no message arrived for ``silence_s`` seconds
    (since the last message, or since the publishers matched) or DDS reported more than
    ``LOSS_WARN_FRACTION`` of the samples of the last ``LOSS_WINDOW_S`` seconds lost; and when the topic has
    had publishers for ``silence_s`` seconds none of which matched the subscription (a fixed reliability they
    do not offer); and at once when the topic has publishers of another message type (``foreign_types``,
    which DDS never matches with a PointCloud2 reader). ``silence_s`` 0 turns the watch off. Times are
    ``time.monotonic()`` seconds."""

    def __init__(self, topic: str, silence_s: float) -> None:
        self.topic = topic
        self.silence_s = float(silence_s)
        self._lock = threading.Lock()
        self._last_message: Optional[float] = None
        self._matched_since: Optional[float] = None
        self._unmatched_since: Optional[float] = None
        self._recent: collections.deque = collections.deque()  # (time, received, lost)
        self.received = 0
        self.lost = 0
        self.publishers: tuple[str, ...] = ()
        self.foreign_types: tuple[str, ...] = ()
        self.matched = 0
        self.subscription = "none"
        self.warning = ""
        self._logged_at: Optional[float] = None

    def on_message(self, now: float) -> None:
        with self._lock:
            self.received += 1
            self._last_message = now
            self._recent.append((now, 1, 0))

    def on_lost(self, count: int, now: float) -> None:
        with self._lock:
            self.lost += count
            self._recent.append((now, 0, count))

    def update(self, now: float, matched: int, publishers: Sequence[str], subscription: str,
               foreign_types: Sequence[str] = ()) -> str:
        """Take the graph's state and keep the warning now due (``warning``, "" for none) for the diagnostics;
        returns it when it is to be logged (it just started, or was last logged ``WARN_EVERY_S`` ago), else ""."""
        with self._lock:
            self.matched, self.publishers, self.subscription = int(matched), tuple(publishers), subscription
            self.foreign_types = tuple(foreign_types)
            if self.matched == 0:
                self._matched_since = None
            elif self._matched_since is None:
                self._matched_since = now
            if self.matched or not self.publishers:
                self._unmatched_since = None
            elif self._unmatched_since is None:
                self._unmatched_since = now
            while self._recent and self._recent[0][0] < now - LOSS_WINDOW_S:
                self._recent.popleft()
            self.warning = self._warning(now)
            if not self.warning:
                self._logged_at = None
                return ""
            if self._logged_at is not None and now - self._logged_at < WARN_EVERY_S:
                return ""
            self._logged_at = now
            return self.warning

    def _warning(self, now: float) -> str:
        if self.silence_s <= 0:
            return ""
        if self.foreign_types:
            return (f"{self.topic}: published as {', '.join(self.foreign_types)}; the node takes {CLOUD_TYPE} only "
                    f"(remap its input to a PointCloud2 topic)")
        if self._unmatched_since is not None and now - self._unmatched_since >= self.silence_s:
            return (f"{self.topic}: {len(self.publishers)} publisher{'s' * (len(self.publishers) != 1)} "
                    f"({', '.join(self.publishers)}) but none matches the node's {self.subscription} subscription: "
                    f"set input.qos_reliability to auto (the default) or to what the publishers offer")
        if self._matched_since is None:
            return ""
        got = sum(r for _, r, _ in self._recent)
        lost = sum(n for _, _, n in self._recent)
        who = (f"{self.matched} matched publisher{'s' * (self.matched != 1)} "
               f"({', '.join(self.publishers) or 'reliability unknown'})")
        if lost > LOSS_WARN_FRACTION * (got + lost):
            return f"{self.topic}: DDS lost {lost} of the last {got + lost} clouds from {who}; {PROFILE_HINT}"
        since = max(self._last_message or self._matched_since, self._matched_since)
        if now - since >= self.silence_s:
            what = "no cloud" if self._last_message is None else f"no cloud for {now - since:.1f} s"
            return f"{self.topic}: {what} from {who}; {PROFILE_HINT}"
        return ""

    def seconds_since_message(self, now: float) -> Optional[float]:
        with self._lock:
            return None if self._last_message is None else now - self._last_message

    def values(self, now: float) -> list[tuple[str, Any]]:
        """``/diagnostics`` key-values ``input/<topic>/...``."""
        since = self.seconds_since_message(now)
        with self._lock:
            key = f"input{self.topic}"
            return [(f"{key}/publishers", len(self.publishers)), (f"{key}/matched", self.matched),
                    (f"{key}/publisher_reliability", ",".join(self.publishers)),
                    (f"{key}/subscription", self.subscription), (f"{key}/received", self.received),
                    (f"{key}/lost", self.lost),
                    (f"{key}/seconds_since_message", "never" if since is None else f"{since:.1f}"),
                    (f"{key}/warning", self.warning)]


def _reliability_name(policy: Any) -> str:
    from rclpy.qos import ReliabilityPolicy

    return RELIABLE if policy == ReliabilityPolicy.RELIABLE else BEST_EFFORT


def _qos(reliability: str) -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    return (QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE) if reliability == RELIABLE
            else qos_profile_sensor_data)


class CloudInput:
    """One PointCloud2 input of ``node``: ``reliability`` "auto" (subscribed while the topic has publishers,
    as :func:`choose_reliability` says, re-subscribing when that changes; unsubscribed when the last publisher
    leaves, so that a new reliable publisher cannot match a best-effort reader before the rule sees it), or
    "reliable" / "best_effort" (fixed, subscribed at once). :meth:`poll` (the node's timer, every
    ``POLL_PERIOD_S``) applies the rule and the watch."""

    def __init__(self, node: Any, topic: str, callback: Callable[[Any], None], reliability: str,
                 silence_s: float) -> None:
        self._node = node
        self._callback = callback
        self.mode = reliability
        self.topic = node.resolve_topic_name(topic)
        self.health = InputHealth(self.topic, silence_s)
        self.subscription: Any = None
        self.reliability = "none"
        if reliability != AUTO:
            self._subscribe(reliability)

    def _unsubscribe(self) -> None:
        if self.subscription is not None:
            self._node.destroy_subscription(self.subscription)
        self.subscription, self.reliability = None, "none"

    def _subscribe(self, reliability: str) -> None:
        from rclpy.event_handler import SubscriptionEventCallbacks
        from sensor_msgs.msg import PointCloud2

        self._unsubscribe()
        events = SubscriptionEventCallbacks(message_lost=lambda info: self.health.on_lost(
            int(info.total_count_change), time.monotonic()))
        self.subscription = self._node.create_subscription(PointCloud2, self.topic, self._on_message,
                                                           _qos(reliability), event_callbacks=events)
        self.reliability = reliability
        self._node.get_logger().info(f"subscribed to {self.topic} ({reliability})")

    def _on_message(self, msg: Any) -> None:
        self.health.on_message(time.monotonic())
        self._callback(msg)

    def poll(self) -> None:
        infos = self._node.get_publishers_info_by_topic(self.topic)
        offered = [_reliability_name(info.qos_profile.reliability) for info in infos if info.topic_type == CLOUD_TYPE]
        foreign = sorted({info.topic_type for info in infos if info.topic_type != CLOUD_TYPE})
        if self.mode == AUTO:
            wanted = choose_reliability(offered)
            if wanted is None and self.subscription is not None:
                self._unsubscribe()
            elif wanted is not None and wanted != self.reliability:
                self._subscribe(wanted)
        matched = self.subscription.get_publisher_count() if self.subscription is not None else 0
        to_log = self.health.update(time.monotonic(), matched, offered, self.reliability, foreign)
        if to_log:
            self._node.get_logger().warning(to_log)
