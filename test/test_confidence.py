"""Confidence score and covariance (regtr_core.inference.confidence) on synthetic correspondences with known noise."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from regtr_core.inference.confidence import compute_confidence, keypoint_spacing, stack_correspondences
from regtr_core.errors import RegistrationInputError


def _pose(rng: np.random.Generator) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    pose[:3, 3] = rng.normal(size=3)
    return pose


def _corr(rng, pose, n=300, noise=0.0, overlap=1.0, outliers=0):
    src = rng.uniform(-1, 1, (n, 3))
    tgt = rng.uniform(-1, 1, (n, 3))
    rot, t = pose[:3, :3], pose[:3, 3]
    src_corr = src @ rot.T + t + rng.normal(0, noise, (n, 3))
    tgt_corr = (tgt - t) @ rot + rng.normal(0, noise, (n, 3))
    if outliers:
        src_corr[:outliers] += rng.uniform(2, 4, (outliers, 3))
    ov = np.full(n, overlap)
    return stack_correspondences(src, src_corr, ov, tgt, tgt_corr, ov[:, None])


def test_perfect_correspondences_full_confidence():
    rng = np.random.default_rng(0)
    pose = _pose(rng)
    c = compute_confidence(_corr(rng, pose), pose)
    assert c.score == pytest.approx(1.0)
    assert c.inlier_keypoints == 600
    assert np.all(np.abs(c.covariance) < 1e-20)


def test_covariance_matches_monte_carlo():
    """The predicted 6x6 covariance matches the spread of Kabsch fits over noise draws."""
    rng = np.random.default_rng(1)
    pose = _pose(rng)
    noise = 0.01
    base = _corr(rng, pose, noise=0.0)
    fits = []
    for _ in range(200):
        to = base.to_points + rng.normal(0, noise, base.to_points.shape)
        a, b = base.from_points, to
        ac, bc = a - a.mean(0), b - b.mean(0)
        u, _, vt = np.linalg.svd(ac.T @ bc)
        d = np.sign(np.linalg.det(vt.T @ u.T))
        rot = vt.T @ np.diag([1, 1, d]) @ u.T
        t = b.mean(0) - rot @ a.mean(0)
        dtheta = Rotation.from_matrix(rot @ pose[:3, :3].T).as_rotvec()
        fits.append(np.concatenate([t - pose[:3, 3], dtheta]))
        last = type(base)(a, to, base.weights, base.num_source), rot, t
    empirical = np.cov(np.array(fits).T)
    corr, rot, t = last
    fitted = np.eye(4)
    fitted[:3, :3], fitted[:3, 3] = rot, t
    predicted = compute_confidence(corr, fitted).covariance
    diag_ratio = np.diag(predicted) / np.diag(empirical)
    assert np.all((diag_ratio > 0.6) & (diag_ratio < 1.6)), diag_ratio
    assert compute_confidence(corr, fitted).sigma == pytest.approx(noise, rel=0.15)


def test_wrong_pose_and_low_overlap_lower_confidence():
    rng = np.random.default_rng(2)
    pose = _pose(rng)
    corr = _corr(rng, pose, noise=0.005)
    good = compute_confidence(corr, pose)
    wrong = pose.copy()
    wrong[:3, 3] += 0.5
    bad = compute_confidence(corr, wrong)
    assert bad.score < 0.1 < 0.8 < good.score
    assert bad.inlier_keypoints < 10
    unsure = compute_confidence(_corr(rng, pose, noise=0.005, overlap=0.3), pose)
    assert unsure.score < 0.35 and unsure.inlier_keypoints == 0


def test_outliers_reduce_agreement():
    rng = np.random.default_rng(3)
    pose = _pose(rng)
    c = compute_confidence(_corr(rng, pose, outliers=150), pose)
    assert c.agreement == pytest.approx(450 / 600, abs=0.01)
    assert c.inlier_keypoints == 450


def test_underdetermined_gives_infinite_covariance():
    rng = np.random.default_rng(4)
    pose = _pose(rng)
    c = compute_confidence(_corr(rng, pose, n=1), pose)
    assert np.all(np.isinf(np.diag(c.covariance)))


def test_bad_inputs_raise():
    with pytest.raises(RegistrationInputError):
        stack_correspondences(np.zeros((3, 2)), np.zeros((3, 3)), np.zeros(3),
                              np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(RegistrationInputError):
        stack_correspondences(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(2),
                              np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3))
    rng = np.random.default_rng(5)
    corr = _corr(rng, np.eye(4))
    with pytest.raises(RegistrationInputError):
        compute_confidence(corr, np.full((4, 4), np.nan))


def test_keypoint_spacing_grid():
    g = np.stack(np.meshgrid(*[np.arange(5) * 0.1] * 3), -1).reshape(-1, 3)
    assert keypoint_spacing(g) == pytest.approx(0.1)
    assert keypoint_spacing(g[:1]) == 0.0
