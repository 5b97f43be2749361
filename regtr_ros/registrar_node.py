"""The ``registrar`` node: a thin rclpy adapter over :mod:`regtr_core.inference.pipeline`.

Run: ``ros2 run regtr_ros registrar`` or ``python -m regtr_ros.registrar_node [--ros-args ...]``.
Topics, parameters, frames and the confidence rule: docs/NODE.md.

Threads: the executor thread runs the subscription callbacks (convert + validate + pair + enqueue),
the diagnostics timer, the inputs' timer (:mod:`regtr_ros.inputs`: the subscription's QoS follows the
publishers, the watch for clouds that do not arrive), the reset service and the relocalisation entry point
(:mod:`regtr_ros.relocalize`); one worker thread runs the registrations and publishes
the results. Between them sits a short queue of the newest pending jobs (one in pair mode, two scans in
odometry mode; older pending jobs are dropped and counted), so latency stays bounded when input
outpaces the model; relocalisations wait in a lane of their own, taken first.
"""
from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Optional

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import SetParametersResult
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import PointCloud2
from std_srvs.srv import Trigger

from msg_tools.sync import ApproximateTimeSynchronizer
from regtr_core.allocator import reuse_freed_memory
from regtr_ros import messages
from regtr_ros.diagnostics import WARN, Stats
from regtr_ros.inputs import POLL_PERIOD_S, CloudInput
from regtr_ros.parameters import (ParameterValueError, declare, load_registrar, pipeline_config, pose_matrix,
                                  validate)
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.records import INVALID, REJECTED, Cloud
from regtr_ros.messages import cloud_from_msg
from regtr_ros.relocalize import QUEUE_DEPTH as RELOCALIZE_QUEUE_DEPTH, RelocalizeJob, Relocalizer
from regtr_ros.tf_output import TfOutput

LOG_THROTTLE_S = 2.0
ODOMETRY_QUEUE_DEPTH = 2


@dataclass
class Job:
    """One unit of work for the worker: a pair (pair mode) or a scan (odometry mode)."""

    source: Cloud
    target: Optional[Cloud]
    generation: int


class LatestSlot:
    """Queue of at most ``depth`` pending jobs, oldest first: :meth:`put` into a full queue drops the oldest
    pending job (and returns it), so the newest input always wins and the latency stays bounded. ``urgent`` jobs
    (relocalisations) have a lane of their own, of ``urgent_depth``, taken first and not cleared by :meth:`clear`."""

    def __init__(self, depth: int = 1, urgent_depth: int = 1) -> None:
        import collections

        self._cond = threading.Condition()
        self._jobs: collections.deque = collections.deque(maxlen=max(1, int(depth)))
        self._urgent: collections.deque = collections.deque(maxlen=max(1, int(urgent_depth)))
        self._closed = False

    def put(self, job: Any, urgent: bool = False) -> Optional[Any]:
        """Queue ``job``; returns the job it dropped for it, or None."""
        with self._cond:
            lane = self._urgent if urgent else self._jobs
            dropped = lane[0] if len(lane) == lane.maxlen else None
            lane.append(job)
            self._cond.notify()
            return dropped

    def take(self, timeout: float) -> Optional[Any]:
        with self._cond:
            if not self._jobs and not self._urgent and not self._closed:
                self._cond.wait(timeout)
            for lane in (self._urgent, self._jobs):
                if lane:
                    return lane.popleft()
            return None

    def clear(self) -> bool:
        with self._cond:
            had = bool(self._jobs)
            self._jobs.clear()
            return had

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __len__(self) -> int:
        return len(self._jobs) + len(self._urgent)


