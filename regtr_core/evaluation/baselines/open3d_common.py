"""Open3D helpers shared by the FPFH+RANSAC and point-to-plane ICP baselines."""
from __future__ import annotations

from typing import Optional

import numpy as np
import open3d as o3d

from regtr_core.evaluation.baselines.base import auto_voxel_size


def downsample_with_normals(xyz: np.ndarray, voxel: float, normal_radius: float,
                            max_nn: int = 30) -> o3d.geometry.PointCloud:
    """(N, 3) float64 -> voxel-downsampled Open3D cloud with normals estimated in ``normal_radius``."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius, max_nn=max_nn))
    return down


def downsampled_pair(src: np.ndarray, tgt: np.ndarray, voxel_size: Optional[float]
                     ) -> tuple[float, o3d.geometry.PointCloud, o3d.geometry.PointCloud]:
    """Voxel v (``voxel_size`` or :func:`auto_voxel_size` of the target) and both (N, 3) clouds
    downsampled at v with normals of radius 2 v."""
    v = voxel_size or auto_voxel_size(tgt)
    return (v, *(downsample_with_normals(p, v, 2 * v) for p in (src, tgt)))
