"""Weighted Kabsch (spec §9): exact recovery of known transforms, weighting, reflection fix."""
import math

import numpy as np
import torch

from regtr_core.inference.kabsch import pose_from_correspondences, weighted_kabsch


def _random_pose(rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return torch.tensor(r), torch.tensor(rng.uniform(-2, 2, size=3))


def test_recovers_known_transform_batched():
    rng = np.random.default_rng(0)
    poses = [_random_pose(rng) for _ in range(5)]
    a = torch.tensor(rng.normal(size=(5, 50, 3)))
    b = torch.stack([a[i] @ r.T + t for i, (r, t) in enumerate(poses)])
    est = weighted_kabsch(a, b)
    for i, (r, t) in enumerate(poses):
        assert torch.allclose(est[i, :, :3], r, atol=1e-10)
        assert torch.allclose(est[i, :, 3], t, atol=1e-10)


def test_weights_select_inliers():
    rng = np.random.default_rng(1)
    r, t = _random_pose(rng)
    a = torch.tensor(rng.normal(size=(40, 3)))
    b = a @ r.T + t
    b[:10] += torch.tensor(rng.normal(scale=5.0, size=(10, 3)))  # outliers
    w = torch.ones(40, dtype=torch.float64)
    w[:10] = 0.0
    est = weighted_kabsch(a, b, w)
    assert torch.allclose(est[:, :3], r, atol=1e-10) and torch.allclose(est[:, 3], t, atol=1e-10)
    assert not torch.allclose(weighted_kabsch(a, b)[:, :3], r, atol=1e-3)


def test_weights_scale_invariant_and_zero_sum_is_finite():
    rng = np.random.default_rng(2)
    a = torch.tensor(rng.normal(size=(30, 3)))
    b = torch.tensor(rng.normal(size=(30, 3)))
    w = torch.tensor(rng.uniform(size=30))
    assert torch.allclose(weighted_kabsch(a, b, w), weighted_kabsch(a, b, 0.5 * w), atol=1e-10)
    assert torch.isfinite(weighted_kabsch(a, b, torch.zeros(30, dtype=torch.float64))).all()


def test_reflection_is_fixed():
    rng = np.random.default_rng(3)
    a = torch.tensor(rng.normal(size=(20, 3)))
    b = a * torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64)  # mirror image: best fit is a reflection
    r = weighted_kabsch(a, b)[:, :3]
    assert math.isclose(float(torch.det(r)), 1.0, abs_tol=1e-10)
    assert torch.allclose(r @ r.T, torch.eye(3, dtype=torch.float64), atol=1e-10)


def test_both_directions_are_combined():
    rng = np.random.default_rng(4)
    r, t = _random_pose(rng)
    src = torch.tensor(rng.normal(size=(25, 3)))
    tgt = torch.tensor(rng.normal(size=(17, 3)))
    src_w = src @ r.T + t  # source points in the target frame
    tgt_w = (tgt - t) @ r  # target points in the source frame
    pose = pose_from_correspondences(src, src_w, torch.ones(25, dtype=torch.float64),
                                     tgt, tgt_w, torch.ones(17, dtype=torch.float64))
    assert torch.allclose(pose[:, :3], r, atol=1e-10) and torch.allclose(pose[:, 3], t, atol=1e-10)


def test_robust_kabsch_ignores_a_scattered_minority():
    """40 % of the correspondences point anywhere: the overlap-weighted fit is pulled off, the
    reweighted one recovers the inliers' transform (within the noise) and stays finite with no weight."""
    from scipy.spatial.transform import Rotation

    from regtr_core.inference.kabsch import robust_kabsch, weighted_kabsch

    rng = np.random.default_rng(5)
    a = torch.from_numpy(rng.uniform(-1, 1, (300, 3)))
    rot = torch.from_numpy(Rotation.from_rotvec([0.3, -0.5, 0.8]).as_matrix())
    t = torch.tensor([0.4, -0.2, 0.9], dtype=torch.float64)
    b = a @ rot.T + t + torch.from_numpy(rng.normal(0, 0.005, (300, 3)))
    b[:120] = torch.from_numpy(rng.uniform(-3, 3, (120, 3)))
    w = torch.ones(300, dtype=torch.float64)
    plain = weighted_kabsch(a, b, w)
    robust = robust_kabsch(a, b, w, np.geomspace(0.4, 0.07, 8).tolist())
    assert torch.linalg.norm(plain[:, 3] - t) > 0.1
    torch.testing.assert_close(robust[:, :3], rot, atol=0.01, rtol=0)
    torch.testing.assert_close(robust[:, 3], t, atol=0.01, rtol=0)
    zero = robust_kabsch(a, b, torch.zeros(300, dtype=torch.float64), [0.1])
    assert torch.isfinite(zero).all()