class RegistrarNode(Node):
    """See the module docstring and docs/NODE.md."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("registrar", **kwargs)
        self.values = declare(self)
        registrar, self.weights = load_registrar(self.values)
        self.pipeline = Pipeline(registrar, pipeline_config(self.values))
        self.mode = self.values["mode"]
        self.stats = Stats()
        self._lock = threading.Lock()
        self._generation = 0
        self._pipeline_generation = 0
        # odometry: one more pending scan absorbs a slow step of a sensor-rate stream without losing a scan
        self._slot = LatestSlot(ODOMETRY_QUEUE_DEPTH if self.values["mode"] == "odometry" else 1,
                                RELOCALIZE_QUEUE_DEPTH)
        self._sync = self._new_sync()
        self.outputs = messages.output_builder(self.values)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._outputs_pubs = {name: self.create_publisher(cls, f"~/{name}", 10)
                              for name, cls in messages.output_types(self.mode).items()}
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.tf_output = None
        self._static_sent = False
        if self.mode == "pair":
            self.inputs = [self._input("source/points", lambda m: self._on_pair_cloud(0, m)),
                           self._input("target/points", lambda m: self._on_pair_cloud(1, m))]
        else:
            self.inputs = [self._input("points", self._on_scan)]
            if self.values["frames.publish_tf"]:
                self.tf_output = TfOutput(self)
                if self.tf_output.backend == "none":
                    self.get_logger().warning("neither tf2_ros nor tf2_msgs is importable: odom -> base is not "
                                              "broadcast on /tf (scripts/build_tf2_msgs.sh builds tf2_msgs)")
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.relocalizer = Relocalizer(self, lambda msg: self._to_cloud(msg, "reference"),
                                       lambda job: self._slot.put(job, urgent=True),
                                       keyframe_fallback=self.mode == "odometry",
                                       timeout_s=lambda: self.values["relocalize.service_timeout"])
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(POLL_PERIOD_S, self._poll_inputs)
        self._worker = threading.Thread(target=self._work, name="registrar-worker", daemon=True)
        self._running = True
        self._worker.start()
        self.get_logger().info(f"registrar ready: mode={self.mode}, weights={self.weights}, "
                               f"device={registrar.device}")

    # ------------------------------------------------------------------ set-up helpers
    def _input(self, topic: str, callback: Any) -> CloudInput:
        return CloudInput(self, topic, callback, self.values["input.qos_reliability"],
                          self.values["input.silence_warning"])

    def _poll_inputs(self) -> None:
        for cloud_input in self.inputs:
            cloud_input.poll()

    def _new_sync(self) -> ApproximateTimeSynchronizer:
        return ApproximateTimeSynchronizer(self.values["input.sync_queue_size"], self.values["input.sync_slop"])

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        updates = {}
        for p in params:
            try:
                updates[p.name] = validate(p.name, p.value)
            except ParameterValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
        merged = {**self.values, **updates}
        try:
            config = pipeline_config(merged)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.values = merged
        self.pipeline.config = config  # read by the worker at its next job
        self.outputs.marker_min_overlap = merged["output.marker_min_overlap"]
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ executor thread
    def _to_cloud(self, msg: PointCloud2, what: str) -> Optional[Cloud]:
        """Convert and validate a message; None (counted, logged) when it is unusable."""
        received = time.monotonic_ns()
        self.stats.count(f"received_{what}")
        try:
            return cloud_from_msg(msg, self.values["input.min_points"], received)
        except Exception as err:  # noqa: BLE001 - any bad message is counted and skipped
            self._bad_message(f"bad {what} message: {err}")
            return None

    def _bad_message(self, reason: str) -> None:
        self.stats.count("bad_messages")
        self.stats.reason(False, reason)
        self.get_logger().warning(reason, throttle_duration_sec=LOG_THROTTLE_S)

    def _enqueue(self, source: Cloud, target: Optional[Cloud]) -> None:
        if self._slot.put(Job(source, target, self._generation)) is not None:
            self.stats.count("queue_drops")

    def _on_pair_cloud(self, index: int, msg: PointCloud2) -> None:
        cloud = self._to_cloud(msg, ("source", "target")[index])
        if cloud is None:
            return
        with self._lock:
            before = sum(self._sync.stats.dropped)
            try:
                emitted = self._sync.add(index, (cloud.stamp_ns, cloud))
            except ValueError as err:
                self._bad_message(f"cannot pair message: {err}")
                return
            dropped = sum(self._sync.stats.dropped) - before
        if dropped:
            self.stats.count("sync_drops", dropped)
        if index == 0:
            self.relocalizer.on_sweep(cloud)
        for source, target in emitted:
            self._enqueue(source, target)

    def _on_scan(self, msg: PointCloud2) -> None:
        cloud = self._to_cloud(msg, "points")
        if cloud is not None:
            self.relocalizer.on_sweep(cloud)
            self._enqueue(cloud, None)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self._generation += 1
            self._sync = self._new_sync()
            cleared = self._slot.clear()
        self.stats.count("resets")
        response.success = True
        response.message = f"cleared pairing queues{' and a pending job' if cleared else ''}" + \
            (" and the odometry state" if self.mode == "odometry" else "")
        self.get_logger().info(f"reset: {response.message}")
        return response

    def _publish_diagnostics(self) -> None:
        level, message, values = self.stats.values([("mode", self.mode), ("weights", self.weights)],
                                                   len(self._slot))
        values += self.relocalizer.stats.values()
        now = time.monotonic()
        for cloud_input in self.inputs:
            values += cloud_input.health.values(now)
            if cloud_input.health.warning:
                level, message = WARN, cloud_input.health.warning
        self.pub_diag.publish(messages.diagnostics_msg(
            self.get_clock().now().nanoseconds, f"{self.get_name()}: registration", level, message, values,
            hardware_id=self.get_fully_qualified_name()))

    # ------------------------------------------------------------------ worker thread
    def _work(self) -> None:
        while self._running:
            job = self._slot.take(timeout=0.2)
            if job is None:
                continue
            try:
                self._process(job)
            except Exception as err:  # noqa: BLE001 - the worker must survive anything
                self.stats.count("errors")
                self.get_logger().error(f"registration failed: {type(err).__name__}: {err}",
                                        throttle_duration_sec=LOG_THROTTLE_S)
            self._publish_diagnostics()

    def _apply_reset(self, generation: int) -> None:
        """Forget the odometry state and the outputs' path once per reset (``generation``)."""
        if self._pipeline_generation != generation:
            self.pipeline.reset()
            self.outputs.reset()
            self._pipeline_generation = generation

    def _process(self, job: Any) -> None:
        if isinstance(job, RelocalizeJob):
            if job.reference is None:  # against the keyframe: a reset asked for meanwhile applies first
                self._apply_reset(self._generation)
            self.relocalizer.process(job, self.pipeline, self.outputs.odom_frame, self.outputs.base_to_sensor,
                                     self.outputs.base_frame)
            return
        if job.generation != self._generation:
            return
        self._apply_reset(job.generation)
        record = (self.pipeline.register_pair(job.source, job.target) if job.target is not None
                  else self.pipeline.odometry_step(job.source))
        if job.generation != self._generation:  # reset while registering: drop the result
            return
        self.stats.record(record)
        if record.status in (INVALID, REJECTED):
            self.get_logger().warning(f"{record.status} at source stamp {record.source_stamp_ns} ns: "
                                      f"{record.reason}", throttle_duration_sec=LOG_THROTTLE_S)
        for name, msg in self.outputs.build(record):
            if name == "tf":
                if self.tf_output is not None:
                    self._send_static_sensor_tf(record.source_frame)
                    self.tf_output.send([msg])
            else:
                self._outputs_pubs[name].publish(msg)

    def _send_static_sensor_tf(self, cloud_frame: str) -> None:
        """Once: base_frame -> sensor_frame (base_to_sensor) on /tf_static when base_frame is set."""
        base = self.values["frames.base"]
        sensor = self.values["frames.sensor"] or cloud_frame
        if self._static_sent or not base or base == sensor:
            return
        self.tf_output.send_static(messages.static_transform_msg(
            self.get_clock().now().nanoseconds, base, sensor, pose_matrix(self.values["frames.base_to_sensor"])))
        self._static_sent = True

    def shutdown(self) -> None:
        """Stop the worker (waits for the current registration) and destroy the node."""
        self._running = False
        self._slot.close()
        self._worker.join(timeout=30.0)
        self.destroy_node()


def main(args: Optional[list[str]] = None) -> int:
    """Console entry point ``registrar``; returns 0 on shutdown, 2 on invalid parameters or weights."""
    reuse_freed_memory()
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = RegistrarNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError, OSError) as err:  # parameters, checkpoint, config
        print(f"registrar: {err}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.shutdown()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
