"""Column reductions of narrow (N, C) arrays.

numpy reduces a C-contiguous (N, 3) array along axis 0 through a strided inner loop that is about
8x slower than reducing each column on its own (3 ms vs 0.4 ms for 120k points here), and point
clouds are exactly that shape; these helpers give the same values the fast way.
"""
from __future__ import annotations

import numpy as np


def column_min(points: np.ndarray) -> np.ndarray:
    """(N, C) array, N > 0 -> (C,) per-column minimum, same dtype (equal to ``points.min(axis=0)``)."""
    return np.array([points[:, c].min() for c in range(points.shape[1])], dtype=points.dtype)


def column_max(points: np.ndarray) -> np.ndarray:
    """(N, C) array, N > 0 -> (C,) per-column maximum, same dtype (equal to ``points.max(axis=0)``)."""
    return np.array([points[:, c].max() for c in range(points.shape[1])], dtype=points.dtype)


def finite_row_mask(points: np.ndarray) -> np.ndarray:
    """(N, C) array -> (N,) bool, True where every coordinate of the row is finite."""
    finite = np.isfinite(points[:, 0])
    for c in range(1, points.shape[1]):
        finite &= np.isfinite(points[:, c])
    return finite
