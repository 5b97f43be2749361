"""Training augmentation aimed at a change of depth sensor and at lower overlap (issue #24, item 2).

Each cloud of a pair is degraded on its own, in its own sensor frame (the sensor at the origin, as the
fragments of ``3dmatch_real`` and the caches built from them are), the way another RGB-D camera or another
view would see the same surfaces:

* **range noise**: each point moves along its ray by N(0, (σ r² / r̄)²), σ ~ U[0, ``range_noise``] per
  cloud, r the point's range and r̄ the cloud's median range (structured-light and stereo depth noise
  grows with the square of the range);
* **disparity quantisation**: the inverse range is rounded to steps of q / r̄, q ~ U[0, ``disparity_step``]
  per cloud (the layering of a depth camera's integer disparities; q is the relative range step at r̄);
* **density**: a random fraction U[``keep_min``, 1] of the points is kept (a coarser or sparser sensor);
* **holes**: up to ``holes`` balls of radius ``hole_radius`` around random points are emptied (dark,
  shiny or out-of-range surfaces);
* **partial view**: with probability ``crop_prob`` only the points on one side of a random plane are kept,
  a fraction U[``crop_keep``, 1] of the cloud (a narrower field of view, and pairs of lower overlap).

The ground-truth overlap masks are recomputed at ``overlap_radius`` (the radius the cache was built with,
training units). A degraded pair with fewer than ``min_overlap_points`` overlapping points on either side
is not used: the stored pair is returned unchanged, so every training sample keeps a correspondence signal.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from regtr_core.training.datasets.transforms import Sample, with_overlap

__all__ = ["SensorShift", "sensor_shift"]


@dataclass(frozen=True)
class SensorShift:
    """Strengths of :func:`sensor_shift` (module docstring); every default is "off" except the radius."""

    overlap_radius: float
    range_noise: float = 0.0
    disparity_step: float = 0.0
    keep_min: float = 1.0
    holes: int = 0
    hole_radius: float = 0.0
    crop_prob: float = 0.0
    crop_keep: float = 1.0
    min_overlap_points: int = 16

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise ValueError(f"augment.sensor.{f.name} must be a finite number, got {value!r}")
        checks = {
            "overlap_radius": self.overlap_radius > 0,
            "range_noise": 0 <= self.range_noise < 0.5,
            "disparity_step": 0 <= self.disparity_step < 0.5,
            "keep_min": 0 < self.keep_min <= 1,
            "holes": self.holes >= 0,
            "hole_radius": self.hole_radius >= 0,
            "crop_prob": 0 <= self.crop_prob <= 1,
            "crop_keep": 0 < self.crop_keep <= 1,
            "min_overlap_points": self.min_overlap_points >= 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"augment.sensor.{name} is out of range: {getattr(self, name)!r}")

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any]) -> "SensorShift":
        """From a run file's ``augment.sensor`` mapping; unknown keys and a missing radius raise ValueError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ValueError(f"augment.sensor has unknown keys {unknown}; known: {sorted(known)}")
        if "overlap_radius" not in options:
            raise ValueError("augment.sensor needs overlap_radius (the radius the cache was built with)")
        return cls(**options)


def _degraded_cloud(xyz: np.ndarray, rng: np.random.Generator, shift: SensorShift) -> np.ndarray:
    """(N, 3) float32 points of one cloud in its sensor frame -> the kept, moved points, (K, 3) float32."""
    if not len(xyz):
        return xyz.astype(np.float32)
    xyz = xyz.astype(np.float64)
    ranges = np.linalg.norm(xyz, axis=1)
    usable = ranges > 0
    if usable.any():
        median = float(np.median(ranges[usable]))
        noise = rng.normal(size=len(xyz)) * rng.uniform(0, shift.range_noise) * ranges**2 / median
        new_ranges = np.maximum(ranges + noise, 0.1 * ranges)
        step = rng.uniform(0, shift.disparity_step) / median
        if step > 0:
            disparity = np.round(1.0 / np.maximum(new_ranges, 1e-9) / step) * step
            new_ranges = np.where(disparity > 0, 1.0 / np.maximum(disparity, 1e-12), new_ranges)
        xyz = xyz * np.where(usable, new_ranges / np.where(usable, ranges, 1.0), 1.0)[:, None]
    keep = rng.random(len(xyz)) < rng.uniform(shift.keep_min, 1.0)
    if shift.holes and shift.hole_radius > 0:
        for centre in xyz[rng.integers(0, len(xyz), size=rng.integers(0, shift.holes + 1))]:
            keep &= np.linalg.norm(xyz - centre, axis=1) > shift.hole_radius
    if rng.random() < shift.crop_prob:
        direction = rng.normal(size=3)
        heights = xyz @ (direction / np.linalg.norm(direction))
        keep &= heights <= np.quantile(heights, rng.uniform(shift.crop_keep, 1.0))
    return xyz[keep].astype(np.float32)


def sensor_shift(sample: Sample, rng: np.random.Generator, shift: SensorShift) -> Sample:
    """``sample`` with both clouds degraded independently (module docstring) and its overlap recomputed.

    ``sample``: a pair sample (``transforms``) whose clouds are in their sensors' frames. The pose is
    unchanged: every change moves points along their own rays or removes them.
    """
    out = dict(sample)
    for side in ("src", "tgt"):
        out[f"{side}_xyz"] = _degraded_cloud(sample[f"{side}_xyz"], rng, shift)
        if len(out[f"{side}_xyz"]) < max(shift.min_overlap_points, 1):
            return sample
    out = with_overlap(out, shift.overlap_radius)
    if min(out["src_overlap"].sum(), out["tgt_overlap"].sum()) < shift.min_overlap_points:
        return sample
    return out
