"""The node's relocalisation entry point (docs/NODE.md, "Relocalisation"): messages and dispatch only, the
registration is :mod:`regtr_core.inference.relocalization` (the pair registration and its acceptance rule).

* ``~/relocalize/reference`` (sensor_msgs/PointCloud2, reliable + transient local, depth 1, so that a map crop
  latched once is received by a node started later): a reference cloud in its own frame. Each one that arrives arms
  one relocalisation: the next sweep (odometry mode: the next scan on ``points``; pair mode: the next cloud on
  ``source/points``) is registered against it on the node's worker thread.
* ``~/relocalize`` (std_srvs/Trigger): registers the newest sweep received against the newest reference, or, in
  odometry mode before any reference, against the odometry's current keyframe; answers with the pose or the
  reason it was refused, after the worker ran it (at most ``relocalize.service_timeout`` s).
* ``~/relocalize/pose`` (geometry_msgs/PoseWithCovarianceStamped): every accepted relocalisation
  (:func:`regtr_ros.messages.relocalization_msg`); a refused one publishes nothing, is logged with its reason and
  counted (``relocalize/*`` diagnostics, :class:`regtr_ros.diagnostics.Relocalizations`).

Threads: the subscription and the service run on the executor thread; the service is a coroutine in its own
callback group, so while it waits for the worker the node's other callbacks go on (one
``SingleThreadedExecutor``); the worker completes its :class:`rclpy.task.Future` and triggers a guard condition
that wakes the executor to send the answer. Nothing here moves the odometry: the stack decides what to do with a
pose.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Callable, Optional

from regtr_core.inference import relocalization
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.records import Cloud
from regtr_ros.diagnostics import Relocalizations
from regtr_ros.messages import pose_from_msg, relocalization_msg

#: relocalisations waiting for the worker (ahead of the stream's jobs); a further one is refused
QUEUE_DEPTH = 4


@dataclass
class RelocalizeJob:
    """One relocalisation for the worker: ``sweep`` onto ``reference`` (None = the odometry's keyframe);
    ``answer``: the Future of the service call waiting for it (None for a topic-armed one)."""

    sweep: Cloud
    reference: Optional[Cloud]
    answer: Any = None


def reference_qos() -> Any:
    """QoS of ``~/relocalize/reference``: reliable, transient local (latched), depth 1."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Relocalizer:
    """The relocalisation topics and service of ``node`` (module docstring).

    to_cloud: PointCloud2 -> Cloud or None (the node's converter: counts and logs a bad message); enqueue: hands a
    :class:`RelocalizeJob` to the worker, returns a job it dropped for it (or None); keyframe_fallback: the service
    may use the odometry's keyframe (odometry mode); timeout_s: () -> the service's wait in seconds."""

    def __init__(self, node: Any, to_cloud: Callable[[Any], Optional[Cloud]],
                 enqueue: Callable[[RelocalizeJob], Optional[RelocalizeJob]], keyframe_fallback: bool,
                 timeout_s: Callable[[], float]) -> None:
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.event_handler import SubscriptionEventCallbacks
        from sensor_msgs.msg import PointCloud2
        from std_srvs.srv import Trigger

        self._node, self._to_cloud, self._enqueue = node, to_cloud, enqueue
        self._keyframe_fallback, self._timeout_s = keyframe_fallback, timeout_s
        self.stats = Relocalizations()
        self._lock = threading.Lock()
        self._reference: Optional[Cloud] = None
        self._armed = False
        self._sweep: Optional[Cloud] = None
        self._group = ReentrantCallbackGroup()  # the waiting service must not hold up the node's other callbacks
        events = SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible_qos)
        self.subscription = node.create_subscription(PointCloud2, "~/relocalize/reference", self._on_reference,
                                                     reference_qos(), event_callbacks=events)
        self.publisher = node.create_publisher(PoseWithCovarianceStamped, "~/relocalize/pose", 10)
        self.service = node.create_service(Trigger, "~/relocalize", self._on_service, callback_group=self._group)
        self._wake = node.create_guard_condition(lambda: None, callback_group=self._group)

    # ------------------------------------------------------------------ executor thread
    def _on_reference(self, msg: Any) -> None:
        cloud = self._to_cloud(msg)
        if cloud is None:
            return
        self.stats.count("references")
        with self._lock:
            self._reference, self._armed = cloud, True
        self._node.get_logger().info(f"relocalisation reference: {cloud.xyz.shape[0]} points in frame "
                                     f"{cloud.frame_id!r}; the next sweep is registered against it")

    def _on_incompatible_qos(self, info: Any) -> None:
        from rclpy.qos import qos_policy_name_from_kind

        self._node.get_logger().warning(
            f"a publisher of {self.subscription.topic_name} does not match the reference subscription "
            f"({qos_policy_name_from_kind(info.last_policy_kind)}): publish the reference reliable and transient "
            "local (latched)")

    def on_sweep(self, sweep: Cloud) -> None:
        """A new sweep arrived (executor thread): keep it for the service; register it if a reference is armed."""
        with self._lock:
            self._sweep = sweep
            reference, self._armed = (self._reference if self._armed else None), False
        if reference is not None:
            self._submit(RelocalizeJob(sweep, reference))

    def _submit(self, job: RelocalizeJob) -> None:
        dropped = self._enqueue(job)
        if dropped is not None:
            self.finish(dropped.answer, False, f"dropped: more than {QUEUE_DEPTH} relocalisations were pending")

    async def _on_service(self, request: Any, response: Any) -> Any:
        """``~/relocalize``: queue the newest sweep for the worker and answer when it is done (or timed out)."""
        from rclpy.task import Future

        self.stats.count("requests")
        with self._lock:
            sweep, reference = self._sweep, self._reference
        if sweep is None:
            response.success, response.message = False, "no sweep received yet"
            return response
        if reference is None and not self._keyframe_fallback:
            response.success, response.message = False, "no reference cloud received on ~/relocalize/reference"
            return response
        answer = Future()
        self._submit(RelocalizeJob(sweep, reference, answer))
        timeout = self._timeout_s()
        timer = self._node.create_timer(timeout, lambda: self._expire(answer, timeout), callback_group=self._group)
        try:
            response.success, response.message = await answer
        finally:
            self._node.destroy_timer(timer)
        return response

    def _expire(self, answer: Any, timeout: float) -> None:
        if self.finish(answer, False, f"timed out after {timeout:g} s (the registration goes on; an accepted pose "
                       "is still published on ~/relocalize/pose)"):
            self.stats.count("timeouts")

    def finish(self, answer: Any, success: bool, message: str) -> bool:
        """Complete a waiting service call's ``answer`` (any thread) once; wakes the executor to send it.
        Returns False when there was none to complete (None, or already answered)."""
        with self._lock:
            if answer is None or answer.done():
                return False
            answer.set_result((success, message))
        self._wake.trigger()
        return True

    # ------------------------------------------------------------------ worker thread
    def process(self, job: RelocalizeJob, pipeline: Pipeline, odom_frame: str, base_to_sensor: Any,
                base_frame: str) -> None:
        """Run ``job`` on ``pipeline`` (worker thread), publish an accepted pose, log a refusal, answer the service.
        ``odom_frame``, ``base_to_sensor`` (4, 4 or None), ``base_frame``: the odometry's frames, for a keyframe
        relocalisation (:func:`regtr_ros.messages.relocalization_msg`)."""
        try:
            record = (relocalization.against_keyframe(pipeline, job.sweep) if job.reference is None
                      else relocalization.against_reference(pipeline, job.sweep, job.reference))
        except Exception as err:  # noqa: BLE001 - answered here, counted by the worker
            self.finish(job.answer, False, f"error: {type(err).__name__}: {err}")
            raise
        self.stats.record(record)
        logger = self._node.get_logger()
        if record.accepted:
            msg = relocalization_msg(record, odom_frame, base_to_sensor)
            self.publisher.publish(msg)
            child = record.source_frame if record.odometry is None else (base_frame or record.source_frame)
            text = relocalization.describe(record, msg.header.frame_id, pose_from_msg(msg.pose.pose), child)
            logger.info(f"relocalisation {text}")
        else:
            text = relocalization.describe(record, "", None, "")
            logger.warning(f"relocalisation of the sweep at stamp {record.source_stamp_ns} refused: {text}")
        self.finish(job.answer, record.accepted, text)
