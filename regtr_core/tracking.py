"""Scan-to-local-map tracking: robust point-to-plane ICP of each scan against a :class:`VoxelMap`.

This is the precise, fast half of the odometry (``odometry_method: local_map``); the network carries the
steps it cannot (the first motion, sudden large motions, lost track), see ``regtr_ros.pipeline``.

Per scan (all lengths in the scan's units, ``voxel`` = :attr:`LocalMapTracker.voxel`):

* registration points: the scan on a ``voxel`` grid (centroids); map points: the scan on a ``voxel / 2``
  grid with normals from their neighbours within ``voxel`` (at most 20);
* ICP from the caller's guess (4, 4) ``T_odom_scan``: Open3D's point-to-plane ICP against the map with a
  Geman-McClure kernel of scale ``voxel / 3`` and correspondences within ``3 voxel``;
* fitness: the fraction of registration points with a map point within ``voxel`` under the result,
  the quantity the acceptance rule thresholds (docs/ODOMETRY.md); covariance: ``rmse^2 H^-1`` of the
  point-to-point information matrix at that distance (odom frame, x y z rx ry rz).

The first scan only initialises the map. The voxel, unless given, is the first scan's 99th-percentile
range over 50 (KITTI HDL-64: ~1 m, as KISS-ICP's max_range / 100; an indoor depth fragment: ~8 cm), and at
least twice the median point spacing (sparse clouds); the map keeps points within 100 voxels of the sensor. No ROS, no torch.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from regtr_core.arrays import median_spacing
from regtr_core.errors import RegistrationInputError
from regtr_core.local_map import VoxelMap

#: registration voxels per unit of range (the voxel is range / VOXELS_PER_RANGE)
VOXELS_PER_RANGE = 50.0
MAP_RANGE_VOXELS = 100.0
SPACING_VOXELS = 2.0
MAX_NORMAL_NEIGHBOURS = 20
MIN_REGISTRATION_POINTS = 10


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


def _reorder_information(info: np.ndarray) -> np.ndarray:
    """Open3D's (rx ry rz x y z) ordered 6x6 -> ours (x y z rx ry rz)."""
    perm = [3, 4, 5, 0, 1, 2]
    return info[np.ix_(perm, perm)]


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

    def reset(self) -> None:
        """Drop the map (and the automatic voxel)."""
        self.voxel: Optional[float] = self.voxel_param
        self.map: Optional[VoxelMap] = None

    @property
    def initialized(self) -> bool:
        """True once a scan was integrated."""
        return self.map is not None and len(self.map) > 0

    def _setup(self, xyz: np.ndarray) -> None:
        if self.voxel is None:
            self.voxel = auto_voxel(xyz)
        self.map = VoxelMap(0.5 * self.voxel, MAP_RANGE_VOXELS * self.voxel)

    def registration_points(self, xyz: np.ndarray) -> np.ndarray:
        """(K, 3) float64 centroids of the scan (N, 3) on the registration voxel grid (sensor frame)."""
        if self.voxel is None:
            self._setup(xyz)
        return np.asarray(_o3d_cloud(xyz).voxel_down_sample(self.voxel).points)

    def align(self, xyz: np.ndarray, guess: np.ndarray) -> TrackResult:
        """Register the scan (N, 3, sensor frame) against the map from ``guess`` (4, 4) T_odom_scan.

        Raises RuntimeError before the first :meth:`integrate`, RegistrationInputError when the scan has
        fewer than MIN_REGISTRATION_POINTS registration points."""
        import time

        import open3d as o3d

        if not self.initialized:
            raise RuntimeError("align() before the first integrate()")
        t0 = time.perf_counter()
        src_points = self.registration_points(xyz)
        if src_points.shape[0] < MIN_REGISTRATION_POINTS:
            raise RegistrationInputError(f"{src_points.shape[0]} registration points at voxel {self.voxel:.3g} "
                                         f"(< {MIN_REGISTRATION_POINTS})")
        reg = o3d.pipelines.registration
        source, target = _o3d_cloud(src_points), _o3d_cloud(self.map.points, self.map.normals)
        voxel = float(self.voxel)
        icp = reg.registration_icp(
            source, target, 3.0 * voxel, np.asarray(guess, dtype=np.float64),
            reg.TransformationEstimationPointToPlane(reg.GMLoss(k=voxel / 3.0)),
            reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=self.max_iterations))
        pose = np.array(icp.transformation, dtype=np.float64)
        score = reg.evaluate_registration(source, target, voxel, pose)
        covariance = np.full((6, 6), np.inf)
        if score.fitness > 0:
            info = _reorder_information(np.asarray(
                reg.get_information_matrix_from_point_clouds(source, target, voxel, pose)))
            try:
                covariance = score.inlier_rmse ** 2 * np.linalg.inv(info)
            except np.linalg.LinAlgError:
                pass
        return TrackResult(pose, float(score.fitness), float(score.inlier_rmse), covariance,
                           int(src_points.shape[0]), (time.perf_counter() - t0) * 1e3)

    def integrate(self, xyz: np.ndarray, pose: np.ndarray) -> int:
        """Add the scan (N, 3, sensor frame) at ``pose`` (4, 4) T_odom_scan to the map; returns the number of
        map points added. The first call also fixes the automatic voxel."""
        if self.map is None:
            self._setup(xyz)
        import open3d as o3d

        cloud = _o3d_cloud(xyz).voxel_down_sample(0.5 * self.voxel)
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=self.voxel, max_nn=MAX_NORMAL_NEIGHBOURS))
        rot, trans = pose[:3, :3], pose[:3, 3]
        points = np.asarray(cloud.points) @ rot.T + trans
        normals = np.asarray(cloud.normals) @ rot.T
        return self.map.add(points, normals, trans)
