"""``regtr-benchmark lidar``: the LiDAR pairs (distances, draw, yaw, labels) on a synthetic sequence whose answer is
known and on the real lidar_keyframes / kitti00_sample data, the ICP label check refusing a corrupted label, and
the command on small real slices."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from regtr_core.cli import benchmark as bench
from regtr_core.evaluation import metrics
from regtr_core.evaluation.lidar_pairs import (LabelCheck, build_pairs, candidate_pairs, check_label, draw_pairs,
                                               yaw_pose, yawed_label)
from regtr_core.evaluation.lidar_sequences import LidarDataError, LidarSequence, load_lidar_sequence

RIVERSIDE = "new_Riverside02_bag_281"


@pytest.fixture(scope="module")
def keyframes_dir(shared_dir: Path) -> Path:
    """``../shared/data/lidar_keyframes`` (skips when absent)."""
    folder = shared_dir / "data" / "lidar_keyframes"
    if not (folder / f"{RIVERSIDE}.npz").is_file():
        pytest.skip(f"{folder} lacks {RIVERSIDE}.npz")
    return folder


@pytest.fixture(scope="module")
def riverside(keyframes_dir: Path) -> LidarSequence:
    return load_lidar_sequence(keyframes_dir, RIVERSIDE)


def sensor_pose(x: float, y: float, yaw_deg: float) -> np.ndarray:
    """(4, 4) sensor -> world: at (x, y, 1.8 m), heading ``yaw_deg``."""
    pose = yaw_pose(yaw_deg)
    pose[:3, 3] = [x, y, 1.8]
    return pose


def synthetic_world(seed: int = 0) -> np.ndarray:
    """(P, 3) float64 world points: a 70 x 70 m ground grid (0.5 m) and 60 boxes (0.25 m surface samples) of
    1-3 m at random places, so that ICP is constrained in every direction."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(-35, 35, 0.5), np.arange(-35, 35, 0.5))
    parts = [np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)]
    for _ in range(60):
        centre, size = rng.uniform([-30, -30], [30, 30]), rng.uniform(1.0, 3.0, size=3)
        u, v = np.meshgrid(np.arange(0, 1, 0.25 / size.max()), np.arange(0, 1, 0.25 / size.max()))
        u, v = u.ravel(), v.ravel()
        lo = np.array([centre[0] - size[0] / 2, centre[1] - size[1] / 2, 0.0])
        for axis in range(3):  # the two faces normal to each axis
            a, b = [k for k in range(3) if k != axis]
            for side in (0.0, 1.0):
                face = np.empty((u.size, 3))
                face[:, axis], face[:, a], face[:, b] = side, u, v
                parts.append(lo + face * size)
    return np.concatenate(parts)


def synthetic_sequence() -> tuple[LidarSequence, np.ndarray]:
    """Three scans of :func:`synthetic_world` (points within 35 m of each sensor, in its frame) from sensors at
    x = 0, 12, 40 m, and the world points."""
    world = synthetic_world()
    poses = np.stack([sensor_pose(0.0, 0.0, 0.0), sensor_pose(12.0, 1.0, 8.0), sensor_pose(40.0, -2.0, -5.0)])
    scans = []
    for pose in poses:
        near = world[np.linalg.norm(world[:, :2] - pose[:2, 3], axis=1) < 35.0]
        scans.append(metrics.transform_points(metrics.invert_poses(pose), near).astype(np.float32))
    return LidarSequence("synthetic", scans, poses, np.arange(3)), world


# ------------------------------------------------------------------------------------------ pairs
def test_candidates_are_the_pairs_in_the_distance_range():
    positions = np.array([[0.0, 0, 0], [5, 0, 0], [12, 0, 0], [40, 0, 0]])
    # pair distances: 0-2 12 m, 0-3 40 m, 1-2 7 m, 1-3 35 m, 2-3 28 m
    np.testing.assert_array_equal(candidate_pairs(positions, 10.0), [[0, 2], [0, 3], [1, 3], [2, 3]])
    np.testing.assert_array_equal(candidate_pairs(positions, 10.0, 30.0), [[0, 2], [2, 3]])
    np.testing.assert_array_equal(candidate_pairs(positions, 7.0, 7.0), [[1, 2]])  # both bounds included


