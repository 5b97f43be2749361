"""Local map for scan-to-map odometry: points with normals in the odom frame on a fixed voxel grid.

The map keeps at most one point per cell of edge ``cell`` (the oldest one: a cell, once observed, is
not overwritten, so the map does not drift with the newest scan) and only points within ``max_range``
of the latest sensor position. Cells are labelled on a grid fixed in the odom frame (origin at odom's
origin), so labels stay valid as the sensor moves. No torch, no ROS.
"""
from __future__ import annotations

import numpy as np

# 21 bits per axis: +-2^20 cells around odom's origin (10^6 cells of 0.5 m = +-500 km).
_AXIS_BITS = 21
_AXIS_OFFSET = 1 << (_AXIS_BITS - 1)


def cell_labels(points: np.ndarray, cell: float) -> np.ndarray:
    """(N,) int64 label of the grid cell (edge ``cell``, origin at 0) of each row of (N, 3) ``points``;
    equal labels = same cell. Coordinates beyond +-2^20 cells wrap (far outside any local map)."""
    idx = np.floor(np.asarray(points, dtype=np.float64) / cell).astype(np.int64) + _AXIS_OFFSET
    idx &= (1 << _AXIS_BITS) - 1
    return (idx[:, 0] << (2 * _AXIS_BITS)) | (idx[:, 1] << _AXIS_BITS) | idx[:, 2]


class VoxelMap:
    """Points (M, 3) float64 and unit normals (M, 3) float64 in the odom frame, one per occupied cell.

    cell: grid edge (odom units); max_range: points farther than this from the sensor position given to
    :meth:`add` are dropped (> 0).
    """

    def __init__(self, cell: float, max_range: float) -> None:
        if not (cell > 0 and max_range > 0):
            raise ValueError(f"cell and max_range must be > 0, got {cell}, {max_range}")
        self.cell = float(cell)
        self.max_range = float(max_range)
        self.clear()

    def clear(self) -> None:
        """Remove every point."""
        self.points = np.zeros((0, 3))
        self.normals = np.zeros((0, 3))
        self._labels = np.zeros(0, dtype=np.int64)  # sorted labels of the points' cells

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def fresh_rows(self, points: np.ndarray) -> np.ndarray:
        """Sorted rows of (K, 3) odom-frame ``points`` that would be inserted: the first point of each cell
        the map does not occupy yet."""
        fresh_labels, first = np.unique(cell_labels(points, self.cell), return_index=True)
        if len(self._labels):
            pos = np.minimum(np.searchsorted(self._labels, fresh_labels), len(self._labels) - 1)
            first = first[self._labels[pos] != fresh_labels]
        return np.sort(first)

    def add(self, points: np.ndarray, normals: np.ndarray, sensor_position: np.ndarray) -> int:
        """Insert (K, 3) odom-frame ``points`` with their (K, 3) ``normals`` into the cells not yet
        occupied (one per cell, the first in row order), then drop points beyond ``max_range`` of
        ``sensor_position`` (3,). Returns the number of points inserted."""
        first = self.fresh_rows(points)
        new_points = np.concatenate([self.points, np.asarray(points, np.float64)[first]])
        new_normals = np.concatenate([self.normals, np.asarray(normals, np.float64)[first]])
        near = np.einsum("ij,ij->i", new_points - sensor_position, new_points - sensor_position) \
            <= self.max_range ** 2
        self.points, self.normals = new_points[near], new_normals[near]
        self._labels = np.sort(cell_labels(self.points, self.cell))
        return int(first.shape[0])
