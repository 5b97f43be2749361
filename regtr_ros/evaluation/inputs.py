"""Evaluation inputs from a bag: clouds (pairs or scans), ground truth, and recorded node outputs.

Clouds become :class:`regtr_core.inference.records.Cloud` (header stamp, frame, xyz (N, 3) float32 in the
cloud's frame); pairs are formed exactly as the node / ``regtr-replay`` forms them.

Ground truth (one of three sources):

* ``tf``: the bag's /tf + /tf_static. Pair mode: ``T_tgt_src = T_F_tgt(t_tgt)^-1 T_F_src(t_src)`` with
  F = ``fixed_frame`` (default: the root of the tf tree); odometry: ``T_F_scan(t)``.
* ``topic``: a pose topic (PoseStamped / TransformStamped / Odometry / PoseWithCovarianceStamped).
  Pair mode: the pose at the source stamp is ``T_tgt_src`` (frame_id = target frame, child = source
  frame, as in bags/3dmatch_demo; inverted if the frames are the other way round); odometry: the
  sensor trajectory ``T_F_scan``.
* ``file``: a TUM (8 columns) or KITTI (12 columns, stamped by the scans in order) sensor trajectory;
  pair mode uses ``P(t_tgt)^-1 P(t_src)`` (both clouds from the same sensor).

Odometry ground truth is returned relative to the first scan (``G_0^-1 G_k``, the node's odom frame).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional, Sequence

import numpy as np

from msg_tools.bags import bag_info, read_messages
from msg_tools.errors import BagError, GroundTruthError
from msg_tools.ground_truth import TransformBuffer, Trajectory, read_kitti, read_tum, trajectory_from_topic
from msg_tools.transforms import invert
from regtr_ros.messages import pose_from_msg, stamp_to_ns
from regtr_core.inference.records import Cloud

GT_SOURCES = ("tf", "topic", "file")


class EvaluationInputError(ValueError):
    """The bag lacks the requested topics or ground truth, or the options do not fit together."""


@dataclass(frozen=True)
class GroundTruthSpec:
    """Where ground truth comes from: ``source`` in GT_SOURCES (or None = no GT), ``topic`` / ``path``,
    ``fixed_frame`` (tf only; None = the tf tree's root), ``tolerance_ns`` (clamping at the ends)."""

    source: Optional[str] = None
    topic: str = ""
    path: Optional[Path] = None
    fixed_frame: Optional[str] = None
    tolerance_ns: int = 0


def require_topics(bag: Path, topics: Sequence[str]) -> dict:
    """Topic table of ``bag``; EvaluationInputError naming the missing ones and those present."""
    try:
        present = bag_info(bag).topics
    except BagError as exc:
        raise EvaluationInputError(str(exc)) from exc
    missing = [t for t in topics if t not in present]
    if missing:
        raise EvaluationInputError(f"{bag}: topic(s) {missing} not in the bag; topics present: {sorted(present)}")
    empty = [t for t in topics if present[t].count == 0]
    if empty:
        raise EvaluationInputError(f"{bag}: topic(s) {empty} have no messages")
    return present


def count_messages(bag: Path, topic: str) -> int:
    """Number of messages on ``topic`` (for progress bars)."""
    return int(require_topics(bag, [topic])[topic].count)


def iter_jobs(bag: Path, topics: Sequence[str], values: dict) -> Iterator[tuple[Cloud, Optional[Cloud]]]:
    """The node's jobs over the bag, formed by ``regtr-replay``'s code (``jobs_of``: the node's message
    conversion and approximate-time pairing with ``values['input.sync_slop']`` / ``['input.sync_queue_size']``):
    (source, target) in pair mode (``topics`` = [source, target]), (scan, None) in odometry mode
    (``topics`` = [scans]). Messages the node would drop (too few points, malformed) are skipped."""
    from regtr_ros.bag_replay import jobs_of

    require_topics(bag, topics)
    index = {t: i for i, t in enumerate(topics)}
    events = ((index[topic], msg) for topic, _, msg in read_messages(bag, list(topics)))
    for _, jobs in jobs_of(events, values):
        yield from jobs


# ------------------------------------------------------------------------------------ ground truth
def _tf_root(buffer: TransformBuffer) -> str:
    edges = list(buffer.static) + list(buffer.dynamic)
    children = {c for _, c in edges}
    roots = sorted({p for p, _ in edges} - children)
    if len(roots) != 1:
        raise EvaluationInputError(f"cannot choose the tf fixed frame (roots {roots}); pass --fixed-frame")
    return roots[0]


def _file_trajectory(path: Path, scan_stamps_ns: Optional[np.ndarray]) -> Trajectory:
    path = Path(path)
    if not path.is_file():
        raise EvaluationInputError(f"ground-truth file not found: {path}")
    first = next((ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")), "")
    if len(first.split()) == 12:
        if scan_stamps_ns is None:
            raise EvaluationInputError("a KITTI ground-truth file needs the scans' stamps (odometry mode)")
        traj = read_kitti(path)
        if len(traj) != len(scan_stamps_ns):
            raise EvaluationInputError(f"{path}: {len(traj)} KITTI poses for {len(scan_stamps_ns)} scans")
        return Trajectory(scan_stamps_ns, traj.poses)
    return read_tum(path)


class GroundTruth:
    """Ground-truth lookups for one bag (see module docstring)."""

    def __init__(self, bag: Path, spec: GroundTruthSpec) -> None:
        if spec.source not in GT_SOURCES:
            raise EvaluationInputError(f"ground-truth source must be one of {GT_SOURCES}, got {spec.source!r}")
        self.bag, self.spec = Path(bag), spec
        self._buffer: Optional[TransformBuffer] = None
        self._topic: Optional[Trajectory] = None
        try:
            if spec.source == "tf":
                self._buffer = TransformBuffer.from_bag(bag)
                self.fixed_frame = spec.fixed_frame or _tf_root(self._buffer)
            elif spec.source == "topic":
                require_topics(self.bag, [spec.topic])
                self._topic = trajectory_from_topic(bag, spec.topic)
        except (BagError, GroundTruthError) as exc:
            raise EvaluationInputError(f"ground truth: {exc}") from exc

    def _sensor_poses(self, frame: str, stamps_ns: np.ndarray, all_stamps: Optional[np.ndarray]) -> np.ndarray:
        tol = self.spec.tolerance_ns
        if self._buffer is not None:
            return self._buffer.lookup(self.fixed_frame, frame, stamps_ns, tol)
        if self._topic is not None:
            return self._topic.at(stamps_ns, tol)
        return _file_trajectory(self.spec.path, all_stamps).at(stamps_ns, tol)

    def pair_poses(self, pairs: Sequence[tuple[Cloud, Cloud]]) -> np.ndarray:
        """(P, 4, 4) ``T_tgt_src`` for (source, target) clouds."""
        try:
            if self._topic is not None:
                poses = self._topic.at(np.array([s.stamp_ns for s, _ in pairs]), self.spec.tolerance_ns)
                src_frame, tgt_frame = pairs[0][0].frame_id, pairs[0][1].frame_id
                frame, child = self._topic.frame_id.lstrip("/"), self._topic.child_frame_id.lstrip("/")
                if (frame, child) == (src_frame, tgt_frame) and src_frame != tgt_frame:
                    poses = invert(poses)
                return poses
            out = []
            for src, tgt in pairs:
                p_src = self._sensor_poses(src.frame_id, np.array([src.stamp_ns]), None)[0]
                p_tgt = self._sensor_poses(tgt.frame_id, np.array([tgt.stamp_ns]), None)[0]
                out.append(invert(p_tgt) @ p_src)
            return np.stack(out)
        except GroundTruthError as exc:
            raise EvaluationInputError(f"ground truth: {exc}") from exc

    def trajectory(self, frame: str, stamps_ns: np.ndarray) -> np.ndarray:
        """(K, 4, 4) sensor poses at the scan stamps, relative to the first scan."""
        try:
            poses = self._sensor_poses(frame, np.asarray(stamps_ns, dtype=np.int64), np.asarray(stamps_ns))
        except GroundTruthError as exc:
            raise EvaluationInputError(f"ground truth: {exc}") from exc
        return invert(poses[0]) @ poses


# ------------------------------------------------------------------------------- recorded outputs
@dataclass
class RecordedResult:
    """A result the node published: header stamp (ns), bag record time (ns), pose (4, 4), frames."""

    stamp_ns: int
    record_ns: int
    pose: np.ndarray
    frame_id: str
    child_frame_id: str


def read_results(bag: Path, topic: str) -> list[RecordedResult]:
    """Results of a TransformStamped / PoseWithCovarianceStamped / Odometry topic of a recorded bag."""
    require_topics(bag, [topic])
    out = []
    for _, record_ns, msg in read_messages(bag, [topic]):
        body = msg.transform if hasattr(msg, "transform") else msg.pose
        body = getattr(body, "pose", body)  # PoseWithCovariance / Odometry wrap the Pose once more
        out.append(RecordedResult(stamp_to_ns(msg.header.stamp), record_ns, pose_from_msg(body),
                                  msg.header.frame_id, getattr(msg, "child_frame_id", "")))
    return out
