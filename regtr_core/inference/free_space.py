"""Free-space consistency of a registered pair: evidence against a wrong pose that geometry alone misses.

Each cloud is taken to be in its sensor's frame, with the sensor at the origin (the frame a depth camera or
LiDAR driver publishes, and the frame of 3DMatch fragments). A sensor sees along rays from its origin, so the
space between it and the first surface in each direction was observed empty. Under a correct pose the other
cloud's points stay out of that free space, up to noise; a wrong pose that lays one floor or wall onto
another pushes the rest of the cloud into it, even when the planes it matched fit tightly.

Directions are binned on a cube map: six faces of ``bins x bins`` cells (``BINS_PER_FACE`` = 40: about 2.3
degrees at a face's centre). It has no pole, so one binning serves forward-looking cameras and 360-degree
LiDARs. A cell's depth is the range of the nearest point in it. A point of the other cloud violates the free
space when it falls into an occupied cell more than ``margin`` in front of that depth; cells the sensor saw
nothing in (holes, outside its field of view) say nothing. Calibration: docs/ACCEPTANCE.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BINS_PER_FACE", "FreeSpaceTest", "RangeImage", "direction_cells", "free_space_violation"]

BINS_PER_FACE = 40


def direction_cells(points: np.ndarray, bins: int = BINS_PER_FACE) -> tuple[np.ndarray, np.ndarray]:
    """Cube-map cell index (N,) int64 and range (N,) float64 of the (N, 3) points seen from the origin of
    their frame. The face is the axis and sign of the largest coordinate, the cell the other two
    coordinates divided by it, each split into ``bins`` equal intervals of [-1, 1]."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    rows = np.arange(len(pts))
    major = np.argmax(np.abs(pts), axis=1)
    along = pts[rows, major]
    face = 2 * major + (along > 0)
    across = np.stack([pts[rows, (major + 1) % 3], pts[rows, (major + 2) % 3]], axis=1)
    uv = across / np.maximum(np.abs(along), 1e-12)[:, None]
    cell = np.clip(((uv + 1.0) * 0.5 * bins).astype(np.int64), 0, bins - 1)
    return (face * bins + cell[:, 0]) * bins + cell[:, 1], np.linalg.norm(pts, axis=1)


@dataclass(frozen=True)
class RangeImage:
    """The nearest range per occupied cube-map cell of one cloud, seen from its frame's origin.

    cells (K,) int64 sorted cell indices (:func:`direction_cells`); depth (K,) float64 the smallest range
    among the cloud's points in each; bins: cells per face side.
    """

    cells: np.ndarray
    depth: np.ndarray
    bins: int = BINS_PER_FACE

    @classmethod
    def of(cls, points: np.ndarray, bins: int = BINS_PER_FACE) -> "RangeImage":
        """Range image of the (N, 3) points (their own frame, sensor at the origin)."""
        cells, ranges = direction_cells(points, bins)
        order = np.lexsort((ranges, cells))
        cells, ranges = cells[order], ranges[order]
        first = np.r_[True, cells[1:] != cells[:-1]] if len(cells) else np.zeros(0, dtype=bool)
        return cls(cells[first], ranges[first], bins)

    def violation(self, points: np.ndarray, margin: float) -> float:
        """Fraction of the (N, 3) points (this image's frame) that fall into an occupied cell more than
        ``margin`` in front of its depth, among those that fall into an occupied cell (0.0 when none does)."""
        cells, ranges = direction_cells(points, self.bins)
        if not len(self.cells) or not len(cells):
            return 0.0
        at = np.minimum(np.searchsorted(self.cells, cells), len(self.cells) - 1)
        seen = self.cells[at] == cells
        if not seen.any():
            return 0.0
        return float(np.count_nonzero(seen & (ranges < self.depth[at] - margin)) / np.count_nonzero(seen))


class FreeSpaceTest:
    """The free-space violation of any pose between two fixed clouds (range images built once).

    src (N, 3) source frame, tgt (M, 3) target frame, each with its sensor at the origin; margin: depth
    tolerance, same units. Calling it with a (4, 4) pose (source -> target, ``x_t = R x_s + t``) returns the
    larger of the two clouds' violations (in [0, 1]; 0 = consistent): the source checked against the target's
    range image, and the target, moved by the inverse pose, against the source's. ValueError for another
    shape or non-finite values. Each pose's answer is kept (the registrar asks again for the pose it returns).
    """

    def __init__(self, src: np.ndarray, tgt: np.ndarray, margin: float, bins: int = BINS_PER_FACE) -> None:
        self.src = _checked("src", src, "(N, 3)")
        self.tgt = _checked("tgt", tgt, "(M, 3)")
        self.margin = margin
        self.src_image = RangeImage.of(self.src, bins)
        self.tgt_image = RangeImage.of(self.tgt, bins)
        self._answers: dict[bytes, float] = {}

    def __call__(self, pose: np.ndarray) -> float:
        pose = _checked("pose", pose, "(4, 4)")
        key = pose.tobytes()
        if key not in self._answers:
            rot, trans = pose[:3, :3], pose[:3, 3]
            self._answers[key] = max(self.tgt_image.violation(self.src @ rot.T + trans, self.margin),
                                     self.src_image.violation((self.tgt - trans) @ rot, self.margin))
        return self._answers[key]


def free_space_violation(src: np.ndarray, tgt: np.ndarray, pose: np.ndarray, margin: float,
                         bins: int = BINS_PER_FACE) -> float:
    """:class:`FreeSpaceTest` of one pose: the larger of the two clouds' free-space violations under ``pose``
    (4, 4) source -> target (src (N, 3) source frame, tgt (M, 3) target frame, sensors at their origins)."""
    return FreeSpaceTest(src, tgt, margin, bins)(pose)


def _checked(name: str, arr: np.ndarray, shape: str) -> np.ndarray:
    """``arr`` as float64, ValueError unless it is a finite (4, 4) pose or (N, 3) cloud as ``shape`` says."""
    arr = np.asarray(arr, dtype=np.float64)
    ok_shape = arr.shape == (4, 4) if name == "pose" else (arr.ndim == 2 and arr.shape[1] == 3)
    if not ok_shape:
        raise ValueError(f"free_space_violation: {name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"free_space_violation: {name} has NaN or infinite values")
    return arr
