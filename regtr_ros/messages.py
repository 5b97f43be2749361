"""Message conversion: PointCloud2 -> :class:`regtr_core.inference.records.Cloud` (the node's inputs, :func:`cloud_from_msg`)
and RegistrationRecord -> rclpy messages (the node's outputs; also written by ``regtr-replay --offline``).

Topic layouts (docs/NODE.md):

* ``transform``: TransformStamped, stamp = source stamp, frame = target frame, child = source frame.
* ``pose``: PoseWithCovarianceStamped, same stamp/frame; covariance (x y z rx ry rz) row-major,
  target frame (docs/COVARIANCE.md); infinite variances are written as ``UNKNOWN_VARIANCE``.
* ``correspondences``: two PointCloud2 per pair, one per direction: float32 x y z (keypoint), corr_x
  corr_y corr_z (its predicted position in the other cloud), overlap, uint8 direction (0 =
  source->target, in the source frame at the source stamp; 1 = target->source, target frame and stamp).
* ``overlap``: PointCloud2 of the source keypoints with float32 x y z overlap (source frame).
* ``markers``: MarkerArray with one LINE_LIST in the target frame, both directions drawn in the
  target frame, lines of keypoints with overlap > ``min_overlap``, per-vertex colour red (0) -> green (1).
* ``odometry`` / ``path`` / tf: odom -> base.
* ``relocalize/pose``: PoseWithCovarianceStamped of an accepted relocalisation (:func:`relocalization_msg`).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Iterable, Optional, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from msg_tools.pointcloud2 import FLOAT32, UINT8, create_cloud, point_fields, read_xyz
from regtr_core.errors import RegistrationInputError
from regtr_core.inference.odometry import in_base_frame
from regtr_core.inference.records import Cloud, RegistrationRecord

UNKNOWN_VARIANCE = 1e6
CORRESPONDENCE_FIELDS = [("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32), ("corr_x", FLOAT32),
                         ("corr_y", FLOAT32), ("corr_z", FLOAT32), ("overlap", FLOAT32), ("direction", UINT8)]
OVERLAP_FIELDS = [("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32), ("overlap", FLOAT32)]
SOURCE_TO_TARGET, TARGET_TO_SOURCE = 0, 1


def stamp_to_ns(stamp: Any) -> int:
    """builtin_interfaces/Time (rclpy or rosbags) -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def cloud_from_msg(msg: Any, min_points: int = 1, received_ns: Optional[int] = None) -> Cloud:
    """A PointCloud2 (rclpy or rosbags message) -> :class:`Cloud` of its finite points (N, 3) float32, in the
    message's header frame.

    Raises ValueError (``msg_tools.errors.PointCloudFormatError`` for malformed messages,
    RegistrationInputError for fewer than ``min_points`` finite points or a missing header)."""
    xyz = read_xyz(msg, skip_nans=True)
    if xyz.shape[0] < min_points:
        raise RegistrationInputError(f"{xyz.shape[0]} finite points (< min_points {min_points})")
    try:
        return Cloud(xyz, stamp_to_ns(msg.header.stamp), str(msg.header.frame_id), received_ns)
    except AttributeError as err:
        raise RegistrationInputError(f"message has no header stamp / frame: {err}") from err


def record_stamp_ns(msg: Any) -> int:
    """Bag record time used for every output: the header stamp (MarkerArray: its first marker's; 0 if none)."""
    if hasattr(msg, "header"):
        return stamp_to_ns(msg.header.stamp)
    markers = getattr(msg, "markers", None)
    return stamp_to_ns(markers[0].header.stamp) if markers else 0


def ns_to_stamp(ns: int) -> Any:
    """Integer nanoseconds -> builtin_interfaces.msg.Time."""
    from builtin_interfaces.msg import Time

    return Time(sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000)


def header(stamp_ns: int, frame_id: str) -> Any:
    """std_msgs.msg.Header."""
    from std_msgs.msg import Header

    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def _transform(pose: np.ndarray) -> Any:
    from geometry_msgs.msg import Quaternion, Transform, Vector3

    qx, qy, qz, qw = Rotation.from_matrix(pose[:3, :3]).as_quat()
    x, y, z = (float(v) for v in pose[:3, 3])
    return Transform(translation=Vector3(x=x, y=y, z=z),
                     rotation=Quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw)))


