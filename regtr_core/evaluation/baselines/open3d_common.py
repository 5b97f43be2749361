"""Open3D helper of the point-to-plane ICP baseline."""
from __future__ import annotations

from typing import Optional

import numpy as np
import open3d as o3d

from regtr_core.evaluation.baselines.base import auto_voxel_size
from regtr_core.inference.feature_ransac import downsample_with_normals


def downsampled_pair(src: np.ndarray, tgt: np.ndarray, voxel_size: Optional[float]
                     ) -> tuple[float, o3d.geometry.PointCloud, o3d.geometry.PointCloud]:
    """Voxel v (``voxel_size`` or :func:`auto_voxel_size` of the target) and both (N, 3) clouds
    downsampled at v with normals of radius 2 v."""
    v = voxel_size or auto_voxel_size(tgt)
    return (v, *(downsample_with_normals(p, v, 2 * v) for p in (src, tgt)))
