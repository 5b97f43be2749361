"""Sensor-shift augmentation (regtr_core.training.datasets.sensor_shift) on a real 3DMatch fragment pair."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from regtr_core.training.datasets import build_dataset
from regtr_core.training.datasets.cache import build_cache
from regtr_core.training.datasets.sensor_shift import SensorShift, sensor_shift
from regtr_core.training.datasets.transforms import apply_pose, overlap_masks, with_overlap

SCENE, SOURCE, TARGET = "sun3d-hotel_umd-maryland_hotel1", 31, 19
RADIUS = 0.0375  # metres, the benchmark's overlap radius


@pytest.fixture(scope="module")
def pair(real_scene):
    """A real hotel1 pair in metres, each fragment in its camera frame, with its GT overlap."""
    scene = real_scene(SCENE)
    sample = {"src_xyz": scene.fragment(SOURCE).copy(), "tgt_xyz": scene.fragment(TARGET).copy(),
              "pose": scene.relative_pose(TARGET, SOURCE), "name": "hotel1"}
    return with_overlap(sample, RADIUS)


def _shifted(pair, seed: int = 0, **strengths):
    return sensor_shift(pair, np.random.default_rng(seed), SensorShift(overlap_radius=RADIUS, **strengths))


def _rays(xyz: np.ndarray) -> np.ndarray:
    return xyz / np.linalg.norm(xyz, axis=1, keepdims=True)


def test_all_off_keeps_the_pair(pair):
    out = _shifted(pair)
    for key in ("src_xyz", "tgt_xyz", "src_overlap", "tgt_overlap"):
        np.testing.assert_allclose(out[key], pair[key], atol=1e-6)
    np.testing.assert_array_equal(out["pose"], pair["pose"])


def test_range_noise_moves_points_along_their_rays_and_grows_with_range(pair):
    src = pair["src_xyz"].astype(np.float64)
    out = _shifted(pair, range_noise=0.03)["src_xyz"].astype(np.float64)
    assert out.shape == src.shape
    np.testing.assert_allclose(_rays(out), _rays(src), atol=1e-5)  # along the ray: directions kept
    ranges = np.linalg.norm(src, axis=1)
    moved = np.abs(np.linalg.norm(out, axis=1) - ranges)
    near, far = ranges < np.quantile(ranges, 0.25), ranges > np.quantile(ranges, 0.75)
    assert 0 < np.median(moved[near]) < np.median(moved[far])
    assert np.median(moved) < 0.1  # metres: at most 3 % of the median range, one sigma


def test_disparity_quantisation_puts_inverse_ranges_on_few_levels(pair):
    src = pair["src_xyz"].astype(np.float64)
    out = _shifted(pair, seed=5, disparity_step=0.05)["src_xyz"].astype(np.float64)  # draws a step of 0.034
    np.testing.assert_allclose(_rays(out), _rays(src), atol=1e-5)
    levels = np.unique(np.round(1.0 / np.linalg.norm(out, axis=1), 5))
    assert 1 < len(levels) < 200 < len(src)
    steps = np.diff(levels)
    np.testing.assert_allclose(steps / steps.min(), np.round(steps / steps.min()), atol=1e-2)


def test_density_holes_and_crop_remove_points_and_relabel_overlap(pair):
    n_src = len(pair["src_xyz"])
    thinned = _shifted(pair, keep_min=0.5)
    assert 0.45 * n_src < len(thinned["src_xyz"]) <= n_src
    holed = _shifted(pair, seed=2, holes=4, hole_radius=0.3)
    assert len(holed["src_xyz"]) + len(holed["tgt_xyz"]) < n_src + len(pair["tgt_xyz"])
    cropped = [_shifted(pair, seed=s, crop_prob=1.0, crop_keep=0.5) for s in range(6)]
    assert all(0.45 * n_src < len(c["src_xyz"]) < n_src for c in cropped)
    for out in (thinned, holed, *cropped):
        src_o, tgt_o = overlap_masks(out["src_xyz"], out["tgt_xyz"], out["pose"], RADIUS)
        np.testing.assert_array_equal(out["src_overlap"], src_o)
        np.testing.assert_array_equal(out["tgt_overlap"], tgt_o)
        kept = cKDTree(pair["src_xyz"]).query(out["src_xyz"])[0]
        assert kept.max() < 1e-6  # removal only: every point is a stored one


def test_a_pair_left_without_overlap_is_returned_unchanged(pair):
    empty = {**pair, "src_xyz": np.zeros((0, 3), np.float32), "src_overlap": np.zeros(0, bool)}
    assert _shifted(empty, holes=3, hole_radius=0.3, crop_prob=1.0) is empty
    out = sensor_shift(pair, np.random.default_rng(0),
                       SensorShift(overlap_radius=RADIUS, crop_prob=1.0, crop_keep=0.01, keep_min=0.01,
                                   min_overlap_points=10**6))
    assert out is pair


@pytest.mark.parametrize("options, match", [
    ({"range_noise": 0.01}, "overlap_radius"),
    ({"overlap_radius": 0.1, "holes_count": 2}, "unknown keys"),
    ({"overlap_radius": 0.1, "keep_min": 0.0}, "keep_min"),
    ({"overlap_radius": 0.1, "crop_prob": 1.5}, "crop_prob"),
    ({"overlap_radius": float("nan")}, "overlap_radius"),
    ({"overlap_radius": 0.1, "range_noise": "0.01"}, "range_noise"),
])
def test_bad_strengths_raise(options, match):
    with pytest.raises(ValueError, match=match):
        SensorShift.from_mapping(options)


def test_cached_pairs_apply_it_reproducibly(shared_dir, tmp_path):
    """Through the training dataset: per (seed, epoch, index), GT still aligns the relabelled overlap."""
    source = {"name": "3dmatch_real", "root": str(shared_dir / "data" / "3dmatch_real"), "split": "val",
              "max_fragments": 8}
    path = build_cache(source, tmp_path / "c.npz", 3, voxel=0.05, overlap_radius=0.1, progress=False)
    augment = {"noise": 0.0, "sensor": {"overlap_radius": 0.1, "range_noise": 0.01, "disparity_step": 0.01,
                                        "keep_min": 0.7, "holes": 3, "hole_radius": 0.25, "crop_prob": 0.5,
                                        "crop_keep": 0.6}}
    first, again = (build_dataset("cached_pairs", path=path, augment=augment, seed=4) for _ in range(2))
    plain = build_dataset("cached_pairs", path=path)
    for i in range(len(plain)):
        a, b = first[i], again[i]
        np.testing.assert_allclose(a["src_xyz"], b["src_xyz"])
        assert len(a["src_xyz"]) + len(a["tgt_xyz"]) < len(plain[i]["src_xyz"]) + len(plain[i]["tgt_xyz"])
        d, _ = cKDTree(a["tgt_xyz"]).query(apply_pose(a["pose"], a["src_xyz"].astype(np.float64))[a["src_overlap"]])
        assert np.median(d) < 0.1
    first.set_epoch(1)
    assert not np.array_equal(first[0]["src_xyz"], again[0]["src_xyz"])
    with pytest.raises(ValueError, match="overlap_radius"):
        build_dataset("cached_pairs", path=path, augment={"sensor": {"holes": 2}})