def _pose(pose: np.ndarray) -> Any:
    from geometry_msgs.msg import Point, Pose

    tf = _transform(pose)
    t = tf.translation
    return Pose(position=Point(x=t.x, y=t.y, z=t.z), orientation=tf.rotation)


def pose_from_msg(msg: Any) -> np.ndarray:
    """geometry_msgs Transform or Pose (rclpy or rosbags) -> (4,4) float64."""
    if hasattr(msg, "translation"):
        t, q = msg.translation, msg.rotation
    else:
        t, q = msg.position, msg.orientation
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    out[:3, 3] = [t.x, t.y, t.z]
    return out


def covariance_list(cov: np.ndarray) -> list[float]:
    """(6,6) -> 36 floats row-major, non-finite entries -> UNKNOWN_VARIANCE on the diagonal, 0 elsewhere."""
    cov = np.array(cov, dtype=np.float64)
    bad = ~np.isfinite(cov)
    cov[bad] = 0.0
    diag = np.diag_indices(6)
    cov[diag] = np.where(bad[diag], UNKNOWN_VARIANCE, np.minimum(cov[diag], UNKNOWN_VARIANCE))
    return [float(v) for v in cov.reshape(-1)]


def transform_msg(record: RegistrationRecord) -> Any:
    """geometry_msgs.msg.TransformStamped of an accepted record (target frame <- source frame)."""
    from geometry_msgs.msg import TransformStamped

    return TransformStamped(header=header(record.source_stamp_ns, record.target_frame),
                            child_frame_id=record.source_frame, transform=_transform(record.pose))


def pose_msg(record: RegistrationRecord) -> Any:
    """geometry_msgs.msg.PoseWithCovarianceStamped: pose of the source frame in the target frame."""
    from geometry_msgs.msg import PoseWithCovariance, PoseWithCovarianceStamped

    return PoseWithCovarianceStamped(
        header=header(record.source_stamp_ns, record.target_frame),
        pose=PoseWithCovariance(pose=_pose(record.pose), covariance=covariance_list(record.covariance)))


def _overlap(values: Any) -> np.ndarray:
    return np.clip(np.asarray(values, dtype=np.float32).reshape(-1), 0.0, 1.0)


def correspondence_msgs(record: RegistrationRecord) -> list[Any]:
    """Two sensor_msgs.msg.PointCloud2 (direction 0 in the source frame, 1 in the target frame)."""
    res = record.result
    fields, _ = point_fields(CORRESPONDENCE_FIELDS)
    out = []
    for direction, kp, corr, ov, stamp, frame in (
            (SOURCE_TO_TARGET, res.src_keypoints, res.src_corr, res.src_overlap,
             record.source_stamp_ns, record.source_frame),
            (TARGET_TO_SOURCE, res.tgt_keypoints, res.tgt_corr, res.tgt_overlap,
             record.target_stamp_ns, record.target_frame)):
        kp, corr, ov = np.asarray(kp, np.float32), np.asarray(corr, np.float32), _overlap(ov)
        table = np.concatenate([kp, corr, ov[:, None], np.full((kp.shape[0], 1), direction, np.float32)], 1)
        out.append(create_cloud(header(stamp, frame), fields, table))
    return out


def overlap_msg(record: RegistrationRecord) -> Any:
    """sensor_msgs.msg.PointCloud2 of the source keypoints with their overlap (source frame)."""
    res = record.result
    fields, _ = point_fields(OVERLAP_FIELDS)
    table = np.concatenate([np.asarray(res.src_keypoints, np.float32), _overlap(res.src_overlap)[:, None]], 1)
    return create_cloud(header(record.source_stamp_ns, record.source_frame), fields, table)