def test_robust_kabsch_solves_a_batch_like_each_fit_alone():
    """Two fits stacked on a leading dimension (one with all weights zero past its first pass) give the
    poses each gives alone."""
    from scipy.spatial.transform import Rotation

    from regtr_core.inference.kabsch import robust_kabsch

    rng = np.random.default_rng(6)
    a = torch.from_numpy(rng.uniform(-1, 1, (2, 200, 3)))
    rot = torch.from_numpy(Rotation.from_rotvec([[0.1, 0.2, -0.3], [-0.4, 0.0, 0.2]]).as_matrix())
    b = a @ rot.transpose(-1, -2) + torch.tensor([[[0.3, 0.0, -0.1]], [[0.0, 0.5, 0.2]]], dtype=torch.float64)
    b[1, :50] += 2.0
    w = torch.ones(2, 200, dtype=torch.float64)
    scales = np.geomspace(0.4, 0.07, 8).tolist()
    batched = robust_kabsch(a, b, w, scales)
    for k in range(2):
        torch.testing.assert_close(batched[k], robust_kabsch(a[k], b[k], w[k], scales), atol=1e-9, rtol=0)


def test_consensus_weights_follow_an_outnumbered_consistent_group():
    """Low overlap: 30 % of the correspondences agree on one transform, 70 % collapse onto one blob of the
    target (as a network's guesses outside the overlap do). The reweighted fit of all of them is pulled off;
    RANSAC keeps (only) the consistent group, whose fit is the transform. The same seed draws the same sets;
    fewer than 3 weighted correspondences give no weight."""
    from scipy.spatial.transform import Rotation

    from regtr_core.inference.kabsch import consensus_weights, robust_kabsch

    rng = np.random.default_rng(7)
    a = torch.from_numpy(rng.uniform(-1, 1, (400, 3)))
    rot = torch.from_numpy(Rotation.from_rotvec([-0.6, 0.2, 0.4]).as_matrix())
    t = torch.tensor([1.0, 0.3, -0.5], dtype=torch.float64)
    b = a @ rot.T + t + torch.from_numpy(rng.normal(0, 0.005, (400, 3)))
    b[120:] = torch.from_numpy(rng.uniform(-0.3, 0.3, (280, 3)) + [2.0, -1.0, 0.5])
    w = torch.from_numpy(rng.uniform(0.2, 1.0, 400))
    scales = np.geomspace(0.4, 0.07, 8).tolist()
    assert torch.linalg.norm(robust_kabsch(a, b, w, scales)[:, 3] - t) > 0.1
    kept = consensus_weights(a, b, w, threshold=0.05)
    assert (kept[:120] == w[:120]).float().mean() > 0.95 and (kept[120:] > 0).sum() < 5
    fit = robust_kabsch(a, b, kept, scales)
    torch.testing.assert_close(fit[:, :3], rot, atol=0.01, rtol=0)
    torch.testing.assert_close(fit[:, 3], t, atol=0.01, rtol=0)
    torch.testing.assert_close(consensus_weights(a, b, w, threshold=0.05), kept, atol=0, rtol=0)
    few = torch.zeros(400, dtype=torch.float64)
    few[:2] = 1.0
    assert (consensus_weights(a, b, few, threshold=0.05) == 0).all()


def test_squared_residuals_match_the_moved_points():
    from regtr_core.inference.kabsch import squared_residuals

    rng = np.random.default_rng(8)
    a = torch.from_numpy(rng.uniform(-2, 2, (50, 3)))
    b = torch.from_numpy(rng.uniform(-2, 2, (50, 3)))
    poses = weighted_kabsch(a[torch.from_numpy(rng.integers(0, 50, (20, 3)))],
                            b[torch.from_numpy(rng.integers(0, 50, (20, 3)))])
    direct = ((a @ poses[:, :, :3].transpose(-1, -2) + poses[:, None, :, 3] - b) ** 2).sum(-1)
    torch.testing.assert_close(squared_residuals(poses, a, b), direct, atol=1e-9, rtol=0)


def test_triangle_kabsch_is_the_kabsch_fit_of_three_correspondences():
    """Closed form of 3-point sets: the SVD solution up to rounding, for matching, mirrored and unrelated
    triangles alike; sets that repeat a corner or are collinear are flagged."""
    from regtr_core.inference.kabsch import triangle_kabsch

    rng = np.random.default_rng(9)
    a = torch.from_numpy(rng.uniform(-2, 2, (300, 3, 3)))
    rot = torch.from_numpy(np.linalg.qr(rng.normal(size=(3, 3)))[0])
    rot = rot * torch.sign(torch.det(rot))
    b = torch.cat([a[:100] @ rot.T + torch.from_numpy(rng.normal(0, 0.05, (100, 3, 3))),  # near-rigid copies
                   a[100:200] * torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64),  # mirror images
                   torch.from_numpy(rng.uniform(-2, 2, (100, 3, 3)))])  # unrelated triangles
    poses, spans = triangle_kabsch(a, b)
    assert spans.all()
    torch.testing.assert_close(poses, weighted_kabsch(a, b), atol=1e-9, rtol=0)
    degenerate = a[:3].clone()
    degenerate[0, 2] = degenerate[0, 0]  # a repeated corner
    degenerate[1, 2] = 0.5 * (degenerate[1, 0] + degenerate[1, 1])  # collinear corners
    assert triangle_kabsch(degenerate, b[:3])[1].tolist() == [False, False, True]
    assert triangle_kabsch(b[:3], degenerate)[1].tolist() == [False, False, True]
