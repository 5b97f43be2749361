"""Ground-truth poses: /tf + /tf_static chains, pose topics, TUM and KITTI files.

A :class:`Trajectory` holds stamped 4x4 poses ``T_frame_child`` (maps child-frame points into
``frame``), sorted by stamp, and interpolates between samples (slerp + linear). A
:class:`TransformBuffer` keeps the edges of a tf tree (static and dynamic) and answers
``lookup(target, source, stamp)`` = ``T_target_source`` by chaining edges, like tf2's
``lookup_transform(target_frame, source_frame, time)``: no extrapolation beyond the samples of a
dynamic edge unless ``tolerance_ns`` allows clamping to the nearest sample.
"""
from __future__ import annotations

from collections import deque
from decimal import Decimal
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence, Union

import numpy as np

from msg_tools.bags import bag_info, read_messages
from msg_tools.errors import BagError, GroundTruthError
from msg_tools.transforms import (interpolate, invert, make_transform, matrix_to_quat, quat_to_matrix,
                                  transform_from_msg)

PathLike = Union[str, Path]
TF_TOPICS = ("/tf", "/tf_static")


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass
class Trajectory:
    """Poses ``T_frame_child`` at ``stamps_ns``: (K,) int64 strictly increasing, (K, 4, 4) float64."""

    stamps_ns: np.ndarray
    poses: np.ndarray
    frame_id: str = ""
    child_frame_id: str = ""

    def __post_init__(self) -> None:
        self.stamps_ns = np.asarray(self.stamps_ns, dtype=np.int64).reshape(-1)
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 4, 4)
        if self.stamps_ns.size != self.poses.shape[0]:
            raise GroundTruthError(f"{self.stamps_ns.size} stamps for {self.poses.shape[0]} poses")
        order = np.argsort(self.stamps_ns, kind="stable")
        self.stamps_ns, self.poses = self.stamps_ns[order], self.poses[order]
        if np.any(np.diff(self.stamps_ns) == 0):  # keep the last sample of a repeated stamp
            last = np.append(np.diff(self.stamps_ns) != 0, True)
            self.stamps_ns, self.poses = self.stamps_ns[last], self.poses[last]

    def __len__(self) -> int:
        return int(self.stamps_ns.size)

    def at(self, stamps_ns: Union[int, Sequence[int], np.ndarray], tolerance_ns: int = 0) -> np.ndarray:
        """Poses at ``stamps_ns``: (4, 4) for a scalar, (M, 4, 4) for M stamps.

        Interpolates between neighbours; a stamp outside [first, last] is clamped to the end sample
        when within ``tolerance_ns``, otherwise GroundTruthError.
        """
        scalar = np.ndim(stamps_ns) == 0
        query = np.atleast_1d(np.asarray(stamps_ns, dtype=np.int64))
        if len(self) == 0:
            raise GroundTruthError(f"no samples for {self.frame_id} <- {self.child_frame_id}")
        lo, hi = self.stamps_ns[0], self.stamps_ns[-1]
        outside = (query < lo - tolerance_ns) | (query > hi + tolerance_ns)
        if outside.any():
            bad = int(query[outside][0])
            raise GroundTruthError(
                f"stamp {bad} ns outside the samples of {self.frame_id or '?'} <- "
                f"{self.child_frame_id or '?'} [{lo}, {hi}] (tolerance {tolerance_ns} ns)")
        clamped = np.clip(query, lo, hi)
        right = np.clip(np.searchsorted(self.stamps_ns, clamped, side="left"), 0, len(self) - 1)
        left = np.maximum(right - 1, 0)
        exact = self.stamps_ns[right] == clamped
        left = np.where(exact, right, left)
        t0, t1 = self.stamps_ns[left], self.stamps_ns[right]
        span = np.where(t1 > t0, t1 - t0, 1)
        alpha = np.where(exact, 0.0, (clamped - t0) / span)
        out = interpolate(self.poses[left], self.poses[right], alpha)
        return out[0] if scalar else out


