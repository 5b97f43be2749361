"""Global baseline: Open3D FPFH features + RANSAC on feature matches (parameters in docs/BASELINES.md)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import open3d as o3d

from regtr_core.evaluation.baselines.base import Timer, check_cloud
from regtr_core.evaluation.baselines.open3d_common import downsampled_pair

reg = o3d.pipelines.registration


@dataclass
class FpfhRansac:
    """FPFH + RANSAC. voxel_size None = :func:`auto_voxel_size` of the target; radii are multiples of it.

    normal radius 2 v, FPFH radius 5 v (max 100 neighbours), mutual filter, inlier distance 1.5 v,
    edge-length checker 0.9, RANSAC n = 3, max_iteration / confidence as given, Open3D seed ``seed``.
    """

    voxel_size: Optional[float] = None
    max_iteration: int = 100000
    confidence: float = 0.999
    mutual_filter: bool = True
    seed: int = 0
    name: str = "fpfh_ransac"

    def register(self, src_xyz: np.ndarray, tgt_xyz: np.ndarray,
                 init: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
        """Pose (4, 4) source -> target and wall time (ms, incl. downsampling and features); ``init`` ignored."""
        src, tgt = check_cloud(src_xyz, "source"), check_cloud(tgt_xyz, "target")
        with Timer() as timer:
            v, src_down, tgt_down = downsampled_pair(src, tgt, self.voxel_size)
            feat = o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100)
            src_f, tgt_f = (reg.compute_fpfh_feature(p, feat) for p in (src_down, tgt_down))
            o3d.utility.random.seed(self.seed)
            result = reg.registration_ransac_based_on_feature_matching(
                src_down, tgt_down, src_f, tgt_f, self.mutual_filter, 1.5 * v,
                reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * v)],
                reg.RANSACConvergenceCriteria(self.max_iteration, self.confidence))
        return np.array(result.transformation, dtype=np.float64), timer.ms
