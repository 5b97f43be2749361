"""Real LiDAR sweeps of ``../shared/data`` as arrays, for bags and benchmarks (numpy only, no torch).

* :func:`kitti00_pairs`: the two consecutive pairs of ``kitti00_sample`` (KITTI odometry 00, frames 94->95
  and 198->199): ``[(name, [scan_a, scan_b], [T_world_a, T_world_b])]``, scans (N, 3) float32 in the Velodyne
  frame, poses (4, 4) float64 Velodyne -> the drive's first Velodyne frame (the dataset's ground truth).
* :func:`kitti360_sweeps`: the 50 consecutive raw KITTI-360 sweeps (no poses), (N, 3) float32 each.
* :func:`lidar_keyframes`: one ``lidar_keyframes`` sequence (Livox / Ouster keyframes with their ICP-checked
  consecutive poses).

Academic-use data: read in place from ``../shared``, never copied into the package. A missing or corrupt file
raises :class:`msg_tools.errors.DataFileError` (a ValueError) naming it.
"""
from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

from msg_tools.errors import DataFileError
from regtr_core.evaluation.lidar_sequences import keyframe_scans, kitti_scans  # numpy only

PathLike = Union[str, Path]
KITTI00 = Path("data") / "kitti00_sample" / "kitti00_sample.npz"
KITTI360 = Path("data") / "kitti360_sweeps" / "kitti360_sweeps.npz"
KEYFRAMES = Path("data") / "lidar_keyframes"


def _arrays(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Every array of the npz at ``path`` (no pickles), which must hold ``keys``; DataFileError naming the
    file otherwise."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: np.asarray(data[key]) for key in data.files}
    except FileNotFoundError as err:
        raise DataFileError(f"{path} not found (is ../shared beside the repository?)") from err
    except (OSError, ValueError) as err:  # not an npz, truncated, or pickled objects
        raise DataFileError(f"{path} is not a readable npz of plain arrays: {err}") from err
    missing = [key for key in keys if key not in arrays]
    if missing:
        raise DataFileError(f"{path} lacks the arrays {missing}")
    return arrays


def keyframe_sequences(shared: PathLike) -> list[str]:
    """Names of the lidar_keyframes sequences, sorted."""
    return sorted(p.stem for p in (Path(shared) / KEYFRAMES).glob("*.npz"))


def lidar_keyframes(shared: PathLike, name: str) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """(scans, verified, pair_poses) of sequence ``name``: scans (N_k, 3) float32 metres, sensor frame;
    verified (F - 1,) bool and pair_poses (F - 1, 4, 4) float64 for each consecutive pair k -> k + 1
    (``pair_verified`` and ``pair_icp_pose``: scan k + 1 into scan k's frame)."""
    data = _arrays(Path(shared) / KEYFRAMES / f"{name}.npz",
                   ("points_q", "quantisation_m", "offsets", "pair_verified", "pair_icp_pose"))
    return keyframe_scans(data), data["pair_verified"].astype(bool), data["pair_icp_pose"]


def kitti00_pairs(shared: PathLike) -> list[tuple[str, list[np.ndarray], list[np.ndarray]]]:
    """The consecutive pairs of kitti00_sample (module docstring)."""
    path = Path(shared) / KITTI00
    data = _arrays(path, ("frames", "poses_velodyne"))
    frames = [int(f) for f in data["frames"]]
    if any(f"scan_{f}" not in data for f in frames):
        raise DataFileError(f"{path} lacks a scan_<frame> array of its frames {frames}")
    poses = data["poses_velodyne"].astype(np.float64)
    scans = kitti_scans(data)
    pairs = []
    for k in range(len(frames) - 1):
        if frames[k + 1] == frames[k] + 1:
            pairs.append((f"kitti00_{frames[k]}_{frames[k + 1]}", scans[k:k + 2], [poses[k], poses[k + 1]]))
    return pairs


def kitti360_sweeps(shared: PathLike, count: int = 0) -> list[np.ndarray]:
    """The first ``count`` (0 = all 50) KITTI-360 sweeps in order, (N, 3) float32 metres, Velodyne frame."""
    data = _arrays(Path(shared) / KITTI360, ("offsets", "quantisation_m", "points_q"))
    offsets = data["offsets"]
    n = len(offsets) - 1 if count <= 0 else min(count, len(offsets) - 1)
    quantum = float(data["quantisation_m"])
    points = data["points_q"][:offsets[n]]
    return [points[offsets[k]:offsets[k + 1]].astype(np.float32) * np.float32(quantum) for k in range(n)]
