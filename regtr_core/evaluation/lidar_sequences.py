"""LiDAR sequences with poses as arrays (numpy only, no torch): a ``lidar_keyframes`` sequence or
``kitti00_sample`` (``../shared/data``, layouts in its README) read as one :class:`LidarSequence`.

:func:`load_lidar_sequence` takes an ``.npz`` of either layout, or a folder holding one (several: name it with
``sequence``). :func:`keyframe_scans` and :func:`kitti_scans` decode the scans of the two layouts, for this
module and :mod:`msg_tools.real_sweeps`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Union

import numpy as np

PathLike = Union[str, Path]
KEYFRAME_KEYS = ("points_q", "quantisation_m", "offsets", "poses")
KITTI_KEYS = ("frames", "poses_velodyne")


class LidarDataError(ValueError):
    """A LiDAR sequence file or folder is missing, unreadable or lacks arrays; the message names it."""


@dataclass(frozen=True)
class LidarSequence:
    """One sequence: ``name``; ``scans`` F arrays (N_k, 3) float32 metres, scan k in its sensor frame;
    ``poses`` (F, 4, 4) float64, scan k's sensor frame -> the sequence's frame (odometry or ground truth);
    ``frames`` (F,) the dataset's frame number of each scan (its index for keyframes)."""
    name: str
    scans: list[np.ndarray]
    poses: np.ndarray
    frames: np.ndarray

    def positions(self) -> np.ndarray:
        """(F, 3) float64 sensor positions in the sequence's frame."""
        return self.poses[:, :3, 3]


def keyframe_scans(arrays: Mapping[str, np.ndarray]) -> list[np.ndarray]:
    """The scans (N_k, 3) float32 metres of a ``lidar_keyframes`` npz's ``points_q``, ``quantisation_m``,
    ``offsets`` (scan k = rows ``offsets[k]:offsets[k + 1]``)."""
    points = np.asarray(arrays["points_q"]).astype(np.float32) * np.float32(arrays["quantisation_m"])
    offsets = np.asarray(arrays["offsets"])
    return [points[offsets[k]:offsets[k + 1]] for k in range(len(offsets) - 1)]


def kitti_scans(arrays: Mapping[str, np.ndarray]) -> list[np.ndarray]:
    """The scans (N, 3) float32 (x, y, z of ``scan_<frame>``, Velodyne frame) of a ``kitti00_sample`` npz, in
    the order of its ``frames``."""
    return [np.ascontiguousarray(np.asarray(arrays[f"scan_{int(f)}"])[:, :3], dtype=np.float32)
            for f in np.asarray(arrays["frames"])]


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of the npz at ``path`` (no pickles); LidarDataError naming it otherwise."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: np.asarray(data[key]) for key in data.files}
    except FileNotFoundError as err:
        raise LidarDataError(f"{path} not found") from err
    except (OSError, ValueError) as err:  # not an npz, truncated, or pickled objects
        raise LidarDataError(f"{path} is not a readable npz of plain arrays: {err}") from err


def _sequence_file(data: Path, sequence: Optional[str]) -> Path:
    """The npz of ``data`` (a file, or a folder and ``sequence`` / its only npz)."""
    if data.is_file():
        if sequence is not None and sequence != data.stem:
            raise LidarDataError(f"--sequence {sequence} does not name the file {data}")
        return data
    if not data.is_dir():
        raise LidarDataError(f"{data} is neither an npz file nor a folder")
    if sequence is not None:
        path = data / f"{sequence}.npz"
        if not path.is_file():
            names = ", ".join(sorted(p.stem for p in data.glob("*.npz"))) or "none"
            raise LidarDataError(f"no sequence {sequence} in {data} (sequences: {names})")
        return path
    files = sorted(data.glob("*.npz"))
    if len(files) != 1:
        names = ", ".join(p.stem for p in files) or "none"
        raise LidarDataError(f"{data} holds {len(files)} sequences ({names}); name one with --sequence")
    return files[0]


def load_lidar_sequence(data: PathLike, sequence: Optional[str] = None) -> LidarSequence:
    """The sequence of ``data``: an npz of the ``lidar_keyframes`` layout (poses = its odometry ``poses``) or
    of the ``kitti00_sample`` layout (poses = ``poses_velodyne``, KITTI's ground truth), or a folder of such
    files with ``sequence`` naming one (optional when it holds one). LidarDataError for anything else."""
    path = _sequence_file(Path(data), sequence)
    arrays = _read_npz(path)
    if all(key in arrays for key in KEYFRAME_KEYS):
        scans, poses = keyframe_scans(arrays), arrays["poses"]
        frames = np.arange(len(scans))
    elif all(key in arrays for key in KITTI_KEYS):
        frames = np.asarray(arrays["frames"]).astype(np.int64)
        if any(f"scan_{f}" not in arrays for f in frames):
            raise LidarDataError(f"{path} lacks a scan_<frame> array of its frames {frames.tolist()}")
        scans, poses = kitti_scans(arrays), arrays["poses_velodyne"]
    else:
        raise LidarDataError(f"{path} has neither the lidar_keyframes arrays {list(KEYFRAME_KEYS)} nor the "
                             f"kitti00_sample arrays {list(KITTI_KEYS)}")
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape != (len(scans), 4, 4) or not np.all(np.isfinite(poses)):
        raise LidarDataError(f"{path}: {len(scans)} scans but poses of shape {poses.shape} (or not finite)")
    return LidarSequence(path.stem, scans, poses, frames)
