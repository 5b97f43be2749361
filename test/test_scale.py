"""Automatic input-scale estimation (regtr_core.inference.scale): the documented rule, invariances, errors."""
from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from regtr_core.errors import RegistrationInputError
from regtr_core.pointcloud_io import load_points
from regtr_core.inference.scale import estimate_scale, occupied_voxels


def occupied(points: np.ndarray, voxel: float) -> int:
    """Occupied cells of a voxel grid anchored at the cloud's minimum corner (the documented rule)."""
    cells = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
    return len(np.unique(cells, axis=0))


@pytest.fixture(scope="module")
def fragments(shared_dir):
    frag = shared_dir / "conformance" / "data" / "indoor" / "test" / "7-scenes-redkitchen"
    return load_points(frag / "cloud_bin_0.pth"), load_points(frag / "cloud_bin_5.pth")


def plane_scan(n: int, size: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, size, size=(n, 2))
    return np.column_stack([xy, 0.01 * size * rng.normal(size=n)]).astype(np.float32)


@pytest.mark.parametrize("target", [50, 400, 3000])
def test_reaches_target_count(fragments, target):
    src, tgt = fragments
    s = estimate_scale(src, tgt, coarse_voxel=0.2, target_coarse_points=target)
    mean = (occupied(src.astype(np.float64) * s, 0.2) + occupied(tgt.astype(np.float64) * s, 0.2)) / 2
    assert abs(mean - target) <= 0.02 * target + 1


def test_metric_input_at_training_scale_is_about_one(fragments):
    """Target = the clouds' own count at the voxel (how training metadata is made): s ~ 1."""
    src, tgt = fragments
    assert occupied_voxels(src, 0.2) == occupied(src.astype(np.float64), 0.2)
    target = (occupied_voxels(src, 0.2) + occupied_voxels(tgt, 0.2)) // 2
    assert estimate_scale(src, tgt, 0.2, target) == pytest.approx(1.0, rel=0.05)
    with pytest.raises(ValueError):
        occupied_voxels(src, 0.0)


@pytest.mark.parametrize("unit", [1e-3, 0.3048, 100.0])
def test_unit_invariance(fragments, unit):
    """Expressing the input in other units divides the factor by the same number (within the
    1 % count tolerance of the search)."""
    src, tgt = fragments
    base = estimate_scale(src, tgt, 0.2, 500)
    scaled = estimate_scale(src / np.float32(unit), tgt / np.float32(unit), 0.2, 500)
    assert scaled / unit == pytest.approx(base, rel=0.03)


def test_translation_invariance_and_tensor_input():
    src, tgt = plane_scan(4000, 10.0, 1), plane_scan(3000, 10.0, 2)
    s = estimate_scale(src, tgt, 0.5, 200)
    shifted = estimate_scale(src + 1000, torch.from_numpy(tgt - 50), 0.5, 200)
    assert shifted == pytest.approx(s, rel=0.03)


def test_larger_target_needs_larger_scale():
    src, tgt = plane_scan(5000, 2.0, 3), plane_scan(5000, 2.0, 4)
    factors = [estimate_scale(src, tgt, 0.1, n) for n in (20, 100, 500, 2000)]
    assert all(a < b for a, b in zip(factors, factors[1:]))


def test_fast_enough(fragments):
    src, tgt = fragments
    estimate_scale(src, tgt, 0.2, 375)
    start = time.perf_counter()
    estimate_scale(src, tgt, 0.2, 375)
    assert time.perf_counter() - start < 1.0  # a few ms on an idle core; generous for shared CI


def test_unreachable_target_raises():
    pts = np.random.default_rng(0).normal(size=(100, 3))
    with pytest.raises(RegistrationInputError, match="no input scale"):
        estimate_scale(pts, pts, 0.1, 500)
    dup = np.repeat(pts[:10], 30, axis=0)  # 300 points but only 10 distinct
    with pytest.raises(RegistrationInputError, match="distinct"):
        estimate_scale(dup, dup, 0.1, 200)


def test_single_point_clouds():
    one = np.ones((5, 3))
    assert estimate_scale(one, one, 0.1, 1) == 1.0
    with pytest.raises(RegistrationInputError, match="identical"):
        estimate_scale(one, one, 0.1, 2)


@pytest.mark.parametrize("bad", [np.zeros((0, 3)), np.zeros((4, 2)), np.array([[0, 0, np.nan]] * 4)])
def test_bad_clouds(bad):
    good = np.random.default_rng(0).normal(size=(100, 3))
    with pytest.raises(RegistrationInputError):
        estimate_scale(bad, good, 0.1, 10)


@pytest.mark.parametrize("voxel, target", [(0.0, 10), (-1.0, 10), (float("nan"), 10), (0.1, 0)])
def test_bad_parameters(voxel, target):
    pts = np.random.default_rng(0).normal(size=(100, 3))
    with pytest.raises(ValueError):
        estimate_scale(pts, pts, voxel, target)