def test_the_draw_is_seeded_sorted_and_nested(riverside: LidarSequence):
    candidates = candidate_pairs(riverside.positions(), 10.0, 30.0)
    distances = np.linalg.norm(riverside.positions()[candidates[:, 1]] - riverside.positions()[candidates[:, 0]],
                               axis=1)
    assert len(candidates) > 100 and distances.min() >= 10.0 and distances.max() <= 30.0
    small, large = draw_pairs(candidates, 10, seed=3), draw_pairs(candidates, 50, seed=3)
    assert len(small) == 10 and len(large) == 50
    assert {tuple(p) for p in small} <= {tuple(p) for p in large}  # a smaller limit draws a subset
    np.testing.assert_array_equal(small, draw_pairs(candidates, 10, seed=3))
    assert not np.array_equal(small, draw_pairs(candidates, 10, seed=4))
    assert np.all(np.diff(small[:, 0] * len(riverside.scans) + small[:, 1]) > 0)  # sorted by (tgt, src)


def test_yawed_label_maps_the_rotated_source_back():
    label = sensor_pose(3.0, -1.0, 20.0)
    points = np.random.default_rng(0).normal(size=(50, 3)) * 10
    rotated = metrics.transform_points(yaw_pose(90.0), points)
    np.testing.assert_allclose(rotated[:, :2], np.stack([-points[:, 1], points[:, 0]], axis=1), atol=1e-9)
    np.testing.assert_allclose(metrics.transform_points(yawed_label(label, 90.0), rotated),
                               metrics.transform_points(label, points), atol=1e-9)


@pytest.mark.parametrize("random_yaw", [False, True])
def test_synthetic_pairs_have_the_known_labels(random_yaw: bool):
    sequence, _ = synthetic_sequence()
    pair_set = build_pairs(sequence, 10.0, 30.0, random_yaw=random_yaw, seed=1, show_progress=False)
    assert pair_set.candidates == 2 and [(p.tgt, p.src) for p in pair_set.pairs] == [(0, 1), (1, 2)]
    for pair in pair_set.pairs:
        assert 10.0 <= pair.distance_m <= 30.0
        assert pair.verdict.verified and pair.verdict.correction_m < 0.01 and pair.verdict.fitness > 0.5
        assert (pair.yaw_deg != 0.0) == random_yaw and -180.0 <= pair.yaw_deg < 180.0
        truth = metrics.invert_poses(sequence.poses[pair.tgt]) @ sequence.poses[pair.src]
        src, tgt = pair.clouds(sequence)
        np.testing.assert_allclose(tgt, sequence.scans[pair.tgt])
        # the label takes the (rotated) source points onto the same world points seen from the target
        np.testing.assert_allclose(metrics.transform_points(pair.pose_gt, src),
                                   metrics.transform_points(truth, sequence.scans[pair.src]), atol=0.01)


def test_real_pairs_are_in_range_and_their_labels_composed(riverside: LidarSequence):
    pair_set = build_pairs(riverside, 10.0, 30.0, limit=3, random_yaw=True, seed=0, show_progress=False)
    assert len(pair_set.pairs) == 3 and pair_set.verified
    check = pair_set.check
    for pair in pair_set.pairs:
        assert 10.0 <= pair.distance_m <= 30.0 and pair.yaw_deg != 0.0
        stated = metrics.invert_poses(riverside.poses[pair.tgt]) @ riverside.poses[pair.src]
        moved = (metrics.relative_translation_error(stated, pair.verdict.pose),
                 metrics.relative_rotation_error(stated, pair.verdict.pose))
        np.testing.assert_allclose(moved, (pair.verdict.correction_m, pair.verdict.correction_deg), atol=1e-9)
        assert pair.verdict.verified == (moved[0] < check.max_correction_m and moved[1] < check.max_correction_deg
                                         and pair.verdict.fitness >= check.min_fitness)
        src, _ = pair.clouds(riverside)
        np.testing.assert_allclose(metrics.transform_points(pair.pose_gt, src),
                                   metrics.transform_points(pair.verdict.pose, riverside.scans[pair.src]), atol=1e-3)


# ------------------------------------------------------------------------------------- label check
@pytest.mark.parametrize("offset", [(3.0, 0.0, 0.0), (0.0, 3.0, 0.0)])
def test_the_label_check_refuses_a_label_3_m_off(riverside: LidarSequence, offset):
    tgt, src = 80, 85  # 18 m apart, consecutive steps verified in the data
    stated = metrics.invert_poses(riverside.poses[tgt]) @ riverside.poses[src]
    assert check_label(riverside.scans[src], riverside.scans[tgt], stated).verified
    corrupted = stated.copy()
    corrupted[:3, 3] += offset
    verdict = check_label(riverside.scans[src], riverside.scans[tgt], corrupted)
    assert not verdict.verified and verdict.correction_m >= LabelCheck().max_correction_m


