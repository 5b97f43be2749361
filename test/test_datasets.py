"""Dataset registry and formats: ModelNet crop chain, 3DMatch demo fragments, bags, caches, collate."""
import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from regtr_core.inference.config import RegTRConfig
from regtr_core.training.datasets import DATASETS, available_datasets, build_dataset, register_dataset
from regtr_core.training.datasets.collate import PairBatch, PairCollate
from regtr_core.training.datasets.transforms import apply_pose, invert_pose, overlap_masks, paper_augment
from regtr_core.evaluation.metrics import rotation_angle_deg

SMALL = RegTRConfig.from_dict(dict(first_subsampling_dl=0.06, conv_radius=2.75, num_layers=2,
                                   neighborhood_limits=[20, 20], first_feats_dim=16, d_embed=12, nhead=2,
                                   d_feedforward=16, num_encoder_layers=1))


def _shapes(n: int, points: int = 2048, seed: int = 0) -> np.ndarray:
    """(n, points, 3) random closed surfaces (ellipsoids), roughly unit size."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, points, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return (u * rng.uniform(0.4, 1.0, size=(n, 1, 3))).astype(np.float32)


@pytest.fixture(scope="module")
def modelnet_npz(tmp_path_factory):
    path = tmp_path_factory.mktemp("mn") / "shapes.npz"
    clouds = _shapes(6)
    np.savez(path, points=clouds, names=np.array([f"airplane_{i:04d}" for i in range(6)]),
             split=np.array(["train"] * 4 + ["test"] * 2))
    return path


# ------------------------------------------------------------------ registry
def test_registry_builds_registered_and_lists_names():
    @register_dataset("_test_constant")
    class Constant(torch.utils.data.Dataset):
        def __init__(self, n):
            self.n = n

        def __len__(self):
            return self.n

    assert len(build_dataset("_test_constant", n=3)) == 3
    assert "_test_constant" in available_datasets()
    for name in ("modelnet", "3dmatch", "cached_pairs"):
        assert name in available_datasets()
    import regtr_ros.bag_dataset  # noqa: F401  registers the rosbag format

    assert "bag" in available_datasets()
    with pytest.raises(ValueError, match="already registered"):
        register_dataset("_test_constant")(lambda: None)
    DATASETS.pop("_test_constant")


def test_unknown_dataset_is_a_value_error():
    with pytest.raises(ValueError, match="unknown dataset 'nope'.*modelnet"):
        build_dataset("nope")


# ------------------------------------------------------------------ ModelNet
def test_modelnet_pairs_follow_the_crop_chain(modelnet_npz):
    ds = build_dataset("modelnet", root=modelnet_npz, split="test", p_keep=0.7)
    assert len(ds) == 2 and ds.deterministic
    a, b = ds[1], ds[1]
    for key in ("src_xyz", "tgt_xyz", "pose", "src_overlap"):
        np.testing.assert_array_equal(a[key], b[key])
    assert a["src_xyz"].shape == (717, 3) and a["tgt_xyz"].shape == (717, 3)
    assert a["src_xyz"].dtype == np.float32
    perturb = invert_pose(a["pose"])  # the random transform applied to the source
    angles = Rotation.from_matrix(perturb[:3, :3]).as_euler("XYZ", degrees=True)  # R = Rx Ry Rz
    assert np.all(angles >= -1e-6) and np.all(angles <= 45.0 + 1e-6)
    assert np.all(np.abs(perturb[:3, 3]) <= 0.5)
    # GT pose brings the source back onto the clean shape (jitter is clipped at 0.05 per axis)
    raw = a["raw"]
    d, _ = cKDTree(raw).query(apply_pose(a["pose"], a["src_xyz"].astype(np.float64)))
    assert d.max() < 0.05 * np.sqrt(3) + 1e-6
    assert 0.2 < a["src_overlap"].mean() < 1.0


def test_modelnet_deterministic_mode_reseeds_per_index(modelnet_npz):
    ds = build_dataset("modelnet", root=modelnet_npz, split="test")
    train = build_dataset("modelnet", root=modelnet_npz, split="train")
    assert not np.array_equal(ds[0]["pose"], ds[1]["pose"])
    first = train[0]["pose"]
    np.testing.assert_array_equal(first, train[0]["pose"])  # same epoch -> same sample
    train.set_epoch(1)
    assert not np.array_equal(first, train[0]["pose"])


def test_modelnet_p_half_crops_through_the_centroid(modelnet_npz):
    from regtr_core.training.datasets.modelnet import crop_half_space

    raw = _shapes(1)[0]
    keep = crop_half_space(raw, 0.5, np.random.RandomState(3))
    assert 0.3 < keep.mean() < 0.7
    keep = crop_half_space(raw, 0.7, np.random.RandomState(3))
    assert abs(keep.mean() - 0.7) < 0.01
    ds = build_dataset("modelnet", root=modelnet_npz, split="test", p_keep=0.5)
    assert ds[0]["src_xyz"].shape == (717, 3)


def test_modelnet_h5_and_txt_layouts(tmp_path):
    h5py = pytest.importorskip("h5py")
    clouds = _shapes(3, seed=1)
    root = tmp_path / "modelnet40_ply_hdf5_2048"
    root.mkdir()
    (root / "shape_names.txt").write_text("airplane\nbathtub\n")
    with h5py.File(root / "ply_data_test0.h5", "w") as f:
        f["data"] = clouds
        f["label"] = np.array([[0], [1], [0]], dtype=np.uint8)
    ds = build_dataset("modelnet", root=root, split="test", categories=["airplane"])
    assert len(ds) == 2 and ds[0]["src_xyz"].shape == (717, 3)

    txt = tmp_path / "modelnet40_normal_resampled"
    (txt / "airplane").mkdir(parents=True)
    (txt / "modelnet40_test.txt").write_text("airplane_0001\n")
    data = np.concatenate([clouds[0], np.zeros_like(clouds[0])], axis=1)
    np.savetxt(txt / "airplane" / "airplane_0001.txt", data, delimiter=",", fmt="%.6f")
    ds = build_dataset("modelnet", root=txt, split="test")
    np.testing.assert_allclose(ds.clouds[0], clouds[0], atol=1e-6)


def test_modelnet_bad_inputs(tmp_path, modelnet_npz):
    with pytest.raises(ValueError, match="neither"):
        build_dataset("modelnet", root=tmp_path)
    with pytest.raises(ValueError, match="split"):
        build_dataset("modelnet", root=modelnet_npz, split="bogus")
    with pytest.raises(ValueError, match="p_keep"):
        build_dataset("modelnet", root=modelnet_npz, p_keep=0.0)


def test_shared_airplane_npz(shared_dir):
    path = shared_dir / "data" / "modelnet_airplane_2048.npz"
    if not path.is_file():
        pytest.skip("modelnet_airplane_2048.npz absent")
    ds = build_dataset("modelnet", root=path, split="test")
    assert len(ds) == 100 and ds[0]["src_xyz"].shape == (717, 3)


# ------------------------------------------------------------------ 3DMatch
def test_3dmatch_demo_fragments(shared_dir):
    data = shared_dir / "conformance" / "data"
    info = data / "3dmatch_info" / "test_3DMatch_info.pkl"
    with pytest.raises(ValueError, match="missing"):
        build_dataset("3dmatch", root=data / "indoor", info=info)
    ds = build_dataset("3dmatch", root=data / "indoor", info=info, skip_missing=True)
    assert len(ds) >= 1
    s = ds[0]
    warped = apply_pose(s["pose"], s["src_xyz"].astype(np.float64))
    d, _ = cKDTree(s["tgt_xyz"]).query(warped[s["src_overlap"]])
    assert s["src_overlap"].mean() > 0.2 and np.all(d < 0.0375)
    aug = build_dataset("3dmatch", root=data / "indoor", info=info, skip_missing=True, augment=True, max_points=5000)
    a = aug[0]
    assert a["src_xyz"].shape[0] <= 5000
    warped = apply_pose(a["pose"], a["src_xyz"].astype(np.float64))
    d, _ = cKDTree(a["tgt_xyz"]).query(warped[a["src_overlap"]])
    assert np.median(d) < 0.0375  # pose stays consistent through perturb / jitter / swap


def test_3dmatch_info_unpickler_refuses_code(tmp_path):
    import pickle

    bad = tmp_path / "bad_info.pkl"
    bad.write_bytes(pickle.dumps({"src": [print]}))
    with pytest.raises(ValueError, match="not allowed|readable"):
        build_dataset("3dmatch", root=tmp_path, info=bad)


# ------------------------------------------------------------------ augmentation / collate / cache
def test_paper_augment_keeps_gt_consistent():
    rng = np.random.default_rng(0)
    src = rng.uniform(-1, 1, (500, 3)).astype(np.float32)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    pose[:3, 3] = [0.5, 0.0, 0.2]
    tgt = apply_pose(pose, src.astype(np.float64)).astype(np.float32)
    so, to = overlap_masks(src, tgt, pose, 0.01)
    sample = {"src_xyz": src, "tgt_xyz": tgt, "pose": pose, "src_overlap": so, "tgt_overlap": to, "name": "x"}
    for seed in range(4):
        out = paper_augment(sample, np.random.default_rng(seed), noise=0.0, max_points=300)
        assert out["src_xyz"].shape == (300, 3)
        d, _ = cKDTree(out["tgt_xyz"]).query(apply_pose(out["pose"], out["src_xyz"].astype(np.float64)))
        assert np.median(d) < 0.1


def test_collate_builds_pyramid_and_overlap_in_workers(modelnet_npz):
    ds = build_dataset("modelnet", root=modelnet_npz, split="train", num_points=256)
    loader = torch.utils.data.DataLoader(ds, batch_size=2, collate_fn=PairCollate(SMALL.pyramid_kwargs()),
                                         num_workers=1)
    batch = next(iter(loader))
    assert isinstance(batch, PairBatch) and batch.batch_size == 2
    assert len(batch.pyramid.points) == 2 and [int(n) for n in batch.pyramid.lengths[0]] == [256] * 4
    assert len(batch.overlap) == 2 and batch.overlap[1].shape[0] == batch.pyramid.points[1].shape[0]
    assert batch.poses.shape == (2, 4, 4) and len(batch.extras["raw"]) == 2


@pytest.fixture
def modelnet_cache(modelnet_npz, tmp_path):
    """A two-pair ``cached_pairs`` file of the ModelNet fixture at an automatic scale (64 coarse points)."""
    from regtr_core.training.datasets.cache import build_cache

    return build_cache({"name": "modelnet", "root": str(modelnet_npz), "split": "test"}, tmp_path / "c.npz", 2,
                       scaling={"coarse_voxel": 0.2, "target_coarse_points": 64}, voxel=0.05,
                       overlap_radius=0.08, progress=False)


def test_cached_pairs_roundtrip_with_scaling(modelnet_cache, tmp_path):
    path = modelnet_cache
    plain = build_dataset("cached_pairs", path=path)
    aug = build_dataset("cached_pairs", path=path, augment={"noise": 0.0, "yaw_range_deg": 90.0})
    assert len(plain) == 2
    for s in (plain[0], aug[0], aug[1]):
        d, _ = cKDTree(s["tgt_xyz"]).query(apply_pose(s["pose"], s["src_xyz"].astype(np.float64))[s["src_overlap"]])
        assert np.median(d) < 0.08
    with pytest.raises(ValueError, match="does not exist"):
        build_dataset("cached_pairs", path=tmp_path / "missing.npz")


def _spread(sample: dict) -> float:
    """Sum over both clouds of the RMS distance to the centroid (invariant to the rigid augmentation)."""
    return sum(float(np.sqrt(((x - x.mean(0)) ** 2).sum(1).mean())) for x in (sample["src_xyz"], sample["tgt_xyz"]))


def test_cached_pairs_scale_range_rescales_both_clouds_and_pose(modelnet_cache):
    plain = build_dataset("cached_pairs", path=modelnet_cache)
    scaled = build_dataset("cached_pairs", path=modelnet_cache, augment={"noise": 0.0, "scale_range": 1.5})
    factors = []
    for epoch in range(4):
        scaled.set_epoch(epoch)
        for i in range(len(plain)):
            s = scaled[i]
            factor = _spread(s) / _spread(plain[i])
            assert 1 / 1.5 - 1e-4 <= factor <= 1.5 + 1e-4
            d, _ = cKDTree(s["tgt_xyz"]).query(apply_pose(s["pose"], s["src_xyz"].astype(np.float64))[s["src_overlap"]])
            assert np.median(d) < 0.08 * factor
            factors.append(factor)
    assert np.ptp(factors) > 0.05
    for bad in (0.5, -2.0, float("nan"), "1.2"):
        with pytest.raises(ValueError, match="scale_range"):
            build_dataset("cached_pairs", path=modelnet_cache, augment={"scale_range": bad})


# ------------------------------------------------------------------ bags
def _world_and_poses(n: int = 4):
    rng = np.random.default_rng(0)
    world = rng.uniform(-5, 5, (2000, 3)).astype(np.float32)
    poses = []
    for k in range(n):
        p = np.eye(4)
        p[:3, :3] = Rotation.from_euler("z", 6 * k, degrees=True).as_matrix()
        p[:3, 3] = [0.4 * k, 0.1 * k, 0.0]
        poses.append(p)
    scans = [apply_pose(invert_pose(p), world.astype(np.float64)).astype(np.float32) for p in poses]
    return scans, poses


def test_bag_sequence_pairs_from_tf(tmp_path):
    import regtr_ros.bag_dataset  # noqa: F401  registers "bag"
    from msg_tools.record import write_sequence_bag

    scans, poses = _world_and_poses()
    write_sequence_bag(tmp_path / "seq", scans, poses)
    ds = build_dataset("bag", path=tmp_path / "seq", cloud_topic="/points", gt={"tf": "world"}, offsets=[1, 2])
    assert len(ds) == 3 + 2
    for s in (ds[0], ds[4]):
        np.testing.assert_allclose(apply_pose(s["pose"], s["src_xyz"].astype(np.float64)), s["tgt_xyz"], atol=1e-4)
        assert s["src_overlap"].all()
    far = build_dataset("bag", path=tmp_path / "seq", cloud_topic="/points", gt={"tf": "world"}, offsets=[1, 2],
                        min_distance=0.6)
    assert len(far) == 2
    with pytest.raises(ValueError):
        build_dataset("bag", path=tmp_path / "seq", cloud_topic="/points")
    with pytest.raises(ValueError):
        build_dataset("bag", path=tmp_path / "seq", cloud_topic="/nope", gt={"tf": "world"})


def test_bag_pair_layout(tmp_path):
    import regtr_ros.bag_dataset  # noqa: F401  registers "bag"
    from msg_tools.record import write_pair_bag

    scans, poses = _world_and_poses(2)
    t_src_tgt = invert_pose(poses[1]) @ poses[0]
    write_pair_bag(tmp_path / "pairs", [(scans[0], scans[1], t_src_tgt)])
    ds = build_dataset("bag", path=tmp_path / "pairs", src_topic="/source/points", tgt_topic="/target/points",
                       gt_topic="/ground_truth", augment=True)
    s = ds[0]
    d, _ = cKDTree(s["tgt_xyz"]).query(apply_pose(s["pose"], s["src_xyz"].astype(np.float64)))
    assert np.median(d) < 0.05
    assert rotation_angle_deg(s["pose"][:3, :3]) < 30
