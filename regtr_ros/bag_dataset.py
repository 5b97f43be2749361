"""Training / fine-tuning pairs from a rosbag2 recording with ground truth (via ``msg_tools``): the dataset
``"bag"`` of :func:`regtr_core.training.datasets.build_dataset`, registered when this module is imported (it lives
here, in the layer that reads ROS data, so that ``regtr_core`` never imports ``msg_tools``).

Two layouts:

* **sequence** (``cloud_topic``): scans of one sensor; pairs are scans ``(i, i + k)`` for ``k`` in
  ``offsets``, every ``stride``-th i, optionally filtered by the sensor displacement. The sensor pose
  ``T_world_sensor`` at each scan stamp comes from ``gt``:
  ``{"tf": WORLD_FRAME}`` (the bag's /tf + /tf_static, sensor frame = the cloud's ``frame_id``),
  ``{"topic": POSE_TOPIC}`` (PoseStamped / Odometry / TransformStamped of the sensor) or
  ``{"file": PATH, "format": "tum" | "kitti"}`` (a poses file; KITTI needs ``times`` or 10 Hz stamps).
* **pairs** (``src_topic``, ``tgt_topic``, ``gt_topic``): the k-th messages of the three topics form
  pair k, the TransformStamped maps source into target (the layout ``msg_tools.record`` writes).

Clouds are read once at construction (``msg_tools.pointcloud2.read_xyz``, NaNs dropped). Items are
pair samples (see :mod:`regtr_core.training.datasets.transforms`); ``augment`` applies the paper augmentation.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import torch

from regtr_core.training.datasets import register_dataset
from regtr_core.training.datasets.transforms import paper_augment, with_overlap
from regtr_core.evaluation.metrics import invert_poses

__all__ = ["BagPairs"]


def _stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _read_clouds(path: Path, topic: str) -> tuple[list[np.ndarray], np.ndarray, list[str]]:
    """All clouds of ``topic``: xyz (N_k, 3) float32 sensor frame, header stamps (K,) ns, frame ids."""
    from msg_tools.bags import read_messages
    from msg_tools.pointcloud2 import read_xyz

    clouds, stamps, frames = [], [], []
    for _, _, msg in read_messages(path, [topic]):
        clouds.append(read_xyz(msg))
        stamps.append(_stamp_ns(msg))
        frames.append(msg.header.frame_id.lstrip("/"))
    if not clouds:
        raise ValueError(f"{path}: topic {topic} has no messages")
    return clouds, np.array(stamps, dtype=np.int64), frames


def _sensor_poses(path: Path, gt: Mapping[str, Any], stamps: np.ndarray, frames: Sequence[str],
                  tolerance_ns: int) -> np.ndarray:
    """(K, 4, 4) ``T_world_sensor`` of each scan from the ground-truth spec ``gt``."""
    from msg_tools import ground_truth as g

    if "tf" in gt:
        buffer = g.TransformBuffer.from_bag(path)
        return np.stack([buffer.lookup(str(gt["tf"]), frame, int(stamp), tolerance_ns)
                         for frame, stamp in zip(frames, stamps)])
    if "topic" in gt:
        return g.trajectory_from_topic(path, str(gt["topic"])).at(stamps, tolerance_ns)
    if "file" in gt:
        fmt = str(gt.get("format", "tum")).lower()
        if fmt == "tum":
            traj = g.read_tum(gt["file"])
        elif fmt == "kitti":
            traj = g.read_kitti(gt["file"], gt.get("times"))
        else:
            raise ValueError(f"gt file format must be 'tum' or 'kitti', got {fmt!r}")
        return traj.at(stamps, tolerance_ns)
    raise ValueError(f"gt must have one of the keys 'tf', 'topic' or 'file', got {sorted(gt)}")


@register_dataset("bag")
class BagPairs(torch.utils.data.Dataset):
    """Registration pairs from a bag (see module docstring).

    ``overlap_radius``: GT overlap radius in the bag's units (metres); ``min_distance`` /
    ``max_distance``: keep sequence pairs whose sensor displacement lies in that range.
    """

    def __init__(self, path: str | Path, *, cloud_topic: Optional[str] = None, gt: Optional[Mapping[str, Any]] = None,
                 offsets: Sequence[int] = (1,), stride: int = 1, min_distance: float = 0.0,
                 max_distance: float = float("inf"), src_topic: Optional[str] = None,
                 tgt_topic: Optional[str] = None, gt_topic: Optional[str] = None, overlap_radius: float = 0.1,
                 tolerance_ns: int = 0, augment: bool = False, max_points: Optional[int] = 30000,
                 seed: int = 0) -> None:
        self.path = Path(path)
        self.overlap_radius, self.augment, self.max_points = float(overlap_radius), bool(augment), max_points
        self.seed, self.epoch = int(seed), 0
        if cloud_topic is not None:
            if gt is None:
                raise ValueError("a sequence bag needs gt={'tf': world_frame} / {'topic': ...} / {'file': ...}")
            self._init_sequence(cloud_topic, gt, offsets, stride, min_distance, max_distance, tolerance_ns)
        elif src_topic and tgt_topic and gt_topic:
            self._init_pairs(src_topic, tgt_topic, gt_topic)
        else:
            raise ValueError("give cloud_topic + gt (sequence bag) or src_topic + tgt_topic + gt_topic (pair bag)")
        if not self.pairs:
            raise ValueError(f"{self.path}: no pairs match the selection")

    def _init_sequence(self, topic: str, gt: Mapping[str, Any], offsets: Sequence[int], stride: int,
                       min_distance: float, max_distance: float, tolerance_ns: int) -> None:
        if stride < 1 or not offsets or min(offsets) < 1:
            raise ValueError("stride and every offset must be >= 1")
        self.clouds, stamps, frames = _read_clouds(self.path, topic)
        world_sensor = _sensor_poses(self.path, gt, stamps, frames, tolerance_ns)
        n = len(self.clouds)
        src = np.concatenate([np.arange(0, n - k, stride) for k in offsets]).astype(int)
        tgt = np.concatenate([np.arange(0, n - k, stride) + k for k in offsets]).astype(int)
        poses = invert_poses(world_sensor[tgt]) @ world_sensor[src]
        moved = np.linalg.norm(poses[:, :3, 3], axis=1)
        keep = (moved >= min_distance) & (moved <= max_distance)
        self.pairs = [(int(i), int(j), p) for i, j, p in zip(src[keep], tgt[keep], poses[keep])]
        self.names = [f"{self.path.name}:{topic}[{i}->{j}]" for i, j, _ in self.pairs]

    def _init_pairs(self, src_topic: str, tgt_topic: str, gt_topic: str) -> None:
        from msg_tools.bags import read_messages
        from msg_tools.ground_truth import trajectory_from_messages

        src, _, _ = _read_clouds(self.path, src_topic)
        tgt, _, _ = _read_clouds(self.path, tgt_topic)
        gt_msgs = [msg for _, _, msg in read_messages(self.path, [gt_topic])]
        if not len(src) == len(tgt) == len(gt_msgs):
            raise ValueError(f"{self.path}: {len(src)} source, {len(tgt)} target and {len(gt_msgs)} ground-truth "
                             f"messages; a pair bag needs the same number on {src_topic}, {tgt_topic}, {gt_topic}")
        poses = trajectory_from_messages(gt_msgs).poses if gt_msgs else np.zeros((0, 4, 4))
        self.clouds = src + tgt
        self.pairs = [(k, len(src) + k, poses[k]) for k in range(len(src))]
        self.names = [f"{self.path.name}:pair[{k}]" for k in range(len(src))]

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation stream of training epoch ``epoch``."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> dict[str, Any]:
        i, j, pose = self.pairs[index]
        sample = with_overlap({"src_xyz": self.clouds[i], "tgt_xyz": self.clouds[j], "pose": np.array(pose),
                               "name": self.names[index]}, self.overlap_radius)
        if not self.augment:
            return sample
        return paper_augment(sample, np.random.default_rng([self.seed, self.epoch, index]), max_points=self.max_points)

