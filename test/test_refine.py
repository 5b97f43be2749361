"""ICP refinement of REGTR poses (regtr_core.refine) and its use by Registrar.register."""
from __future__ import annotations

import numpy as np
import pytest

from regtr_core.refine import inlier_fraction, point_to_plane_icp, target_normals
from regtr_core.registrar import Registrar


def rigid(angle_deg: float, axis: np.ndarray, translation: np.ndarray) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    a = np.radians(angle_deg)
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    pose = np.eye(4)
    pose[:3, :3] = np.eye(3) + np.sin(a) * skew + (1 - np.cos(a)) * skew @ skew
    pose[:3, 3] = translation
    return pose


def room(n_side: int = 30) -> np.ndarray:
    """(N, 3) float32 points on the floor and three walls of a 3 x 4 x 2.5 box (metres)."""
    u, v = np.meshgrid(np.linspace(0, 1, n_side), np.linspace(0, 1, n_side))
    u, v = u.ravel(), v.ravel()
    floor = np.stack([3 * u, 4 * v, 0 * u], 1)
    wall_x = np.stack([0 * u, 4 * u, 2.5 * v], 1)
    wall_y = np.stack([3 * u, 0 * u, 2.5 * v], 1)
    wall_far = np.stack([3 * u, 4 + 0 * u, 2.5 * v], 1)
    box = np.stack([1 + 0.5 * u, 1 + 0.5 * v, 0.6 + 0 * u], 1)  # a table top
    return np.concatenate([floor, wall_x, wall_y, wall_far, box]).astype(np.float32)


def test_normals_of_a_plane_are_its_axis():
    pts = room()[:900].astype(np.float64)  # the floor only
    from scipy.spatial import cKDTree

    normals = target_normals(cKDTree(pts), pts)
    assert np.allclose(np.abs(normals[:, 2]), 1.0, atol=1e-6)


def test_icp_recovers_a_small_offset():
    tgt = room()
    gt = rigid(3.0, np.array([0.2, 0.3, 1.0]), np.array([0.05, -0.08, 0.03]))
    src = ((tgt.astype(np.float64) - gt[:3, 3]) @ gt[:3, :3]).astype(np.float32)  # gt maps src -> tgt
    fit = point_to_plane_icp(src, tgt, np.eye(4), max_distance=0.5, min_distance=0.05, iterations=20)
    assert fit.accepted and fit.fitness_after > fit.fitness_before
    assert np.allclose(fit.pose, gt, atol=1e-4)


def test_icp_keeps_the_initial_pose_when_it_cannot_improve():
    tgt = room()
    far = rigid(0.0, np.array([0, 0, 1.0]), np.array([50.0, 0, 0]))  # nothing within any gate
    fit = point_to_plane_icp(tgt, tgt, far, max_distance=0.5, min_distance=0.05)
    assert not fit.accepted and np.array_equal(fit.pose, far)
    assert fit.fitness_before == 0.0


def test_icp_on_tiny_clouds_returns_init():
    pts = np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32)
    fit = point_to_plane_icp(pts, pts, np.eye(4), 1.0, 0.1)
    assert not fit.accepted and np.array_equal(fit.pose, np.eye(4))


def test_icp_rejects_bad_distances():
    with pytest.raises(ValueError):
        point_to_plane_icp(room(), room(), np.eye(4), 0.0, 0.1)


def test_inlier_fraction_counts_points_within_distance():
    pts = room().astype(np.float64)
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    assert inlier_fraction(tree, pts, np.eye(4), 1e-6) == 1.0
    assert inlier_fraction(tree, pts, rigid(0, np.array([0, 0, 1.0]), np.array([100.0, 0, 0])), 1.0) == 0.0


@pytest.fixture(scope="module")
def default_registrar() -> Registrar:
    return Registrar.default()


def test_bundled_model_refines_by_default_and_can_skip_it(default_registrar):
    assert default_registrar.refinement(None) is not None
    assert default_registrar.refinement(False) is None
    tgt = room(40)
    gt = rigid(4.0, np.array([0.0, 0.0, 1.0]), np.array([0.1, 0.05, 0.0]))
    src = ((tgt.astype(np.float64) - gt[:3, 3]) @ gt[:3, :3]).astype(np.float32)
    refined = default_registrar.register(src, tgt)
    coarse = default_registrar.register(src, tgt, refine=False)
    assert "refine" in refined.timings_ms and "refine" not in coarse.timings_ms
    assert np.array_equal(coarse.pose, coarse.coarse_pose) and not coarse.refined
    assert np.allclose(refined.coarse_pose, coarse.pose)
    if refined.refined:
        assert not np.array_equal(refined.pose, refined.coarse_pose)
    else:
        assert np.array_equal(refined.pose, refined.coarse_pose)


def test_official_presets_do_not_refine_unless_asked(conformance_weights):
    reg = Registrar.from_checkpoint(conformance_weights("modelnet", 1234), config="modelnet")
    assert reg.refinement(None) is None
    settings = reg.refinement(True)
    dl = reg.config.first_subsampling_dl
    assert settings == {"max_distance": 8 * dl, "min_distance": 1.5 * dl, "iterations": 15}
