"""Synthetic scenes, sensors, pairs, sequences, the SyntheticPairs dataset and the fixture bags."""
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from bag_compare import assert_bags_match  # decoded-content comparison (same test folder)
from regtr_core.training.datasets import build_dataset
from regtr_core.training.datasets.synthetic import FIXTURE_SEED_BASE, SEEDS_PER_SPLIT, SyntheticPairs
from regtr_core.training.datasets.transforms import apply_pose, invert_pose, overlap_masks
from regtr_core.training.synthetic.pairs import PairGenerator, SyntheticGenerationError, make_pair, make_sequence
from regtr_core.training.synthetic.scenes import make_indoor_scene, make_outdoor_scene, make_scene
from regtr_core.training.synthetic.sensors import DepthCamera, SpinningLidar
from regtr_core.training.synthetic.trajectories import StreetDrive, room_viewpoint

REPO = Path(__file__).resolve().parents[1]
# a light LiDAR keeps outdoor cases fast; geometry and code path are those of the default sensor
LIGHT = PairGenerator(lidar=SpinningLidar(beams=32, horizontal_resolution=1.0))
SEED = 4_242_000  # outside every documented split range


@pytest.fixture(scope="module")
def indoor_pair():
    return make_pair(SEED, "indoor", return_scene=True)


@pytest.fixture(scope="module")
def outdoor_pair():
    return make_pair(SEED, "outdoor", generator=LIGHT, return_scene=True)


def _surface_distance(scene, points_world: np.ndarray) -> np.ndarray:
    return scene.caster().compute_distance(o3d.core.Tensor(points_world.astype(np.float32))).numpy()


def _noise_sigma(kind: str, xyz: np.ndarray) -> np.ndarray:
    """Per-point range-noise sigma of the sensor of ``kind`` (indoor: depth model at range + 0.2 m,
    a bound for the depth in any frame of the fused fragment)."""
    if kind == "outdoor":
        return np.full(xyz.shape[0], LIGHT.lidar.noise)
    a, b = LIGHT.camera.noise
    return a + b * (np.linalg.norm(xyz, axis=1) + 0.2 - 0.4) ** 2


def test_scenes_are_deterministic_and_sized():
    for kind in ("indoor", "outdoor"):
        a, b = make_scene(kind, np.random.default_rng(3)), make_scene(kind, np.random.default_rng(3))
        np.testing.assert_array_equal(a.vertices, b.vertices)
        np.testing.assert_array_equal(a.triangles, b.triangles)
        assert a.vertices.dtype == np.float32 and a.triangles.dtype == np.uint32
        assert a.triangles.max() < a.vertices.shape[0]
        assert a.mesh().triangle.indices.shape[0] == a.triangles.shape[0]
    sizes = np.array([make_indoor_scene(np.random.default_rng(s)).meta["size"] for s in range(20)])
    assert sizes[:, :2].min() >= 3.0 and sizes[:, :2].max() <= 10.0
    street = make_outdoor_scene(np.random.default_rng(0)).meta
    assert 80.0 <= street["length"] <= 160.0
    with pytest.raises(ValueError):
        make_scene("forest", np.random.default_rng(0))


@pytest.mark.parametrize("kind", ["indoor", "outdoor"])
def test_pair_is_deterministic(kind):
    a = make_pair(SEED + 1, kind, generator=LIGHT)
    b = make_pair(SEED + 1, kind, generator=LIGHT)
    for key in ("src_xyz", "tgt_xyz", "pose", "src_overlap", "tgt_overlap"):
        np.testing.assert_array_equal(a[key], b[key])
    c = make_pair(SEED + 2, kind, generator=LIGHT)
    assert a["src_xyz"].shape != c["src_xyz"].shape or not np.array_equal(a["src_xyz"], c["src_xyz"])


