"""Automatic input-scale estimation for models trained at one fixed scale.

A REGTR model sees the world through its voxel pyramid: trained at one scale, it expects about
the same number of coarsest-level points (keypoints) per cloud as during training.  For inputs
in other units or of other sizes (a LiDAR sweep of 100 m, a table-top scan of 1 m) we therefore
rescale both clouds by one factor ``s`` before registration (and undo it on the translation).

Rule (documented contract, used when a checkpoint's metadata holds
``input_scaling = {"mode": "auto", "coarse_voxel": v, "target_coarse_points": n}``):

    count(s) = mean over the two clouds of the number of occupied cells of the voxel grid of
               size v laid over the scaled cloud s·P (grid origin at the cloud's minimum corner,
               cell = floor((s·p − min(s·P)) / v) per axis, float64);
    s*       = the factor with count(s*) ≈ n, found by bracketing and bisection on log s.

count(s) grows with s (roughly like s² for surfaces), from 1 (everything in one cell) to the
number of distinct points; the search stops when count is within 1 % of n (or the bracket is
narrower than 0.1 %).  A pilot solve on strided subsets (at most 16 384 points per cloud) starts
the full-cloud search within ~15 %, so the full clouds need two to four counts.
Both clouds get the same factor, so their relative geometry is kept.

This is one voxelisation at v, not the pyramid's cascade, so n is not exactly the keypoint count:
choose v (e.g. the voxel that builds the coarsest level) and set n to the mean of
:func:`occupied_voxels` over the training clouds at v, which makes s ≈ 1 on training-like input.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from regtr_core.inference.arrays import column_max, column_min
from regtr_core.errors import RegistrationInputError

_REL_TOL = 0.01
_BRACKET_TOL = 1e-3
_MAX_STEPS = 60
_MAX_CELLS = 1e15  # cells per axis beyond which int64 voxel keys could overflow
_PILOT_POINTS = 16384  # points per cloud of the pilot solve


def _as_cloud(points: object, name: str) -> np.ndarray:
    """(N, 3) float64 copy of points shifted to its minimum corner; raise on bad input."""
    if hasattr(points, "detach"):  # torch tensor, without importing torch here
        points = points.detach().cpu().numpy()
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise RegistrationInputError(f"{name} must be a non-empty (N, 3) array, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise RegistrationInputError(f"{name} contains NaN or infinite coordinates")
    return arr - column_min(arr)


def _check_voxel(voxel: float) -> None:
    if not (math.isfinite(voxel) and voxel > 0):
        raise ValueError(f"voxel must be a positive number, got {voxel}")


def occupied_voxels(points: object, voxel: float) -> int:
    """Occupied cells of a voxel grid of edge ``voxel`` over one (N, 3) cloud (the rule above, s = 1)."""
    _check_voxel(voxel)
    return _occupied(_as_cloud(points, "points"), 1.0, voxel)


def voxel_keys(points: object, voxel: float) -> np.ndarray:
    """(N,) int64 label of the voxel of every row of one (N, 3) cloud under the rule above (s = 1,
    edge ``voxel``, grid origin at the cloud's minimum corner); equal labels = same voxel."""
    _check_voxel(voxel)
    return _voxel_keys(_as_cloud(points, "points"), 1.0, voxel)[0]


def _voxel_keys(shifted: np.ndarray, scale: float, voxel: float) -> tuple[np.ndarray, float]:
    """(N,) int64 linear voxel index of every row of ``scale * shifted`` (shifted >= 0) and the number of
    cells of the grid; grids too large for int64 indices are relabelled by ``np.unique`` (the number is
    then the count of occupied cells)."""
    cells = (shifted * (scale / voxel)).astype(np.int64)  # truncation = floor, as shifted >= 0
    dims = column_max(cells) + 1
    n_cells = float(np.prod(dims.astype(np.float64)))
    if n_cells >= 2.0 ** 62:
        _, labels = np.unique(cells, axis=0, return_inverse=True)
        return labels.reshape(-1), float(labels.max() + 1)
    return cells[:, 0] + dims[0] * (cells[:, 1] + dims[1] * cells[:, 2]), n_cells


def _occupied(shifted: np.ndarray, scale: float, voxel: float) -> int:
    """Number of occupied voxels of size ``voxel`` for ``scale * shifted`` (shifted >= 0)."""
    keys, n_cells = _voxel_keys(shifted, scale, voxel)
    if n_cells <= 8 * keys.size:  # small grid: occupancy mask instead of a sort
        mask = np.zeros(int(n_cells), dtype=bool)
        mask[keys] = True
        return int(np.count_nonzero(mask))
    keys.sort()  # counting changes in the sorted keys is ~10x faster than np.unique here
    return int(np.count_nonzero(keys[1:] != keys[:-1])) + 1


def estimate_scale(points_src: object, points_tgt: object, coarse_voxel: float,
                   target_coarse_points: int) -> float:
    """Factor s so that the clouds multiplied by s hold about ``target_coarse_points`` occupied
    voxels of size ``coarse_voxel`` per cloud (mean of the two; see the module docstring).

    points_src, points_tgt: (N, 3) / (M, 3) arrays or tensors, any common frame and unit.
    coarse_voxel: voxel edge in the model's training units (> 0).
    target_coarse_points: wanted occupied voxels per cloud (>= 1).
    Returns s > 0 (multiply the input coordinates by s; divide the estimated translation by s).
    Raises RegistrationInputError when the clouds have fewer (distinct) points than the target
    (no scale can reach it) or the input is malformed; ValueError for bad parameters.
    """
    if not (math.isfinite(coarse_voxel) and coarse_voxel > 0):
        raise ValueError(f"coarse_voxel must be a positive number, got {coarse_voxel}")
    if int(target_coarse_points) < 1:
        raise ValueError(f"target_coarse_points must be >= 1, got {target_coarse_points}")
    target = float(target_coarse_points)
    clouds = (_as_cloud(points_src, "points_src"), _as_cloud(points_tgt, "points_tgt"))
    if (clouds[0].shape[0] + clouds[1].shape[0]) / 2.0 < target:
        raise RegistrationInputError(
            f"the clouds have {clouds[0].shape[0]} and {clouds[1].shape[0]} points, fewer on average than "
            f"the {target_coarse_points} coarse points the model expects; no input scale reaches that")
    extent = max(float(c.max()) for c in clouds)
    if extent == 0.0:  # every point identical: one voxel at any scale
        if target > 1:
            raise RegistrationInputError("all points are identical (one distinct point); no input scale "
                                         f"reaches {target_coarse_points} coarse points")
        return 1.0

    pilots = tuple(c[::math.ceil(c.shape[0] / _PILOT_POINTS)] for c in clouds)

    def counter(pair: tuple[np.ndarray, np.ndarray]) -> Callable[[float], float]:
        return lambda scale: (_occupied(pair[0], scale, coarse_voxel) + _occupied(pair[1], scale, coarse_voxel)) / 2.0

    # a pilot solve on strided subsets (cheap: the count of a few hundred coarse cells barely
    # depends on the density) is where the search on the full clouds starts
    pilot = solve_for_count(counter(pilots), target, coarse_voxel / extent, extent / coarse_voxel)
    return solve_for_count(counter(clouds), target, pilot, extent / coarse_voxel)


def solve_for_count(count: Callable[[float], float], target: float, start: float,
                    cells_per_unit_scale: float) -> float:
    """Scale s with ``count(s)`` within 1 % of ``target``, for any voxel count that grows with s.

    count: occupied cells as a function of the scale; start: first scale tried (> 0);
    cells_per_unit_scale: grid cells per axis at s = 1 (the search gives up with
    RegistrationInputError once ``s * cells_per_unit_scale`` exceeds 1e15 cells per axis and the
    count is still below the target: the points are too few or too coincident).

    Bracketing: from ``start``, steps of ``sqrt(target / count)`` (count ~ s^2 for surfaces; 2 %
    overshoot, at most x16) until one scale below and one above the target are known, returning
    as soon as a count is close enough; then bisection on log s placed by log-log interpolation.
    """
    def close(c: float) -> bool:
        return abs(c - target) <= _REL_TOL * target

    below: tuple[float, float] | None = None
    above: tuple[float, float] | None = None
    scale = start
    while below is None or above is None:
        c = count(scale)
        if close(c):
            return scale
        if c < target:
            below = (scale, c)
            if scale * cells_per_unit_scale > _MAX_CELLS:  # every distinct point has its own cell by now
                raise RegistrationInputError(
                    f"the clouds have too few distinct points (about {c:.0f} per cloud) for the "
                    f"{target:.0f} coarse points the model expects; no input scale reaches that")
        else:
            above = (scale, c)
        step = math.sqrt(target / max(c, 1.0)) * (1.02 if c < target else 0.98)
        scale *= min(16.0, max(1.0 / 16.0, step))
    (lo, c_lo), (hi, c_hi) = below, above
    # the split is kept inside the central 80 % of the bracket so that the bracket always shrinks
    for _ in range(_MAX_STEPS):
        if hi / lo < 1.0 + _BRACKET_TOL:
            return hi
        frac = math.log(target / c_lo) / math.log(c_hi / c_lo) if c_hi > c_lo else 0.5
        mid = lo * (hi / lo) ** min(0.9, max(0.1, frac))
        c_mid = count(mid)
        if close(c_mid):
            return mid
        if c_mid < target:
            lo, c_lo = mid, c_mid
        else:
            hi, c_hi = mid, c_mid
    return math.sqrt(lo * hi)
