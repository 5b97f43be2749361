"""Local baseline: Open3D point-to-plane ICP (parameters in docs/BASELINES.md)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import open3d as o3d

from regtr_core.evaluation.baselines.base import Timer, check_cloud
from regtr_core.evaluation.baselines.open3d_common import downsampled_pair

reg = o3d.pipelines.registration


@dataclass
class PointToPlaneIcp:
    """Point-to-plane ICP from ``init`` (identity if None) on clouds voxel-downsampled by v
    (None = :func:`auto_voxel_size` of the target); normals radius 2 v; correspondence distance
    ``max_correspondence_factor`` x v; at most ``max_iteration`` iterations."""

    voxel_size: Optional[float] = None
    max_correspondence_factor: float = 3.0
    max_iteration: int = 50
    name: str = "icp"

    def register(self, src_xyz: np.ndarray, tgt_xyz: np.ndarray,
                 init: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
        """Pose (4, 4) source -> target and wall time (ms, incl. downsampling and normals)."""
        src, tgt = check_cloud(src_xyz, "source"), check_cloud(tgt_xyz, "target")
        with Timer() as timer:
            v, src_down, tgt_down = downsampled_pair(src, tgt, self.voxel_size)
            result = reg.registration_icp(
                src_down, tgt_down, self.max_correspondence_factor * v,
                np.eye(4) if init is None else np.asarray(init, dtype=np.float64),
                reg.TransformationEstimationPointToPlane(),
                reg.ICPConvergenceCriteria(max_iteration=self.max_iteration))
        return np.array(result.transformation, dtype=np.float64), timer.ms
