"""Metric code against hand-computed values (regtr_core.evaluation.metrics)."""
import math
from pathlib import Path

import numpy as np
import pytest

from regtr_core.evaluation import metrics as m


def rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def pose(rot: np.ndarray = np.eye(3), trans=(0, 0, 0)) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = trans
    return out


def test_rre_rte_hand_values():
    gt = pose(rot_z(10), (1, 2, 3))
    est = pose(rot_z(40), (1, 2, 7))
    assert m.relative_rotation_error(gt, est) == pytest.approx(30.0)
    assert m.relative_translation_error(gt, est) == pytest.approx(4.0)
    batch = np.stack([gt, est])
    np.testing.assert_allclose(m.relative_rotation_error(batch, batch[::-1]), [30, 30])


def test_rotation_angle_clipped_and_180():
    assert m.rotation_angle_deg(np.diag([-1.0, -1.0, 1.0])) == pytest.approx(180.0)
    assert m.rotation_angle_deg(np.eye(3) * (1 + 1e-12)) == 0.0


def test_isotropic_errors_use_gt_inverse_first():
    # gt = rotation 90 deg about z, est adds 1 m along world x: t_delta = R_gt^T (1, 0, 0) -> norm 1
    gt = pose(rot_z(90), (0, 0, 0))
    est = pose(rot_z(90) @ rot_z(5), (1, 0, 0))
    err_r, err_t = m.isotropic_errors(gt, est)
    assert err_r == pytest.approx(5.0)
    assert err_t == pytest.approx(1.0)


def test_dcp_errors_euler_xyz():
    gt = pose(rot_z(30), (0, 0, 0))
    est = pose(rot_z(20), (0.3, 0, 0))
    e = m.dcp_errors(gt, est)
    # only the z Euler angle differs, by 10 deg: mse = 100/3, mae = 10/3
    assert e["r_mse"][0] == pytest.approx(100 / 3)
    assert e["r_mae"][0] == pytest.approx(10 / 3)
    assert e["t_mse"][0] == pytest.approx(0.09 / 3)
    assert e["t_mae"][0] == pytest.approx(0.1)


def test_modified_chamfer_hand_value():
    raw = np.array([[0.0, 0, 0], [1, 0, 0]])
    ident = np.eye(4)
    # src points 0.1 off the raw cloud; ref points exactly on it; perfect estimate
    src = np.array([[0.1, 0, 0]])
    ref = np.array([[1.0, 0, 0]])
    assert m.modified_chamfer(src, ref, raw, ident, ident) == pytest.approx(0.01)
    # estimate shifted by 0.5 in y: first term 0.1^2 + 0.5^2, second term 0.5^2
    est = pose(trans=(0, 0.5, 0))
    assert m.modified_chamfer(src, ref, raw, ident, est) == pytest.approx(0.26 + 0.25)


def test_registration_recall_and_errors():
    assert m.registration_recall([1, 20, 3], [0.1, 0.1, 0.5], 15, 0.3) == pytest.approx(1 / 3)
    assert m.registration_recall([], [], 15, 0.3) == 0.0
    with pytest.raises(m.MetricInputError):
        m.registration_recall([1, 2], [1], 15, 0.3)
    with pytest.raises(m.MetricInputError):
        m.relative_rotation_error(np.eye(3), np.eye(4))
    with pytest.raises(m.MetricInputError):
        m.relative_rotation_error(np.full((4, 4), np.nan), np.eye(4))


def test_correspondence_errors_and_overlap():
    kp = np.array([[0.0, 0, 0], [1, 0, 0]])
    gt = pose(trans=(0, 0, 1))
    pred = np.array([[0.0, 0, 1], [1, 0.3, 1]])
    np.testing.assert_allclose(m.correspondence_errors(kp, pred, gt), [0, 0.3])
    other = np.array([[0.0, 0, 1.01]])
    np.testing.assert_array_equal(m.overlap_mask(kp, other, gt, 0.0375), [True, False])


def test_quaternion_and_3dmatch_error():
    # 180 deg about x: quaternion (0, 1, 0, 0); with Ω = I: e = t^2 + qx^2 = 0.04 + 1
    delta = pose(np.diag([1.0, -1, -1]), (0.2, 0, 0))
    assert m.transformation_error_3dmatch(delta, np.eye(6)) == pytest.approx(1.04)
    # rotation of 2*theta about z: q = (cos θ, 0, 0, sin θ); Ω_00 = 2 divides
    q = m.rotation_to_quaternion_wxyz(rot_z(60))
    np.testing.assert_allclose(q, [math.cos(math.radians(30)), 0, 0, math.sin(math.radians(30))], atol=1e-12)
    info = np.eye(6) * 2
    assert m.transformation_error_3dmatch(pose(rot_z(60), (0, 0.1, 0)), info) == pytest.approx(0.01 + 0.25)
    # w is kept non-negative whatever the input
    assert m.rotation_to_quaternion_wxyz(rot_z(350))[0] > 0


def _write_log(path: Path, pairs, mats, n: int) -> None:
    m.write_est_log(path, np.array(pairs), np.array(mats), n)


