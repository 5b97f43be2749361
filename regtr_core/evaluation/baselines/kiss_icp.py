"""Odometry baseline: KISS-ICP (PyPI ``kiss-icp``), fed scans in order (parameters in docs/BASELINES.md)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from regtr_core.evaluation.baselines.base import Timer, auto_voxel_size, check_cloud


@dataclass
class KissIcpOdometry:
    """KISS-ICP with its default adaptive threshold and voxel-hash map; no deskewing (bag clouds carry no
    per-point times). ``voxel_size`` None = :func:`auto_voxel_size` of the first scan (KISS-ICP's own
    default would be max_range / 100); ``max_range`` / ``min_range`` crop scans (sensor units)."""

    voxel_size: Optional[float] = None
    max_range: float = 100.0
    min_range: float = 0.0
    max_points_per_voxel: int = 20
    num_threads: int = 2
    name: str = "kiss_icp"
    _odom: Any = field(default=None, init=False, repr=False)

    def reset(self) -> None:
        """Drop the map and pose; the next scan starts a new odom frame."""
        self._odom = None

    def _make(self, first_scan: np.ndarray) -> Any:
        from kiss_icp.config import KISSConfig
        from kiss_icp.kiss_icp import KissICP

        config = KISSConfig()
        config.data.deskew = False
        config.data.max_range = self.max_range
        config.data.min_range = self.min_range
        config.mapping.voxel_size = float(self.voxel_size or auto_voxel_size(first_scan))
        config.mapping.max_points_per_voxel = self.max_points_per_voxel
        config.registration.max_num_threads = self.num_threads
        return KissICP(config)

    def step(self, scan_xyz: np.ndarray, stamp_s: float) -> tuple[np.ndarray, float]:
        """Register one scan (N, 3) -> (pose (4, 4) sensor -> odom, wall time ms)."""
        scan = check_cloud(scan_xyz, "scan")
        with Timer() as timer:
            if self._odom is None:
                self._odom = self._make(scan)
            self._odom.register_frame(scan, np.zeros(0))
        return np.array(self._odom.last_pose, dtype=np.float64), timer.ms
