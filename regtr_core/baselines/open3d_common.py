"""Open3D helpers shared by the FPFH+RANSAC and point-to-plane ICP baselines."""
from __future__ import annotations

import numpy as np
import open3d as o3d


def downsample_with_normals(xyz: np.ndarray, voxel: float, normal_radius: float,
                            max_nn: int = 30) -> o3d.geometry.PointCloud:
    """(N, 3) float64 -> voxel-downsampled Open3D cloud with normals estimated in ``normal_radius``."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius, max_nn=max_nn))
    return down
