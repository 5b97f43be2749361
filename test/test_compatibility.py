"""The second-order spatial compatibility estimator (regtr_core.inference.compatibility) and the FPFH matches it gets
(regtr_core.inference.feature_ransac.feature_matches): a few right correspondences among many wrong ones give the
right pose."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from regtr_core.inference.compatibility import compatibility, compatibility_pose, leading_eigenvector


def correspondences(count: int, right: int, seed: int = 0, noise: float = 0.01):
    """``count`` correspondences in a 4 m cube, the first ``right`` of them under a known pose (4, 4) with noise of
    ``noise`` m, the rest random target points."""
    rng = np.random.default_rng(seed)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("zyx", [70, -20, 10], degrees=True).as_matrix()
    pose[:3, 3] = [0.5, -1.2, 0.3]
    a = rng.uniform(-2, 2, (count, 3))
    b = rng.uniform(-2, 2, (count, 3))
    b[:right] = a[:right] @ pose[:3, :3].T + pose[:3, 3] + rng.normal(0, noise, (right, 3))
    return a, b, pose


@pytest.mark.parametrize("right", [40, 200])
def test_a_few_percent_of_right_correspondences_give_the_pose(right):
    a, b, pose = correspondences(2000, right)
    found, explained = compatibility_pose(a, b, 0.1)
    assert np.degrees(np.arccos(np.clip((np.trace(found[:3, :3].T @ pose[:3, :3]) - 1) / 2, -1, 1))) < 1.0
    assert np.linalg.norm(found[:3, 3] - pose[:3, 3]) < 0.02
    assert right <= explained <= right + 20  # the right ones, and few wrong ones that happen to fit


def test_the_estimator_is_deterministic_and_refuses_too_few_correspondences():
    a, b, _ = correspondences(500, 50, seed=3)
    np.testing.assert_allclose(compatibility_pose(a, b, 0.1)[0], compatibility_pose(a, b, 0.1)[0], atol=1e-6)
    pose, explained = compatibility_pose(a[:2], b[:2], 0.1)
    assert explained == 0 and np.array_equal(pose, np.eye(4))


def test_pooled_draws_find_the_pose_among_more_matches_than_one_draw_holds():
    a, b, pose = correspondences(2400, 30, seed=2)  # 3-8 right correspondences in each draw of 400
    _, one_draw = compatibility_pose(a, b, 0.1, max_matches=400, draws=1)
    found, explained = compatibility_pose(a, b, 0.1, max_matches=400, draws=4)
    assert np.abs(found - pose).max() < 0.02 and 30 <= explained <= 40
    assert explained >= one_draw  # the pooled fits include the first draw's, all scored on every correspondence


def test_draws_change_nothing_when_every_correspondence_fits_in_one():
    a, b, _ = correspondences(500, 50, seed=3)
    np.testing.assert_allclose(compatibility_pose(a, b, 0.1, max_matches=500, draws=4)[0],
                               compatibility_pose(a, b, 0.1)[0], atol=1e-6)


def test_compatibility_is_symmetric_with_an_empty_diagonal():
    a, b, _ = correspondences(50, 10, seed=1)
    c, da = compatibility(torch.as_tensor(a, dtype=torch.float32), torch.as_tensor(b, dtype=torch.float32), 0.1)
    assert torch.equal(c, c.T) and float(c.diagonal().abs().sum()) == 0.0
    assert bool(c[:10, :10].sum() == 10 * 9)  # the right correspondences are all mutually compatible
    assert torch.allclose(da, da.T)


def test_leading_eigenvector_of_a_block_matrix_marks_the_block():
    m = torch.zeros(6, 6)
    m[:4, :4] = 1.0
    m[4:, 4:] = 0.5
    v = leading_eigenvector(m)
    assert float(v[:4].min()) == pytest.approx(1.0) and float(v[4:].max()) < 1e-3


def test_feature_matches_of_a_cloud_with_itself_are_right():
    from regtr_core.inference.feature_ransac import compatibility_feature_pose, feature_matches, fpfh_features

    rng = np.random.default_rng(0)
    xy = rng.uniform(-1, 1, (6000, 2))
    surface = np.c_[xy, 0.2 * np.sin(3 * xy[:, 0]) * np.cos(2 * xy[:, 1])]  # a smooth, non-repeating surface
    walls = np.c_[rng.uniform(-1, 1, 1500), np.full(1500, 1.0), rng.uniform(0, 1, 1500)]
    cloud = np.concatenate([surface, walls])
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    pose[:3, 3] = [0.3, 0.1, 0.0]
    src, tgt = fpfh_features(cloud, 0.05), fpfh_features(cloud @ pose[:3, :3].T + pose[:3, 3], 0.05)
    a, b = feature_matches(src, tgt)
    assert len(a) == len(b) > 300
    assert len(np.unique(np.c_[a, b], axis=0)) == len(a)  # every match once
    right = np.linalg.norm(a @ pose[:3, :3].T + pose[:3, 3] - b, axis=1) < 0.1
    assert right.mean() > 0.1
    found = compatibility_feature_pose(src, tgt)
    assert np.linalg.norm(found[:3, 3] - pose[:3, 3]) < 0.05 and np.allclose(found[:3, :3], pose[:3, :3], atol=0.02)
