"""Scan-to-local-map tracking: robust point-to-plane ICP of each scan against a :class:`VoxelMap`.

This is the precise, fast half of the odometry (``odometry_method: local_map``); the network carries the
steps it cannot (the first motion, sudden large motions, lost track), see :mod:`regtr_core.inference.local_map_odometry`.

Per scan (all lengths in the scan's units, ``voxel`` = :attr:`LocalMapTracker.voxel`):

* registration points: the scan on a ``voxel`` grid (centroids); map points: the scan on a ``voxel / 2``
  grid, inserted into the cells the map does not have yet, with normals from their 10 nearest scan points;
* ICP from the caller's guess (4, 4) ``T_odom_scan``: Open3D's point-to-plane ICP against the map with a
  Geman-McClure kernel of scale ``voxel / 3`` and correspondences within ``3 voxel``;
* fitness: the fraction of registration points whose ICP correspondence lies within ``voxel`` under the
  result, the quantity the acceptance rule thresholds (docs/ODOMETRY.md); covariance: ``rmse^2 H^-1`` of
  the inliers' point-to-plane Jacobians (odom frame, x y z rx ry rz).

The first scan only initialises the map. The voxel, unless given, is the first scan's 99th-percentile
range over 50 (KITTI HDL-64: ~1 m, as KISS-ICP's max_range / 100; an indoor depth fragment: ~8 cm), and at
least twice the median point spacing (sparse clouds); the map keeps points within 100 voxels of the sensor. No ROS, no torch.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial import cKDTree

from regtr_core.inference.arrays import median_spacing
from regtr_core.errors import RegistrationInputError
from regtr_core.inference.local_map import VoxelMap
from regtr_core.inference.refine import pca_normals

#: registration voxels per unit of range (the voxel is range / VOXELS_PER_RANGE)
VOXELS_PER_RANGE = 50.0
MAP_RANGE_VOXELS = 100.0
SPACING_VOXELS = 2.0
NORMAL_NEIGHBOURS = 10
MIN_REGISTRATION_POINTS = 10
WIDE_GATE_VOXELS = 10.0
CONVERGENCE = 1e-4  # relative change of ICP fitness and rmse that ends the iterations


@dataclass(frozen=True)
class TrackResult:
    """pose (4, 4) float64 ``T_odom_scan``; fitness: inlier fraction (module docstring); rmse: of the
    inliers; covariance (6, 6) float64, odom frame (x y z rx ry rz); num_points: registration points;
    time_ms: downsampling + ICP + scoring time."""

    pose: np.ndarray
    fitness: float
    rmse: float
    covariance: np.ndarray
    num_points: int
    time_ms: float


@dataclass(frozen=True)
class ScanPoints:
    """One scan on the tracker's grids, sensor frame: ``map_points`` (K, 3) float64 on the map grid (voxel /
    2), ``registration_points`` (R, 3) float64 on the registration grid (voxel), both voxel centroids."""

    map_points: np.ndarray
    registration_points: np.ndarray


def auto_voxel(xyz: np.ndarray) -> float:
    """Tracking voxel of a scan (N, 3) in its sensor frame: the 99th-percentile range / VOXELS_PER_RANGE, at
    least SPACING_VOXELS x the median point spacing (sparse clouds)."""
    ranges = np.sqrt(np.einsum("ij,ij->i", xyz, xyz))
    voxel = float(np.percentile(ranges, 99.0)) / VOXELS_PER_RANGE
    if len(xyz) >= 2:
        voxel = max(voxel, SPACING_VOXELS * median_spacing(np.asarray(xyz, dtype=np.float64)))
    if not voxel > 0:
        raise RegistrationInputError("scan has no extent around its sensor origin; cannot choose a voxel")
    return voxel


def _o3d_cloud(points: np.ndarray, normals: Optional[np.ndarray] = None):  # -> o3d.geometry.PointCloud
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        cloud.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return cloud


class LocalMapTracker:
    """ICP of scans against a local map (module docstring).

    voxel: registration voxel (None = :func:`auto_voxel` of the first scan); max_iterations: ICP cap.
    """

    def __init__(self, voxel: Optional[float] = None, max_iterations: int = 30) -> None:
        if voxel is not None and not voxel > 0:
            raise ValueError(f"voxel must be > 0 or None, got {voxel}")
        self.voxel_param = voxel
        self.max_iterations = int(max_iterations)
        self.reset()
        import open3d  # noqa: F401  - imported here (about 1 s) rather than at the first scan of a stream

    def reset(self) -> None:
        """Drop the map (and the automatic voxel: the next :meth:`downsample` picks it anew)."""
        self.voxel: Optional[float] = self.voxel_param
        self.map: Optional[VoxelMap] = None

    @property
    def initialized(self) -> bool:
        """True once a scan was integrated."""
        return self.map is not None and len(self.map) > 0

    def downsample(self, xyz: np.ndarray) -> ScanPoints:
        """The scan (N, 3, sensor frame) on the map and registration grids (fixes the automatic voxel)."""
        if self.voxel is None:
            self.voxel = auto_voxel(xyz)
        half = _o3d_cloud(xyz).voxel_down_sample(0.5 * self.voxel)
        return ScanPoints(np.asarray(half.points), np.asarray(half.voxel_down_sample(self.voxel).points))

    def align(self, scan: ScanPoints, guess: np.ndarray, wide: bool = False) -> TrackResult:
        """Register the scan (:meth:`downsample`) against the map from ``guess`` (4, 4) T_odom_scan.

        wide: first converge with WIDE_GATE_VOXELS-voxel correspondences and a kernel of one voxel (a guess
        metres off, after a sudden motion), then as usual.
        Raises RuntimeError before the first :meth:`integrate`, RegistrationInputError when the scan has
        fewer than MIN_REGISTRATION_POINTS registration points."""
        import open3d as o3d

        if not self.initialized:
            raise RuntimeError("align() before the first integrate()")
        t0 = time.perf_counter()
        src_points = scan.registration_points
        if src_points.shape[0] < MIN_REGISTRATION_POINTS:
            raise RegistrationInputError(f"{src_points.shape[0]} registration points at voxel {self.voxel:.3g} "
                                         f"(< {MIN_REGISTRATION_POINTS})")
        reg = o3d.pipelines.registration
        voxel = float(self.voxel)
        source, target = _o3d_cloud(src_points), _o3d_cloud(self.map.points, self.map.normals)
        criteria = reg.ICPConvergenceCriteria(relative_fitness=CONVERGENCE, relative_rmse=CONVERGENCE,
                                              max_iteration=self.max_iterations)
        start = np.asarray(guess, dtype=np.float64)
        if wide:
            start = reg.registration_icp(source, target, WIDE_GATE_VOXELS * voxel, start,
                                         reg.TransformationEstimationPointToPlane(reg.GMLoss(k=voxel)),
                                         criteria).transformation
        icp = reg.registration_icp(source, target, 3.0 * voxel, start,
                                   reg.TransformationEstimationPointToPlane(reg.GMLoss(k=voxel / 3.0)), criteria)
        pose = np.array(icp.transformation, dtype=np.float64)
        fitness, rmse, covariance = self._score(src_points, np.asarray(icp.correspondence_set), pose)
        return TrackResult(pose, fitness, rmse, covariance, int(src_points.shape[0]),
                           (time.perf_counter() - t0) * 1e3)

    def _score(self, src_points: np.ndarray, pairs: np.ndarray, pose: np.ndarray) -> tuple[float, float, np.ndarray]:
        """(fitness, inlier rmse, covariance) of ``pose`` from the ICP's last correspondences ``pairs``
        (K, 2) (source row, map row): inliers are pairs closer than one voxel under ``pose``; the
        covariance is ``rmse^2 H^-1`` of their point-to-plane Jacobians (odom frame, x y z rx ry rz)."""
        covariance = np.full((6, 6), np.inf)
        if pairs.size == 0:
            return 0.0, float("nan"), covariance
        moved = src_points[pairs[:, 0]] @ pose[:3, :3].T + pose[:3, 3]
        offset = moved - self.map.points[pairs[:, 1]]
        inlier = np.einsum("ij,ij->i", offset, offset) < float(self.voxel) ** 2
        if not inlier.any():
            return 0.0, float("nan"), covariance
        normals = self.map.normals[pairs[inlier, 1]]
        residual = np.einsum("ij,ij->i", normals, offset[inlier])
        rmse = float(np.sqrt(np.mean(residual ** 2)))
        jac = np.concatenate([normals, np.cross(moved[inlier], normals)], axis=1)  # d r / d (t, omega)
        try:
            covariance = max(rmse, 1e-3 * float(self.voxel)) ** 2 * np.linalg.inv(jac.T @ jac)
        except np.linalg.LinAlgError:
            pass
        return float(np.count_nonzero(inlier)) / src_points.shape[0], rmse, covariance

    def restart(self, scan: ScanPoints, pose: np.ndarray) -> int:
        """Drop the map (keeping the voxel) and start it anew from the scan at ``pose`` (after a lost track)."""
        if self.map is not None:
            self.map.clear()
        return self.integrate(scan, pose)

    def integrate(self, scan: ScanPoints, pose: np.ndarray) -> int:
        """Add the scan (:meth:`downsample`) at ``pose`` (4, 4) T_odom_scan to the map; returns the number of
        map points added. Normals are fitted (PCA of the NORMAL_NEIGHBOURS nearest points of the scan on the
        map grid) only for the points that land in cells the map does not have yet."""
        if self.map is None:
            self.map = VoxelMap(0.5 * self.voxel, MAP_RANGE_VOXELS * self.voxel)
        rot, trans = pose[:3, :3], pose[:3, 3]
        local = scan.map_points
        points = local @ rot.T + trans
        fresh = self.map.fresh_rows(points)
        normals = (pca_normals(cKDTree(local), local, local[fresh], NORMAL_NEIGHBOURS) @ rot.T if fresh.size
                   else points[:0])
        return self.map.add(points[fresh], normals, trans)


class FitnessGate:
    """Acceptance of tracked steps: ``fitness >= max(floor, ratio x median of the last ``window`` accepted
    fitness values)`` (only the floor until ``min_history`` steps were accepted: the first steps of a stream
    run on a map of one or two scans, whose fitness says little about the stream's). Relative because the fitness of a
    correct alignment depends on the sensor and scene (median 0.69 on a Livox, 0.95 on an HDL-64); the
    evidence for the defaults is in docs/ODOMETRY.md (benchmarks/calibrate_tracking_fitness.py)."""

    def __init__(self, floor: float = 0.5, ratio: float = 0.85, window: int = 20, min_history: int = 5) -> None:
        if not (0.0 <= floor <= 1.0 and 0.0 <= ratio <= 1.0 and 1 <= min_history <= window):
            raise ValueError(f"floor and ratio must be in [0, 1] and 1 <= min_history <= window, got {floor}, "
                             f"{ratio}, {min_history}, {window}")
        self.floor, self.ratio, self.window, self.min_history = float(floor), float(ratio), int(window), int(min_history)
        self.reset()

    def reset(self) -> None:
        """Forget the accepted history."""
        self._history: list[float] = []

    @property
    def threshold(self) -> float:
        """The fitness a step needs now."""
        if len(self._history) < self.min_history:
            return self.floor
        return max(self.floor, self.ratio * float(np.median(self._history)))

    def accepts(self, fitness: float) -> bool:
        """Whether ``fitness`` passes :attr:`threshold` (does not record it)."""
        return bool(fitness >= self.threshold)

    def relaxed_threshold(self, factor: float) -> float:
        """:attr:`threshold` with its relative part scaled by ``factor``; the floor stays (a configured minimum is
        never relaxed)."""
        return max(self.floor, factor * self.threshold)

    def record(self, fitness: float) -> None:
        """Remember the fitness of an accepted step."""
        self._history = (self._history + [float(fitness)])[-self.window:]
