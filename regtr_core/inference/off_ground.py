"""The points of a LiDAR sweep that stand off the ground: what the search scores its runs by.

Two sweeps of one sensor on a uniform straight road fit each other best where their sensors coincide: the ground
disc around the sensor and both sides of the road match there, whatever the true distance between them. A search
scored by the fit of every point can then lay a sweep taken 25-30 m away onto the target's own sensor position
(docs/ACCEPTANCE.md, "A second, larger draw"). Scored by the fit of the points above the ground (poles, trees,
cars, walls, kerbs), the coincident ground no longer counts, and the right pose wins.

Ground is estimated per vertical column of the sweep, in its own sensor frame (z up, as LiDAR drivers publish): a
point is off the ground when it lies more than ``HEIGHT_VOXELS`` above the lowest point of its ``COLUMN_VOXELS`` x
``COLUMN_VOXELS`` column (lengths in level-0 voxels; 0.5 m and 4 m for a sweep with the bundled lidar model). Chosen
on the development sets (synthetic streets, the Livox sequences), docs/ACCEPTANCE.md.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

__all__ = ["COLUMN_VOXELS", "HEIGHT_VOXELS", "MIN_POINTS", "off_ground_mask", "off_ground_points"]

#: side of the square xy columns whose lowest point is taken as the ground, in level-0 voxels
COLUMN_VOXELS = 4.0
#: a point this many level-0 voxels or less above its column's lowest point is ground
HEIGHT_VOXELS = 0.5
#: with fewer points off the ground, a sweep has too little structure to score by (all points score instead)
MIN_POINTS = 10


def off_ground_mask(points: np.ndarray, voxel: float) -> np.ndarray:
    """(N,) bool: which of the (N, 3) ``points`` (their sensor frame, z up) lie more than ``HEIGHT_VOXELS`` *
    ``voxel`` above the lowest point of their ``COLUMN_VOXELS`` * ``voxel`` xy column (module docstring). Points
    must be finite; ``voxel`` > 0 (the points' units)."""
    if not voxel > 0:
        raise ValueError(f"off_ground_mask: voxel must be positive, got {voxel}")
    xyz = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not len(xyz):
        return np.zeros(0, dtype=bool)
    columns = np.floor(xyz[:, :2] / (COLUMN_VOXELS * voxel)).astype(np.int64)
    _, column_of = np.unique(columns, axis=0, return_inverse=True)
    column_of = column_of.reshape(-1)
    lowest = np.full(int(column_of.max()) + 1, np.inf)
    np.minimum.at(lowest, column_of, xyz[:, 2])
    return xyz[:, 2] > lowest[column_of] + HEIGHT_VOXELS * voxel


def off_ground_points(points: np.ndarray, voxel: float) -> Optional[np.ndarray]:
    """(K,) int64 indices of the (N, 3) ``points`` that lie off the ground (:func:`off_ground_mask`), or None
    when fewer than ``MIN_POINTS`` do (nothing to score by but the ground)."""
    rows = np.flatnonzero(off_ground_mask(points, voxel))
    return rows if len(rows) >= MIN_POINTS else None