@pytest.mark.parametrize("which", ["indoor_pair", "outdoor_pair"])
def test_pair_shapes_frames_and_gt(which, request):
    pair, scene = request.getfixturevalue(which)
    for key in ("src_xyz", "tgt_xyz"):
        assert pair[key].dtype == np.float32 and pair[key].ndim == 2 and pair[key].shape[1] == 3
    assert pair["src_overlap"].shape == (pair["src_xyz"].shape[0],) and pair["src_overlap"].dtype == bool
    assert pair["tgt_overlap"].shape == (pair["tgt_xyz"].shape[0],)
    pose = pair["pose"]
    assert pose.dtype == np.float64 and pose.shape == (4, 4)
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-9)
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(pose, invert_pose(pair["tgt_sensor_pose"]) @ pair["src_sensor_pose"], atol=1e-9)
    # GT src->tgt then target sensor -> world: the overlapping source points land on the surface
    # (within 2 sigma of the range noise), and so do the target points
    aligned_world = apply_pose(pair["tgt_sensor_pose"], apply_pose(pose, pair["src_xyz"].astype(np.float64)))
    ov = pair["src_overlap"]
    dist = _surface_distance(scene, aligned_world)
    assert np.mean(dist[ov] <= 2.0 * _noise_sigma(pair["kind"], pair["src_xyz"])[ov] + 1e-3) > 0.9
    tgt_world = apply_pose(pair["tgt_sensor_pose"], pair["tgt_xyz"].astype(np.float64))
    tgt_sigma = _noise_sigma(pair["kind"], pair["tgt_xyz"])
    assert np.mean(_surface_distance(scene, tgt_world) <= 2.0 * tgt_sigma + 1e-3) > 0.9


@pytest.mark.parametrize("which", ["indoor_pair", "outdoor_pair"])
def test_overlap_matches_definition(which, request):
    pair, _ = request.getfixturevalue(which)
    src_o, tgt_o = overlap_masks(pair["src_xyz"], pair["tgt_xyz"], pair["pose"], pair["overlap_radius"])
    np.testing.assert_array_equal(src_o, pair["src_overlap"])
    np.testing.assert_array_equal(tgt_o, pair["tgt_overlap"])
    assert pair["overlap"] == pytest.approx(src_o.mean())
    assert 0.3 <= pair["overlap"] <= 1.0


@pytest.mark.parametrize("kind", ["indoor", "outdoor"])
def test_low_overlap_request_is_met(kind):
    for seed in (SEED + 10, SEED + 11):
        pair = make_pair(seed, kind, overlap_range=(0.1, 0.3), generator=LIGHT)
        assert 0.1 <= pair["overlap"] <= 0.3


def test_consecutive_pairs_are_close():
    indoor = make_pair(SEED + 20, "indoor", consecutive=True)
    outdoor = make_pair(SEED + 20, "outdoor", consecutive=True, generator=LIGHT)
    assert np.linalg.norm(indoor["pose"][:3, 3]) < 0.3 and indoor["overlap"] > 0.7
    assert 0.4 < np.linalg.norm(outdoor["pose"][:3, 3]) < 1.7 and outdoor["overlap"] > 0.7


def test_bad_requests_raise_value_errors():
    with pytest.raises(ValueError):
        make_pair(0, "forest")
    with pytest.raises(SyntheticGenerationError):
        make_pair(0, "indoor", overlap_range=(0.5, 0.2))
    with pytest.raises(ValueError):
        SpinningLidar(beams=0)
    with pytest.raises(ValueError):
        DepthCamera(fov=0.0)
    with pytest.raises(ValueError):
        make_sequence(0, 0)


def test_lidar_ring_structure_and_range_limit():
    lidar = SpinningLidar(beams=16, vertical_fov=(-15.0, 15.0), horizontal_resolution=1.0, max_range=30.0,
                          noise=0.01)
    rng = np.random.default_rng(0)
    scene = make_outdoor_scene(rng)
    pose = StreetDrive.sample(scene.meta, rng).poses(np.array([0.0]))[0]
    pts, rings = lidar.scan_with_rings(scene, pose, rng)
    assert pts.dtype == np.float32 and rings.dtype == np.int16 and pts.shape[0] == rings.shape[0] > 1000
    assert set(np.unique(rings)) <= set(range(16)) and len(np.unique(rings)) >= 8
    assert np.bincount(rings).max() <= 360
    rng_m = np.linalg.norm(pts, axis=1)
    assert rng_m.max() <= 30.0 + 0.1 and rng_m.min() >= lidar.min_range - 0.1
    elevation = np.arcsin(pts[:, 2] / rng_m)  # range noise keeps the beam direction
    np.testing.assert_allclose(elevation, lidar.elevations[rings], atol=1e-4)
    # sensor frame: the ground (z ~ -height) is below, in all azimuths
    assert np.quantile(pts[:, 2], 0.05) < -1.0


def test_depth_camera_frame_and_range():
    cam = DepthCamera(width=40, height=30, fov=60.0, max_range=4.0)
    rng = np.random.default_rng(1)
    scene = make_indoor_scene(rng)
    pts = cam.scan(scene, room_viewpoint(scene.meta, rng), rng)
    assert pts.dtype == np.float32 and 0 < pts.shape[0] <= 40 * 30
    assert pts[:, 2].min() > 0.25 and pts[:, 2].max() <= 4.0 + 0.1  # optical frame: z forward
    assert np.abs(pts[:, 0] / pts[:, 2]).max() <= np.tan(np.radians(30.0)) + 1e-3


