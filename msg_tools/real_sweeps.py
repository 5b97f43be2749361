"""Real LiDAR sweeps of ``../shared/data`` as arrays, for bags and benchmarks (numpy only, no torch).

* :func:`kitti00_pairs`: the two consecutive pairs of ``kitti00_sample`` (KITTI odometry 00, frames 94->95
  and 198->199): ``[(name, [scan_a, scan_b], [T_world_a, T_world_b])]``, scans (N, 3) float32 in the Velodyne
  frame, poses (4, 4) float64 Velodyne -> the drive's first Velodyne frame (the dataset's ground truth).
* :func:`kitti360_sweeps`: the 50 consecutive raw KITTI-360 sweeps (no poses), (N, 3) float32 each.
* :func:`lidar_keyframes`: one ``lidar_keyframes`` sequence (Livox / Ouster keyframes with their ICP-checked
  consecutive poses).

Academic-use data: read in place from ``../shared``, never copied into the package.
"""
from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

PathLike = Union[str, Path]
KITTI00 = Path("data") / "kitti00_sample" / "kitti00_sample.npz"
KITTI360 = Path("data") / "kitti360_sweeps" / "kitti360_sweeps.npz"
KEYFRAMES = Path("data") / "lidar_keyframes"


def keyframe_sequences(shared: PathLike) -> list[str]:
    """Names of the lidar_keyframes sequences, sorted."""
    return sorted(p.stem for p in (Path(shared) / KEYFRAMES).glob("*.npz"))


def lidar_keyframes(shared: PathLike, name: str) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """(scans, verified, pair_poses) of sequence ``name``: scans (N_k, 3) float32 metres, sensor frame;
    verified (F - 1,) bool and pair_poses (F - 1, 4, 4) float64 for each consecutive pair k -> k + 1
    (``pair_verified`` and ``pair_icp_pose``: scan k + 1 into scan k's frame)."""
    with np.load(Path(shared) / KEYFRAMES / f"{name}.npz", allow_pickle=False) as data:
        points = data["points_q"].astype(np.float32) * np.float32(data["quantisation_m"])
        offsets = np.asarray(data["offsets"])
        verified, poses = np.asarray(data["pair_verified"], dtype=bool), np.asarray(data["pair_icp_pose"])
    return [points[offsets[k]:offsets[k + 1]] for k in range(len(offsets) - 1)], verified, poses


def kitti00_pairs(shared: PathLike) -> list[tuple[str, list[np.ndarray], list[np.ndarray]]]:
    """The consecutive pairs of kitti00_sample (module docstring)."""
    with np.load(Path(shared) / KITTI00, allow_pickle=False) as data:
        frames = [int(f) for f in data["frames"]]
        poses = np.asarray(data["poses_velodyne"], dtype=np.float64)
        scans = [np.ascontiguousarray(data[f"scan_{f}"][:, :3], dtype=np.float32) for f in frames]
    pairs = []
    for k in range(len(frames) - 1):
        if frames[k + 1] == frames[k] + 1:
            pairs.append((f"kitti00_{frames[k]}_{frames[k + 1]}", scans[k:k + 2], [poses[k], poses[k + 1]]))
    return pairs


def kitti360_sweeps(shared: PathLike, count: int = 0) -> list[np.ndarray]:
    """The first ``count`` (0 = all 50) KITTI-360 sweeps in order, (N, 3) float32 metres, Velodyne frame."""
    with np.load(Path(shared) / KITTI360, allow_pickle=False) as data:
        offsets = np.asarray(data["offsets"])
        n = len(offsets) - 1 if count <= 0 else min(count, len(offsets) - 1)
        quantum = float(data["quantisation_m"])
        points = data["points_q"][:offsets[n]]
    return [points[offsets[k]:offsets[k + 1]].astype(np.float32) * np.float32(quantum) for k in range(n)]
