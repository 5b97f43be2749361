"""Common interface of the baseline registration methods.

Pair methods: ``register(src_xyz, tgt_xyz, init=None) -> (pose, time_ms)`` with src (N, 3) and
tgt (M, 3) float arrays in their own frames, ``pose`` (4, 4) float64 mapping source -> target
(``x_t = R x_s + t``) and the wall time of the call in milliseconds. ``init`` (4, 4) is an initial
guess used by local methods (ICP, GICP) and ignored by global ones.

Odometry methods: ``reset()``, then ``step(scan_xyz, stamp_s) -> (pose, time_ms)`` per scan in
order, ``pose`` = (4, 4) sensor -> odom (odom = the first scan's frame).
:class:`PairwiseOdometry` turns any pair method into one (scan-to-previous-scan chaining with a
constant-velocity initial guess).
"""
from __future__ import annotations

import time
from typing import Optional, Protocol

import numpy as np
from scipy.spatial import cKDTree

from regtr_core.errors import RegistrationInputError
from regtr_core.inference.arrays import finite_row_mask, median_spacing


class PairMethod(Protocol):
    """A pair registration method (see module docstring)."""

    name: str

    def register(self, src_xyz: np.ndarray, tgt_xyz: np.ndarray,
                 init: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]: ...


class OdometryMethod(Protocol):
    """A stateful odometry method fed scans in order (see module docstring)."""

    name: str

    def reset(self) -> None: ...

    def step(self, scan_xyz: np.ndarray, stamp_s: float) -> tuple[np.ndarray, float]: ...


def check_cloud(xyz: np.ndarray, name: str, min_points: int = 8) -> np.ndarray:
    """Validate an (N, 3) cloud; returns its finite rows as float64 (N', 3).

    Raises RegistrationInputError for a wrong shape or fewer than ``min_points`` finite points."""
    arr = np.asarray(xyz)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.dtype.kind not in "fi":
        raise RegistrationInputError(f"{name} must be an (N, 3) numeric array, got {arr.shape} {arr.dtype}")
    arr = arr[finite_row_mask(arr)].astype(np.float64)
    if len(arr) < min_points:
        raise RegistrationInputError(f"{name} has {len(arr)} finite points (< {min_points})")
    return arr


def auto_voxel_size(xyz: np.ndarray, max_samples: int = 2000, seed: int = 0) -> float:
    """Voxel size for a cloud (N, 3): max(bounding-box diagonal / 100, 1.5 x median nearest-neighbour
    spacing, estimated on up to ``max_samples`` random points). 3DMatch fragments -> ~0.04 m, ModelNet -> ~0.1,
    a 100 m lidar scan -> ~1 m."""
    pts = check_cloud(xyz, "cloud", min_points=2)
    diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    size = max(diag / 100.0, 1.5 * median_spacing(pts, max_samples, seed))
    if not size > 0:
        raise RegistrationInputError("cloud has zero extent; cannot choose a voxel size")
    return size


class Timer:
    """Context manager measuring wall time in milliseconds (``.ms`` after exit)."""

    def __enter__(self) -> "Timer":
        self._t0 = time.perf_counter()
        self.ms = 0.0
        return self

    def __exit__(self, *exc: object) -> None:
        self.ms = (time.perf_counter() - self._t0) * 1e3


class PairwiseOdometry:
    """Odometry from a pair method: each scan registered against the previous one, initial guess = the
    previous relative motion (constant velocity), ``T_odom_scan = T_odom_prev @ T_prev_scan``."""

    def __init__(self, method: PairMethod) -> None:
        self.method = method
        self.name = method.name
        self.reset()

    def reset(self) -> None:
        """Forget the previous scan and pose."""
        self._prev: Optional[np.ndarray] = None
        self._pose = np.eye(4)
        self._delta = np.eye(4)

    def step(self, scan_xyz: np.ndarray, stamp_s: float) -> tuple[np.ndarray, float]:
        """Register ``scan_xyz`` (N, 3) against the previous scan; first scan -> identity, 0 ms."""
        scan = check_cloud(scan_xyz, "scan")
        if self._prev is None:
            self._prev = scan
            return self._pose.copy(), 0.0
        delta, ms = self.method.register(scan, self._prev, init=self._delta)
        self._delta = delta
        self._pose = self._pose @ delta
        self._prev = scan
        return self._pose.copy(), ms