def test_gt_log_roundtrip_and_scene_quirk(tmp_path):
    pairs = [(0, 2), (0, 1), (0, 3), (1, 4)]
    gts = [pose(rot_z(5 * k), (k, 0, 0)) for k in range(4)]
    _write_log(tmp_path / "gt.log", pairs, gts, 5)
    info_lines = "".join(f"{i}\t{j}\t5\n" + "\n".join(" ".join("1" if r == c else "0" for c in range(6))
                                                     for r in range(6)) + "\n" for i, j in pairs)
    (tmp_path / "gt.info").write_text(info_lines)
    gt, info = m.read_gt_log(tmp_path / "gt.log"), m.read_gt_info(tmp_path / "gt.info")
    assert gt.num_fragments == 5
    np.testing.assert_allclose(gt.matrices, gts, atol=1e-8)
    # estimates: pair (0,2) perfect but it is the first stored pair -> ignored; (0,1) consecutive -> ignored;
    # (0,3) perfect -> success; (1,4) 0.3 m off -> e = 0.09 > 0.04 -> failure
    est = [gts[0], gts[1], gts[2], gts[3] @ pose(trans=(0.3, 0, 0))]
    res = m.evaluate_3dmatch_scene(gt, info, np.array(pairs), np.array(est))
    np.testing.assert_array_equal(res.pairs, [[0, 3], [1, 4]])
    np.testing.assert_array_equal(res.success, [True, False])
    np.testing.assert_allclose(res.error, [0, 0.09], atol=1e-12)
    assert res.recall == 0.5 and res.precision == 0.5
    assert res.median_rte == pytest.approx(0.0, abs=1e-7)
    # a missing estimate counts as a failure
    res = m.evaluate_3dmatch_scene(gt, info, np.array([[0, 3]]), np.array([gts[2]]))
    np.testing.assert_array_equal(res.success, [True, False])
    assert res.precision == 1.0


def test_gt_log_malformed(tmp_path):
    (tmp_path / "bad.log").write_text("0 1 3\n1 0 0 0\n")
    with pytest.raises(m.MetricInputError):
        m.read_gt_log(tmp_path / "bad.log")
    with pytest.raises(m.MetricInputError):
        m.read_gt_log(tmp_path / "missing.log")


def test_umeyama_recovers_transform():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(20, 3))
    true = pose(rot_z(33), (1, -2, 0.5))
    dst = m.transform_points(true, src)
    est, scale = m.umeyama_alignment(src, dst)
    np.testing.assert_allclose(est, true, atol=1e-10)
    assert scale == 1.0
    _, scale = m.umeyama_alignment(src, 2 * dst, with_scale=True)
    assert scale == pytest.approx(2.0)


def straight_line(n: int, step: float) -> np.ndarray:
    return np.stack([pose(trans=(step * k, 0, 0)) for k in range(n)])


def test_ate_ignores_global_rigid_offset():
    gt = straight_line(5, 1.0)
    gt[:, 1, 3] = [0, 1, 0, 1, 0]
    est = np.stack([pose(rot_z(40), (3, 4, 5)) @ p for p in gt])
    rmse, err, _ = m.absolute_trajectory_error(gt, est)
    assert rmse == pytest.approx(0.0, abs=1e-9)
    # a single frame off by 1 m (before alignment) leaves a non-zero ATE
    est2 = gt.copy()
    est2[2, 2, 3] = 1.0
    rmse2, err2, _ = m.absolute_trajectory_error(gt, est2)
    assert rmse2 > 0.1 and err2.shape == (5,)


def test_rpe_hand_values():
    gt = straight_line(4, 1.0)
    est = straight_line(4, 1.1)
    t_err, r_err = m.relative_pose_error(gt, est)
    np.testing.assert_allclose(t_err, [0.1, 0.1, 0.1])
    np.testing.assert_allclose(r_err, [0, 0, 0])
    with pytest.raises(m.MetricInputError):
        m.relative_pose_error(gt, est, delta=4)


def test_kitti_drift_standard_and_short():
    gt = straight_line(401, 1.0)  # 400 m straight
    est = straight_line(401, 1.01)  # 1 % scale error
    res = m.kitti_drift(gt, est)
    assert res.standard
    # a segment of length L ends at the first frame strictly beyond start + L, i.e. L + 1 frames later,
    # and the devkit divides by L: error = 0.01 (L + 1) / L. Starts every 10 frames: 30, 20, 10 segments.
    expected = (30 * 1.01 + 20 * 1.005 + 10 * 301 / 300) / 60
    assert sorted(res.per_length) == [100.0, 200.0, 300.0]
    assert res.per_length[100.0][2] == 30 and res.num_segments == 60
    assert res.translational_percent == pytest.approx(expected, rel=1e-9)
    assert res.rotational_deg_per_100m == pytest.approx(0.0, abs=1e-9)
    # 20 m sequence: lengths 2, 4, ..., 16 m; starts {0, 10} for L <= 8, {0} above
    short = m.kitti_drift(straight_line(21, 1.0), straight_line(21, 1.02))
    assert not short.standard
    assert short.segment_lengths_m == pytest.approx([2, 4, 6, 8, 10, 12, 14, 16])
    errs = [2 * (L + 1) / L for L in (2, 2, 4, 4, 6, 6, 8, 8, 10, 12, 14, 16)]
    assert short.translational_percent == pytest.approx(np.mean(errs), rel=1e-9)
    assert "not the KITTI standard" in short.label
    # heading drifts 0.1 deg per 10 m frame: an L = 100 m segment spans 11 frames -> 1.1 deg per 100 m
    est_rot = np.stack([pose(rot_z(0.1 * k), (10.0 * k, 0, 0)) for k in range(101)])
    res_rot = m.kitti_drift(straight_line(101, 10.0), est_rot, lengths=[100.0], step=1)
    assert res_rot.rotational_deg_per_100m == pytest.approx(1.1, rel=1e-9)


def test_kitti_drift_static_gt_rejected():
    with pytest.raises(m.MetricInputError):
        m.kitti_drift(np.tile(np.eye(4), (5, 1, 1)), np.tile(np.eye(4), (5, 1, 1)))