@dataclass
class TransformBuffer:
    """tf tree: static edges ``(parent, child) -> T_parent_child`` and dynamic edges (Trajectories)."""

    static: dict = field(default_factory=dict)
    dynamic: dict = field(default_factory=dict)

    def add_samples(self, parent: str, child: str, stamps_ns: np.ndarray, poses: np.ndarray,
                    static: bool = False) -> None:
        """Add samples ``T_parent_child`` (K, 4, 4) at (K,) stamps; static edges keep the last one."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        key = (parent, child)
        if static:
            self.static[key] = poses[-1]
            return
        if key in self.dynamic:
            old = self.dynamic[key]
            stamps_ns = np.concatenate([old.stamps_ns, stamps_ns])
            poses = np.concatenate([old.poses, poses])
        self.dynamic[key] = Trajectory(stamps_ns, poses, parent, child)

    @classmethod
    def from_messages(cls, items: Iterable[tuple[str, Any]]) -> "TransformBuffer":
        """Build from ``(topic, TFMessage)`` pairs; topic '/tf_static' marks static transforms."""
        samples: dict = {}
        for topic, msg in items:
            static = topic.endswith("tf_static")
            for ts in msg.transforms:
                key = (ts.header.frame_id.lstrip("/"), ts.child_frame_id.lstrip("/"), static)
                samples.setdefault(key, ([], []))
                samples[key][0].append(_stamp_ns(ts.header.stamp))
                samples[key][1].append(transform_from_msg(ts.transform))
        buffer = cls()
        for (parent, child, static), (stamps, poses) in samples.items():
            buffer.add_samples(parent, child, np.array(stamps, dtype=np.int64), np.stack(poses), static)
        return buffer

    @classmethod
    def from_bag(cls, path: PathLike, topics: Sequence[str] = TF_TOPICS) -> "TransformBuffer":
        """Read the tf topics present among ``topics`` (BagError if none is in the bag)."""
        present = [t for t in topics if t in bag_info(path).topics]
        if not present:
            raise BagError(f"{path}: none of the tf topics {list(topics)} in bag; "
                           f"topics present: {sorted(bag_info(path).topics)}")
        return cls.from_messages((topic, msg) for topic, _, msg in read_messages(path, present))

    def frames(self) -> set:
        return {f for key in list(self.static) + list(self.dynamic) for f in key}

    def _path(self, target: str, source: str) -> list[tuple[str, str, bool]]:
        """Edges from ``source`` to ``target``: (parent, child, forward) with forward = child->parent step."""
        neighbours: dict = {}
        for parent, child in list(self.static) + list(self.dynamic):
            neighbours.setdefault(child, []).append((parent, (parent, child, True)))
            neighbours.setdefault(parent, []).append((child, (parent, child, False)))
        for frame in (target, source):
            if frame not in neighbours:
                raise GroundTruthError(f"frame {frame!r} unknown; frames: {sorted(self.frames())}")
        previous: dict = {source: None}
        queue = deque([source])
        while queue:
            frame = queue.popleft()
            if frame == target:
                break
            for nxt, edge in sorted(neighbours[frame]):
                if nxt not in previous:
                    previous[nxt] = (frame, edge)
                    queue.append(nxt)
        if target not in previous:
            raise GroundTruthError(f"no transform chain between {target!r} and {source!r}")
        edges = []
        frame = target
        while previous[frame] is not None:
            frame, edge = previous[frame]
            edges.append(edge)
        return edges[::-1]

    def lookup(self, target: str, source: str, stamps_ns: Union[int, Sequence[int], np.ndarray],
               tolerance_ns: int = 0) -> np.ndarray:
        """``T_target_source`` at ``stamps_ns``: (4, 4) for a scalar, (M, 4, 4) for M stamps."""
        scalar = np.ndim(stamps_ns) == 0
        query = np.atleast_1d(np.asarray(stamps_ns, dtype=np.int64))
        total = np.broadcast_to(np.eye(4), (query.size, 4, 4)).copy()
        target, source = target.lstrip("/"), source.lstrip("/")
        if target != source:
            for parent, child, forward in self._path(target, source):
                key = (parent, child)
                if key in self.static:
                    edge = np.broadcast_to(self.static[key], (query.size, 4, 4))
                else:
                    edge = self.dynamic[key].at(query, tolerance_ns)
                step = edge if forward else invert(edge)  # forward: child -> parent
                total = step @ total
        return total[0] if scalar else total


def _pose_of(msg: Any) -> tuple[np.ndarray, str]:
    """(4x4, child frame) of a PoseStamped, TransformStamped, Odometry or PoseWithCovarianceStamped."""
    if hasattr(msg, "transform"):
        return transform_from_msg(msg.transform), msg.child_frame_id
    pose = msg.pose
    if hasattr(pose, "pose"):  # Odometry, PoseWithCovarianceStamped
        pose = pose.pose
    return transform_from_msg(pose), getattr(msg, "child_frame_id", "")


def trajectory_from_messages(msgs: Iterable[Any]) -> Trajectory:
    """Trajectory from pose-like messages, stamped by their header (frame ids of the first one)."""
    stamps, poses, frame, child = [], [], "", ""
    for msg in msgs:
        pose, child_id = _pose_of(msg)
        if not stamps:
            frame, child = msg.header.frame_id, child_id
        stamps.append(_stamp_ns(msg.header.stamp))
        poses.append(pose)
    if not stamps:
        raise GroundTruthError("no pose messages")
    return Trajectory(np.array(stamps), np.stack(poses), frame, child)


def trajectory_from_topic(path: PathLike, topic: str) -> Trajectory:
    """Trajectory of a PoseStamped / TransformStamped / Odometry / PoseWithCovarianceStamped topic."""
    try:
        return trajectory_from_messages(msg for _, _, msg in read_messages(path, [topic]))
    except GroundTruthError:
        raise GroundTruthError(f"{path}: topic {topic} has no messages") from None
    except AttributeError as err:
        raise GroundTruthError(f"{path}: topic {topic} does not carry poses ({err})") from None


def _load_table(path: PathLike, columns: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(K, columns) float64 table of a whitespace text file ('#' comments, blank lines skipped) and
    column 0 as exact integer nanoseconds (for stamps written in seconds)."""
    p = Path(path)
    if not p.is_file():
        raise GroundTruthError(f"{what} file not found: {p}")
    rows = []
    for number, line in enumerate(p.read_text().splitlines(), start=1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        if len(words) != columns:
            raise GroundTruthError(f"{p}:{number}: {what} lines need {columns} numbers, found {len(words)}")
        rows.append((number, words))
    if not rows:
        raise GroundTruthError(f"{p}: empty {what} file")
    try:
        table = np.array([words for _, words in rows], dtype=np.float64)
        first_ns = np.array([int(Decimal(words[0]) * 1_000_000_000) for _, words in rows], dtype=np.int64)
    except (ValueError, ArithmeticError) as err:
        raise GroundTruthError(f"{p}: not a {what} file ({err})") from None
    if not np.isfinite(table).all():
        raise GroundTruthError(f"{p}: non-finite values in {what} file")
    return table, first_ns


def read_tum(path: PathLike) -> Trajectory:
    """TUM file: 'timestamp_s tx ty tz qx qy qz qw' per line ('#' comments)."""
    t, stamps = _load_table(path, 8, "TUM")
    return Trajectory(stamps, make_transform(quat_to_matrix(t[:, 4:8]), t[:, 1:4]))


def read_kitti(path: PathLike, times: Union[None, PathLike, Sequence[float], np.ndarray] = None,
               period_ns: int = 100_000_000) -> Trajectory:
    """KITTI poses file: 12 numbers per line (3x4 row-major, camera-0 of frame i in frame 0).

    ``times``: a KITTI ``times.txt`` path or per-pose seconds; None stamps pose i at ``i * period_ns``.
    """
    t, _ = _load_table(path, 12, "KITTI")
    poses = np.zeros((t.shape[0], 4, 4))
    poses[:, :3, :] = t.reshape(-1, 3, 4)
    poses[:, 3, 3] = 1.0
    if times is None:
        stamps = np.arange(t.shape[0], dtype=np.int64) * int(period_ns)
    elif isinstance(times, (str, Path)):
        stamps = _load_table(times, 1, "times")[1]
    else:
        stamps = np.round(np.asarray(times, dtype=np.float64).reshape(-1) * 1e9).astype(np.int64)
    if stamps.size != t.shape[0]:
        raise GroundTruthError(f"{path}: {t.shape[0]} poses but {stamps.size} times")
    return Trajectory(stamps, poses)


def write_tum(path: PathLike, trajectory: Trajectory) -> None:
    """Write ``trajectory`` as a TUM file (seconds with ns precision, quaternion x y z w)."""
    q = matrix_to_quat(trajectory.poses)
    values = np.column_stack([trajectory.poses[:, :3, 3], q])
    lines = [f"{s // 1_000_000_000}.{s % 1_000_000_000:09d} " + " ".join(f"{v:.17g}" for v in row)
             for s, row in zip(trajectory.stamps_ns.tolist(), values)]
    Path(path).write_text("# timestamp tx ty tz qx qy qz qw\n" + "\n".join(lines) + "\n")


def write_kitti(path: PathLike, trajectory: Trajectory) -> None:
    """Write ``trajectory`` as a KITTI poses file (12 numbers per line)."""
    np.savetxt(path, trajectory.poses[:, :3, :].reshape(-1, 12), fmt="%.17g")
