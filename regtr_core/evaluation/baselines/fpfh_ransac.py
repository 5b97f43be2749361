"""Global baseline: Open3D FPFH features + RANSAC on feature matches, then point-to-plane ICP, at the settings
of the registration literature (parameters in docs/BASELINES.md); ``fpfh_ransac_fast`` is a faster variant."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from regtr_core.evaluation.baselines.base import Timer, auto_voxel_size, check_cloud
from regtr_core.inference.feature_ransac import (LITERATURE_RANSAC_ITERATIONS, RansacSettings, fpfh_ransac_pose,
                                                 standard_voxel_size)

VOXEL_RULES = ("standard", "auto")


@dataclass
class FpfhRansac:
    """FPFH + RANSAC (+ ICP). Every radius is a multiple of the voxel v: normals 2 v (30 neighbours), FPFH 5 v
    (100 neighbours), RANSAC on 3 feature matches (``mutual_filter`` or not) with inlier distance 1.5 v,
    edge-length checker 0.9, ``max_iteration`` / ``confidence``, Open3D seed ``seed``; then, with ``icp``,
    point-to-plane ICP at 1.5 v from the RANSAC pose. v = ``voxel_size``, else by ``voxel_rule``: "standard"
    (:func:`standard_voxel_size` of the target: 5 cm indoor, 0.3 m outdoor) or "auto"
    (:func:`auto_voxel_size` of the target). The defaults are the literature's settings."""

    voxel_size: Optional[float] = None
    voxel_rule: str = "standard"
    max_iteration: int = LITERATURE_RANSAC_ITERATIONS
    confidence: float = 0.999
    mutual_filter: bool = False
    icp: bool = True
    seed: int = 0
    name: str = "fpfh_ransac"

    def __post_init__(self) -> None:
        if self.voxel_size is not None and not (np.isfinite(self.voxel_size) and self.voxel_size > 0):
            raise ValueError(f"voxel_size must be a positive number or None, got {self.voxel_size!r}")
        if self.voxel_rule not in VOXEL_RULES:
            raise ValueError(f"voxel_rule must be one of {VOXEL_RULES}, got {self.voxel_rule!r}")

    def voxel(self, tgt_xyz: np.ndarray) -> float:
        """The voxel v used for a pair with target (M, 3) ``tgt_xyz``."""
        if self.voxel_size is not None:
            return float(self.voxel_size)
        return standard_voxel_size(tgt_xyz) if self.voxel_rule == "standard" else auto_voxel_size(tgt_xyz)

    def register(self, src_xyz: np.ndarray, tgt_xyz: np.ndarray,
                 init: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
        """Pose (4, 4) source -> target and wall time (ms, incl. downsampling and features); ``init`` ignored."""
        src, tgt = check_cloud(src_xyz, "source"), check_cloud(tgt_xyz, "target")
        with Timer() as timer:
            pose = fpfh_ransac_pose(src, tgt, self.voxel(tgt), RansacSettings(
                self.max_iteration, self.confidence, self.mutual_filter, self.icp, self.seed))
        return pose, timer.ms


def fast_fpfh_ransac(**params: object) -> FpfhRansac:
    """The faster variant ``fpfh_ransac_fast`` (this project's earlier baseline): automatic voxel, mutual
    filter, at most 100 000 RANSAC iterations, no ICP; ``params`` override any of these."""
    settings = dict(voxel_rule="auto", max_iteration=100_000, mutual_filter=True, icp=False, name="fpfh_ransac_fast")
    return FpfhRansac(**{**settings, **params})
