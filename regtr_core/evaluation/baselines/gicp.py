"""Local baseline: Generalized ICP from the small_gicp package (parameters in docs/BASELINES.md)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import small_gicp

from regtr_core.evaluation.baselines.base import Timer, auto_voxel_size, check_cloud


@dataclass
class SmallGicp:
    """small_gicp.align(registration_type="GICP") from ``init`` (identity if None): downsampling
    resolution v (None = :func:`auto_voxel_size` of the target), correspondence distance
    ``max_correspondence_factor`` x v, ``max_iterations``, ``num_threads``."""

    voxel_size: Optional[float] = None
    max_correspondence_factor: float = 3.0
    max_iterations: int = 50
    num_threads: int = 2
    name: str = "gicp"

    def register(self, src_xyz: np.ndarray, tgt_xyz: np.ndarray,
                 init: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
        """Pose (4, 4) source -> target (small_gicp's T_target_source) and wall time (ms)."""
        src, tgt = check_cloud(src_xyz, "source"), check_cloud(tgt_xyz, "target")
        with Timer() as timer:
            v = self.voxel_size or auto_voxel_size(tgt)
            result = small_gicp.align(
                tgt, src, init_T_target_source=np.eye(4) if init is None else np.asarray(init, dtype=np.float64),
                registration_type="GICP", downsampling_resolution=v,
                max_correspondence_distance=self.max_correspondence_factor * v,
                num_threads=self.num_threads, max_iterations=self.max_iterations)
        return np.array(result.T_target_source, dtype=np.float64), timer.ms