def test_sequence_is_a_smooth_drive():
    seq = make_sequence(SEED + 30, 5, generator=LIGHT)
    assert len(seq["scans"]) == 5 and seq["poses"].shape == (5, 4, 4)
    steps = np.linalg.norm(np.diff(seq["poses"][:, :3, 3], axis=0), axis=1)
    assert np.all((steps > 0.35) & (steps < 1.4))  # 4-12 m/s (+-10 %) at 10 Hz
    np.testing.assert_allclose(np.diff(seq["stamps"]), 0.1)
    for scan, rings in zip(seq["scans"], seq["rings"]):
        assert scan.dtype == np.float32 and scan.shape == (rings.shape[0], 3)
    again = make_sequence(SEED + 30, 5, generator=LIGHT)
    np.testing.assert_array_equal(again["scans"][3], seq["scans"][3])


def test_dataset_splits_keys_and_registry():
    train = SyntheticPairs("train", length=4, generator=LIGHT)
    val = SyntheticPairs("val", length=4, generator=LIGHT)
    test = SyntheticPairs("test", length=4, seed_offset=10, generator=LIGHT)
    assert [train.seed_of(i) for i in range(2)] == [0, 1]
    assert val.seed_of(0) == SEEDS_PER_SPLIT and test.seed_of(0) == 2 * SEEDS_PER_SPLIT + 10
    assert FIXTURE_SEED_BASE >= 3 * SEEDS_PER_SPLIT
    item = val[1]
    assert item["kind"] == "outdoor" and val[0]["kind"] == "indoor"
    assert item["name"] == f"synthetic/outdoor/{SEEDS_PER_SPLIT + 1}"
    assert item["src_xyz"].dtype == np.float32 and item["pose"].dtype == np.float64
    assert item["src_overlap"].shape == (item["src_xyz"].shape[0],)
    np.testing.assert_array_equal(val[1]["src_xyz"], item["src_xyz"])
    with pytest.raises(IndexError):
        val[4]
    ds = build_dataset("synthetic", split="val", length=2, kinds=["indoor"], overlap_radius={"indoor": 0.05})
    assert isinstance(ds, SyntheticPairs) and ds[0]["kind"] == "indoor"
    for bad in (dict(split="dev"), dict(length=SEEDS_PER_SPLIT + 1), dict(kinds=("space",)),
                dict(low_overlap_fraction=0.8, consecutive_fraction=0.5)):
        with pytest.raises(ValueError):
            SyntheticPairs(**bad)


def test_dataset_mixes_low_overlap_and_consecutive_pairs():
    ds = SyntheticPairs("val", length=12, kinds=("indoor",), low_overlap_fraction=0.5, consecutive_fraction=0.25)
    overlaps = np.array([ds[i]["overlap"] for i in range(len(ds))])
    assert np.any(overlaps <= 0.3) and np.any(overlaps > 0.3)


def test_fixture_bags_match_the_generator(tmp_path):
    """Regenerated fixture bags have the committed content: every message, stamp, frame and field layout
    exactly, the points and poses up to the CPU-dependent float rounding stated in bag_compare (the bytes
    differ between CPUs: ray casting and trigonometry run on SIMD kernels picked at run time)."""
    from msg_tools.bags import bag_info
    from regtr_ros.make_fixtures import PAIR_SPECS, SEQUENCE_SCANS, main as make_fixtures

    pairs_bag, seq_bag = REPO / "bags" / "synthetic_pairs", REPO / "bags" / "synthetic_sequence"
    if not (pairs_bag / "metadata.yaml").is_file() or not (seq_bag / "metadata.yaml").is_file():
        pytest.skip("synthetic fixture bags not generated")
    assert make_fixtures(["--out", str(tmp_path)]) == 0
    for bag in (pairs_bag, seq_bag):
        assert_bags_match(tmp_path / bag.name, bag)
        assert sum(f.stat().st_size for f in bag.iterdir()) <= 8 * 1024 * 1024
    pairs = bag_info(pairs_bag).topics
    assert [pairs[t].count for t in ("/source/points", "/target/points", "/ground_truth")] == [len(PAIR_SPECS)] * 3
    seq = bag_info(seq_bag).topics
    assert seq["/points"].count == seq["/tf"].count == SEQUENCE_SCANS
