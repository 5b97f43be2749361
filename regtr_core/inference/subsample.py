"""Input clouds to registration points: finite rows, subsampled to a point budget (random or voxel grid)."""
from __future__ import annotations

import numpy as np

from regtr_core.inference.arrays import column_max, column_min, finite_row_mask
from regtr_core.errors import RegistrationInputError
from regtr_core.inference.scale import occupied_voxels, solve_for_count, voxel_keys

SUBSAMPLE_METHODS = ("random", "voxel")
# Voxel subsampling aims at this fraction of max_points (the count solver lands within 1 % of it).
_VOXEL_AIM = 0.97


def finite_points(xyz: np.ndarray, min_points: int, frame_id: str = "") -> np.ndarray:
    """Finite rows of ``xyz`` (N, 3) floats, any frame, as (M, 3) float32 (no subsampling).

    Raises RegistrationInputError (not (N, 3) floats, fewer than ``min_points`` finite rows; the message names
    ``frame_id``)."""
    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or xyz.dtype.kind != "f":
        raise RegistrationInputError(f"cloud must be (N, 3) floats, got {xyz.shape} {xyz.dtype}")
    xyz = xyz[finite_row_mask(xyz)].astype(np.float32, copy=False)
    if xyz.shape[0] < min_points:
        raise RegistrationInputError(
            f"cloud in frame {frame_id!r} has {xyz.shape[0]} finite points (< min_points {min_points})")
    return xyz


def voxel_indices(xyz: np.ndarray, cell: float) -> np.ndarray:
    """Sorted row indices of the first point of every occupied ``cell``-sized voxel of (N, 3) ``xyz``
    (the voxel rule of ``regtr_core.inference.scale``)."""
    _, first = np.unique(voxel_keys(xyz, cell), return_index=True)
    return np.sort(first)


def voxel_subsample(xyz: np.ndarray, max_points: int) -> np.ndarray:
    """Rows of (N, 3) ``xyz`` (order kept): the first point of every voxel of a cubic grid with at
    most ``max_points`` occupied cells and, where the data allow, about 96-98 % of that
    (N > max_points >= 1).  The cell comes from ``regtr_core.inference.scale.solve_for_count`` (the bundled
    model's input-scale search) on ``occupied_voxels``, so thin structures (a LiDAR sweep is mostly
    surfaces) keep close to ``max_points``; clouds with fewer distinct points keep all of them.
    """
    extent = float(np.max(column_max(xyz) - column_min(xyz)))
    if extent <= 0.0:
        return xyz[:1]
    try:  # scale s = 1 / cell
        cell = 1.0 / solve_for_count(lambda s: float(occupied_voxels(xyz, 1.0 / s)), _VOXEL_AIM * max_points,
                                     max_points ** (1.0 / 3.0) / extent, extent)
    except RegistrationInputError:  # fewer distinct points than that: keep every distinct point
        return xyz[np.sort(np.unique(xyz, axis=0, return_index=True)[1])]
    kept = voxel_indices(xyz, cell)
    while kept.shape[0] > max_points:  # only if the solver stopped on a bracket narrower than a count step
        cell *= 1.01
        kept = voxel_indices(xyz, cell)
    return xyz[kept]


def subsample(xyz: np.ndarray, max_points: int, method: str, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) -> (min(N, max_points), 3) rows of ``xyz`` (order kept); ``max_points`` 0 = unchanged.

    "random": a seeded uniform draw; "voxel": :func:`voxel_subsample` (at most ``max_points``).
    """
    if max_points <= 0 or xyz.shape[0] <= max_points:
        return xyz
    if method == "voxel":
        return voxel_subsample(xyz, max_points)
    keep = np.sort(rng.choice(xyz.shape[0], size=max_points, replace=False))
    return xyz[keep]