def marker_msg(record: RegistrationRecord, min_overlap: float, line_width: float | None = None) -> Any:
    """visualization_msgs.msg.MarkerArray: one LINE_LIST (target frame) keypoint -> predicted position
    for keypoints with overlap > ``min_overlap``; width defaults to 1/4 of the keypoint spacing."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    res, pose = record.result, record.pose
    rot, t = pose[:3, :3], pose[:3, 3]
    src_kp = np.asarray(res.src_keypoints, np.float64) @ rot.T + t        # into the target frame
    tgt_corr = np.asarray(res.tgt_corr, np.float64) @ rot.T + t
    starts = np.concatenate([src_kp, np.asarray(res.tgt_keypoints, np.float64)])
    ends = np.concatenate([np.asarray(res.src_corr, np.float64), tgt_corr])
    ov = np.concatenate([_overlap(res.src_overlap), _overlap(res.tgt_overlap)])
    keep = ov > min_overlap
    verts = np.stack([starts[keep], ends[keep]], 1).reshape(-1, 3)
    vert_ov = np.repeat(ov[keep], 2)
    if line_width is None:
        scale = record.detail.residual_scale if record.detail is not None else 0.0
        line_width = 0.25 * scale if scale > 0 else 0.01
    marker = Marker(header=header(record.source_stamp_ns, record.target_frame), ns="correspondences", id=0,
                    type=Marker.LINE_LIST, action=Marker.ADD)
    marker.pose.orientation.w = 1.0
    marker.scale.x = float(line_width)
    marker.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    marker.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in verts.tolist()]
    marker.colors = [ColorRGBA(r=float(1.0 - o), g=float(o), b=0.0, a=1.0) for o in vert_ov.tolist()]
    return MarkerArray(markers=[marker])


def relocalization_msg(record: RegistrationRecord, odom_frame: str,
                       base_to_sensor: Optional[np.ndarray] = None) -> Any:
    """geometry_msgs.msg.PoseWithCovarianceStamped of an accepted relocalisation record
    (:mod:`regtr_core.inference.relocalization`), stamped with the sweep's stamp. Against a reference cloud
    (``record.odometry`` None): :func:`pose_msg`, the sweep's sensor frame in the reference cloud's frame. Against
    the odometry keyframe: the pose of the base in ``odom_frame``, as ``~/odometry`` gives it (``base_to_sensor``
    (4, 4) ``T_base_sensor``, None = the base is the sensor; :func:`regtr_core.inference.odometry.in_base_frame`)."""
    from geometry_msgs.msg import PoseWithCovariance, PoseWithCovarianceStamped

    state = record.odometry
    if state is None:
        return pose_msg(record)
    if base_to_sensor is not None:
        state = in_base_frame(state, base_to_sensor)
    return PoseWithCovarianceStamped(header=header(state.stamp_ns, odom_frame), pose=PoseWithCovariance(
        pose=_pose(state.pose), covariance=covariance_list(state.covariance)))


def odometry_msg(record: RegistrationRecord, odom_frame: str, base_frame: str) -> Any:
    """nav_msgs.msg.Odometry of the record's odometry state (pose in odom, twist in base)."""
    from geometry_msgs.msg import PoseWithCovariance, Twist, TwistWithCovariance, Vector3
    from nav_msgs.msg import Odometry

    state = record.odometry
    v = [float(x) for x in state.twist]
    return Odometry(header=header(state.stamp_ns, odom_frame), child_frame_id=base_frame,
                    pose=PoseWithCovariance(pose=_pose(state.pose), covariance=covariance_list(state.covariance)),
                    twist=TwistWithCovariance(twist=Twist(linear=Vector3(x=v[0], y=v[1], z=v[2]),
                                                          angular=Vector3(x=v[3], y=v[4], z=v[5]))))


def pose_stamped(record: RegistrationRecord, odom_frame: str) -> Any:
    """geometry_msgs.msg.PoseStamped of the odometry pose (a Path entry)."""
    from geometry_msgs.msg import PoseStamped

    return PoseStamped(header=header(record.odometry.stamp_ns, odom_frame), pose=_pose(record.odometry.pose))


def path_msg(poses: Sequence[Any], odom_frame: str) -> Any:
    """nav_msgs.msg.Path of PoseStamped entries, stamped with the newest one."""
    from nav_msgs.msg import Path

    stamp = poses[-1].header.stamp if poses else ns_to_stamp(0)
    msg = Path(poses=list(poses))
    msg.header.frame_id, msg.header.stamp = odom_frame, stamp
    return msg


def odom_tf_msg(record: RegistrationRecord, odom_frame: str, base_frame: str) -> Any:
    """geometry_msgs.msg.TransformStamped odom -> base of the odometry state."""
    from geometry_msgs.msg import TransformStamped

    state = record.odometry
    return TransformStamped(header=header(state.stamp_ns, odom_frame), child_frame_id=base_frame,
                            transform=_transform(state.pose))