def test_the_label_check_refuses_pairs_without_overlap():
    sequence, _ = synthetic_sequence()
    far = sensor_pose(200.0, 0.0, 0.0)  # the label puts the source 200 m away: nothing to check it against
    verdict = check_label(sequence.scans[1], sequence.scans[0], far)
    assert not verdict.verified and verdict.fitness < LabelCheck().min_fitness


# ---------------------------------------------------------------------------------------- command
def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_cli_on_the_kitti_pairs_both_methods(shared_dir: Path, tmp_path: Path):
    data = shared_dir / "data" / "kitti00_sample"
    if not data.is_dir():
        pytest.skip(f"{data} not found")
    out = tmp_path / "out"
    # the sample's consecutive pairs (0.5 m apart; its other pairs are 58 m apart), source under a random yaw
    rc = bench.main(["lidar", "--data", str(data), "--min-distance", "0.3", "--max-distance", "1", "--random-yaw",
                     "--method", "fpfh_ransac,regtr", "--out", str(out), "--no-progress"])
    assert rc == 0
    labels = _rows(out / "labels.csv")
    assert [(r["tgt"], r["src"], r["verified"]) for r in labels] == [("0", "1", "True"), ("2", "3", "True")]
    for name in ("fpfh_ransac", "regtr"):
        summary = json.loads((out / name / "summary.json").read_text())
        assert summary["method"] == name and summary["sequence"] == "kitti00_sample"
        assert summary["pairs_in_range"] == summary["pairs_drawn"] == summary["pairs_evaluated"] == 2
        assert summary["recall"] == 1.0 and summary["rte_m_median"] < 0.3 and summary["time_ms_median"] > 0
        rows = _rows(out / name / "pairs.csv")
        assert len(rows) == 2 and all(r["success"] == "True" and float(r["yaw_deg"]) != 0 for r in rows)
        assert "| 2 | 2 | 100.000 |" in (out / name / "summary.md").read_text()


def test_cli_on_riverside_counts_the_refused_pairs(keyframes_dir: Path, tmp_path: Path):
    rc = bench.main(["lidar", "--data", str(keyframes_dir), "--sequence", RIVERSIDE, "--max-distance", "30",
                     "--random-yaw", "--limit", "3", "--method", "regtr", "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    labels = _rows(tmp_path / "labels.csv")
    assert summary["pairs_drawn"] == len(labels) == 3 and summary["random_yaw"] and summary["max_distance_m"] == 30
    assert summary["pairs_refused"] == sum(r["verified"] == "False" for r in labels)
    assert summary["pairs_evaluated"] == len(_rows(tmp_path / "pairs.csv")) == 3 - summary["pairs_refused"]
    assert all(10.0 <= float(r["distance_m"]) <= 30.0 for r in labels)
    assert f"{summary['pairs_refused']} refused by the label check" in (tmp_path / "summary.md").read_text()


@pytest.mark.parametrize("args,needle", [
    (["--data", "{tmp}/nope.npz"], "neither an npz file nor a folder"),
    (["--data", "{kf}"], "name one with --sequence"),
    (["--data", "{kf}", "--sequence", "nope"], "no sequence nope"),
    (["--data", "{kf}", "--sequence", "2020-09-16-quick-shack_bag"], "apart"),  # moves less than 10 m
    (["--data", "{kf}", "--sequence", RIVERSIDE, "--min-distance", "20", "--max-distance", "10"], "below"),
    (["--data", "{tmp}/bad.npz"], "not a readable npz"),
])
def test_cli_bad_data_is_a_one_line_error(keyframes_dir: Path, tmp_path: Path, capsys, args, needle):
    (tmp_path / "bad.npz").write_bytes(b"not an npz")
    argv = [a.format(tmp=tmp_path, kf=keyframes_dir) for a in args]
    rc = bench.main(["lidar", *argv, "--method", "fpfh_ransac", "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and needle in err and len(err.splitlines()) == 1


def test_loader_reads_both_layouts(keyframes_dir: Path, shared_dir: Path):
    keyframes = load_lidar_sequence(keyframes_dir / f"{RIVERSIDE}.npz")
    assert keyframes.name == RIVERSIDE and len(keyframes.scans) == keyframes.poses.shape[0] == 281
    assert keyframes.scans[0].dtype == np.float32 and keyframes.scans[0].shape[1] == 3
    kitti = load_lidar_sequence(shared_dir / "data" / "kitti00_sample")
    np.testing.assert_array_equal(kitti.frames, [94, 95, 198, 199])
    with pytest.raises(LidarDataError, match="does not name"):
        load_lidar_sequence(keyframes_dir / f"{RIVERSIDE}.npz", "other")
