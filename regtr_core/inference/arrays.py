"""Column reductions of narrow (N, C) arrays, and the point spacing of a cloud.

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


def median_spacing(points: np.ndarray, max_samples: int = 2000, seed: int = 0) -> float:
    """Median nearest-neighbour distance of an (N, 3) surface cloud (N >= 2), estimated on up to
    ``max_samples`` random points and corrected back to the full density (surface clouds: spacing
    scales with density^(-1/2))."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    sample = points[rng.choice(len(points), size=min(len(points), max_samples), replace=False)]
    dist, _ = cKDTree(sample).query(sample, k=2)
    return float(np.median(dist[:, 1])) * float(np.sqrt(len(sample) / len(points)))
