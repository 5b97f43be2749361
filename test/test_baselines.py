"""Baseline methods (regtr_core.evaluation.baselines) on small real inputs: the ModelNet demo cloud and a synthetic room."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from regtr_core.evaluation import metrics as m
from regtr_core.evaluation.baselines import (PairwiseOdometry, UnknownMethodError, make_odometry_method,
                                  make_pair_method)
from regtr_core.evaluation.baselines.base import auto_voxel_size
from regtr_core.inference.feature_ransac import INDOOR_VOXEL_M, OUTDOOR_VOXEL_M
from regtr_core.errors import RegistrationInputError


def make_pose(euler_deg, trans) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = Rotation.from_euler("xyz", euler_deg, degrees=True).as_matrix()
    out[:3, 3] = trans
    return out


def room(seed: int = 0, n: int = 6000) -> np.ndarray:
    """Points on the walls, floor and ceiling of a 20 x 10 x 4 m room plus two pillars (world frame)."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(size=(n, 3)) * [20, 10, 4] - [10, 5, 0]
    face = rng.integers(0, 6, size=n)
    u[face == 0, 0], u[face == 1, 0] = -10, 10
    u[face == 2, 1], u[face == 3, 1] = -5, 5
    u[face == 4, 2], u[face == 5, 2] = 0, 4
    ang = rng.uniform(0, 2 * np.pi, size=800)
    pillars = np.column_stack([np.cos(ang) * 0.5 + np.where(np.arange(800) % 2, 3, -4),
                               np.sin(ang) * 0.5 + np.where(np.arange(800) % 2, 2, -1.5),
                               rng.uniform(0, 4, size=800)])
    return np.vstack([u, pillars])


def test_auto_voxel_size_scales(modelnet_cloud):
    v = auto_voxel_size(modelnet_cloud)
    assert 0.03 < v < 0.2
    assert auto_voxel_size(modelnet_cloud * 10) == pytest.approx(10 * v, rel=0.05)


@pytest.mark.parametrize("name, euler, max_rre", [("fpfh_ransac", (40, 20, 10), 3.0),
                                                   ("fpfh_ransac_fast", (40, 20, 10), 3.0),
                                                   ("icp", (6, 3, 2), 2.0), ("gicp", (6, 3, 2), 2.0)])
def test_pair_methods_recover_known_pose(modelnet_cloud, name, euler, max_rre):
    gt = make_pose(euler, (0.05, -0.03, 0.02))
    src = m.transform_points(m.invert_poses(gt), modelnet_cloud)
    pose, ms = make_pair_method(name).register(src, modelnet_cloud)
    assert pose.shape == (4, 4) and ms > 0
    assert m.relative_rotation_error(gt, pose) < max_rre
    assert m.relative_translation_error(gt, pose) < 0.05


def test_fpfh_ransac_defaults_are_the_literatures_settings(modelnet_cloud):
    method = make_pair_method("fpfh_ransac")
    assert (method.max_iteration, method.confidence, method.mutual_filter, method.icp) == (4_000_000, 0.999, False,
                                                                                             True)
    assert method.voxel(modelnet_cloud) == INDOOR_VOXEL_M == 0.05  # objects and rooms: 3DMatch's 5 cm
    assert method.voxel(room() * 10) == OUTDOOR_VOXEL_M == 0.3  # a 200 m scene: KITTI's 0.3 m
    assert make_pair_method("fpfh_ransac", voxel_size=0.02).voxel(modelnet_cloud) == 0.02  # other units: every
    fast = make_pair_method("fpfh_ransac_fast")  # radius is a multiple of the voxel (docs/BASELINES.md)
    assert (fast.max_iteration, fast.mutual_filter, fast.icp, fast.name) == (100_000, True, False, "fpfh_ransac_fast")
    assert fast.voxel(modelnet_cloud) == pytest.approx(auto_voxel_size(modelnet_cloud))
    with pytest.raises(ValueError, match="voxel_rule"):
        make_pair_method("fpfh_ransac", voxel_rule="guess")
    for bad in (0.0, -0.05, float("nan")):
        with pytest.raises(ValueError, match="voxel_size"):
            make_pair_method("fpfh_ransac", voxel_size=bad)


def test_fpfh_ransac_registers_a_real_3dmatch_pair(shared_dir):
    from regtr_core.training.datasets.scene_fragments import SceneFragments

    root = shared_dir / "data" / "3dmatch_real"
    scene = SceneFragments.load(root, "sun3d-mit_lab_hj-lab_hj_tea_nov_2_2012_scan1_erika")
    gt = scene.relative_pose(33, 37)
    pose, ms = make_pair_method("fpfh_ransac").register(scene.fragment(37), scene.fragment(33))
    assert m.relative_rotation_error(gt, pose) < 5.0 and m.relative_translation_error(gt, pose) < 0.1 and ms > 0


def test_pair_method_rejects_bad_input(modelnet_cloud):
    icp = make_pair_method("icp")
    with pytest.raises(RegistrationInputError):
        icp.register(np.zeros((3, 3)), modelnet_cloud)
    with pytest.raises(RegistrationInputError):
        icp.register(modelnet_cloud[:, :2], modelnet_cloud)


def test_registry_errors():
    with pytest.raises(UnknownMethodError, match="available"):
        make_pair_method("nope")
    with pytest.raises(UnknownMethodError, match="odometry only"):
        make_pair_method("kiss_icp")
    assert isinstance(make_odometry_method("icp"), PairwiseOdometry)


@pytest.mark.parametrize("name", ["kiss_icp", "gicp"])
def test_odometry_methods_follow_a_straight_path(name):
    world = room()
    poses = [make_pose((0, 0, 2 * k), (0.3 * k, 0.05 * k, 0)) for k in range(8)]
    method = make_odometry_method(name, voxel_size=0.3)
    method.reset()
    est = []
    for k, p in enumerate(poses):
        scan = m.transform_points(m.invert_poses(p), world)
        pose, ms = method.step(scan, 0.1 * k)
        est.append(pose)
    est = np.stack(est)
    np.testing.assert_allclose(est[0], np.eye(4), atol=1e-9)
    assert m.relative_translation_error(poses[-1], est[-1]) < 0.1
    assert m.relative_rotation_error(poses[-1], est[-1]) < 1.0


def test_regtr_method_plumbing(conformance_weights, modelnet_cloud):
    pytest.importorskip("regtr_core.inference.registrar")
    method = make_pair_method("regtr", checkpoint=str(conformance_weights("modelnet")), config="modelnet")
    pose, ms = method.register(modelnet_cloud, modelnet_cloud)
    assert pose.shape == (4, 4) and np.isfinite(pose).all() and ms > 0
    assert method.last_result is not None