def static_transform_msg(stamp_ns: int, parent: str, child: str, pose: np.ndarray) -> Any:
    """geometry_msgs.msg.TransformStamped parent -> child of a (4, 4) pose (child pose in parent)."""
    from geometry_msgs.msg import TransformStamped

    return TransformStamped(header=header(stamp_ns, parent), child_frame_id=child, transform=_transform(pose))


def diagnostics_msg(stamp_ns: int, name: str, level: int, message: str,
                    values: Iterable[tuple[str, Any]], hardware_id: str = "") -> Any:
    """diagnostic_msgs.msg.DiagnosticArray with one status (level: 0 OK, 1 WARN, 2 ERROR)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    status = DiagnosticStatus(level=bytes([level]), name=name, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=str(k), value=str(v)) for k, v in values])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def output_types(mode: str) -> dict[str, type]:
    """The node's outputs in ``mode`` (names relative to ``~/``, as :class:`OutputBuilder` yields them) -> class."""
    from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from sensor_msgs.msg import PointCloud2
    from visualization_msgs.msg import MarkerArray

    out = {"transform": TransformStamped, "pose": PoseWithCovarianceStamped, "correspondences": PointCloud2,
           "overlap": PointCloud2, "markers": MarkerArray}
    if mode == "odometry":
        out.update(odometry=Odometry, path=PathMsg)
    return out


def output_builder(values: dict[str, Any]) -> "OutputBuilder":
    """The :class:`OutputBuilder` of a node parameter mapping (odom_frame, base_frame, base_to_sensor,
    marker_min_overlap)."""
    from regtr_ros.parameters import pose_matrix

    base_to_sensor = pose_matrix(values["frames.base_to_sensor"]) if values["frames.base"] else None
    return OutputBuilder(values["frames.odom"], values["frames.base"], values["output.marker_min_overlap"],
                         base_to_sensor=base_to_sensor)


class OutputBuilder:
    """All messages the node publishes for one record, as ``(name, message)`` with ``name`` one of
    "transform", "pose" (accepted records), "correspondences", "overlap", "markers" (accepted records
    with a network result: local-map odometry steps that did not need the network have none) and "odometry",
    "path", "tf" (odometry records). Holds the Path (last ``path_max_poses`` poses) and the base
    frame (``base_frame`` or, when empty, the frame of the first scan after a reset). With
    ``base_to_sensor`` (4, 4) ``T_base_sensor`` the odometry outputs are of the base
    (:func:`regtr_core.inference.odometry.in_base_frame`); the pair outputs stay in the sensor frames."""

    def __init__(self, odom_frame: str = "odom", base_frame: str = "", marker_min_overlap: float = 0.5,
                 path_max_poses: int = 10000, base_to_sensor: Optional[np.ndarray] = None) -> None:
        import collections

        self.odom_frame, self.base_frame_param = odom_frame, base_frame
        self.base_to_sensor = None if base_to_sensor is None or np.allclose(base_to_sensor, np.eye(4)) \
            else np.asarray(base_to_sensor, dtype=np.float64)
        self.marker_min_overlap = marker_min_overlap
        self._path: collections.deque = collections.deque(maxlen=path_max_poses)
        self.reset()

    def reset(self) -> None:
        """Forget the path and the base frame picked from the first scan."""
        self._path.clear()
        self.base_frame = self.base_frame_param

    def build(self, record: RegistrationRecord) -> list[tuple[str, Any]]:
        out: list[tuple[str, Any]] = []
        if record.accepted:
            out += [("transform", transform_msg(record)), ("pose", pose_msg(record))]
        if record.accepted and record.result is not None:  # local-map steps without the network have none
            out += [("correspondences", m) for m in correspondence_msgs(record)]
            out += [("overlap", overlap_msg(record)),
                    ("markers", marker_msg(record, self.marker_min_overlap))]
        if record.odometry is not None:
            if not self.base_frame:
                self.base_frame = record.source_frame
            if self.base_to_sensor is not None:
                record = dataclasses.replace(record, odometry=in_base_frame(record.odometry, self.base_to_sensor))
            self._path.append(pose_stamped(record, self.odom_frame))
            out += [("odometry", odometry_msg(record, self.odom_frame, self.base_frame)),
                    ("path", path_msg(self._path, self.odom_frame)),
                    ("tf", odom_tf_msg(record, self.odom_frame, self.base_frame))]
        return out
