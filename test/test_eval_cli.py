"""regtr-eval on small real rosbag2 files written here (msg_tools.record) and on the bundled fixture."""
import json
from pathlib import Path

import numpy as np
import pytest

from msg_tools.bags import BagWriter
from msg_tools.record import DEFAULT_START_NS, transform_stamped, write_pair_bag, write_sequence_bag
from regtr_core.evaluation import metrics as m
from regtr_ros.cli import evaluate

from test_baselines import make_pose  # shared pose helper (same test folder)

pytest.importorskip("regtr_core.inference.registrar")


@pytest.fixture(scope="module")
def pair_bag(tmp_path_factory, modelnet_cloud) -> tuple[Path, list[np.ndarray]]:
    """Two ModelNet-sized pairs with known source -> target poses on /source/points, /target/points."""
    out = tmp_path_factory.mktemp("bags") / "pairs"
    gts = [make_pose((20, 5, 0), (0.1, 0, 0)), make_pose((0, 0, 40), (0, 0.2, 0))]
    pairs = [(m.transform_points(m.invert_poses(g), modelnet_cloud).astype(np.float32), modelnet_cloud, g) for g in gts]
    write_pair_bag(out, pairs)
    return out, gts


@pytest.fixture(scope="module")
def weights(conformance_weights) -> list[str]:
    return ["--checkpoint", str(conformance_weights("modelnet")), "--config", "modelnet", "--device", "cpu"]


def run(argv) -> int:
    return evaluate.main([str(a) for a in argv] + ["--no-progress"])


def identity_info(path: Path, blocks: int) -> Path:
    eye = "\n".join(" ".join("1" if r == c else "0" for c in range(6)) for r in range(6))
    path.write_text("".join(f"0 1 2\n{eye}\n" for _ in range(blocks)))
    return path


def test_pair_mode_outputs(pair_bag, weights, tmp_path):
    bag, _ = pair_bag
    out = tmp_path / "ev"
    info = identity_info(tmp_path / "gt.info", 2)
    assert run([bag, "--gt-topic", "/ground_truth", "--gt-info", info, "--recall-thresholds", "15:0.3,5:0.1",
                "-p", "input.max_points=400", "--out", out, *weights]) == 0
    for name in ("pairs.csv", "summary.json", "summary.md", "error_cdf.png", "correspondence_errors.png",
                 "latency.png"):
        assert (out / name).is_file(), name
    header = (out / "pairs.csv").read_text().splitlines()[0].split(",")
    for col in ("source_stamp_ns", "target_stamp_ns", "rre_deg", "rte_m", "corr_rmse_m", "confidence", "accepted",
                "latency_ms", "rmse_3dmatch_m2"):
        assert col in header
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pairs"] == 2 and summary["has_ground_truth"]
    assert set(summary["recall"]) == {"recall_rre15_rte0.3", "recall_rre5_rte0.1"}
    assert 0.0 <= summary["recall_3dmatch"] <= 1.0
    assert summary["overlap_keypoints"] > 0  # same shape in both clouds: keypoints lie in the overlap


def test_gt_info_count_must_match(pair_bag, weights, tmp_path, capsys):
    bag, _ = pair_bag
    info = identity_info(tmp_path / "gt.info", 1)
    assert run([bag, "--gt-topic", "/ground_truth", "--gt-info", info, "--out", tmp_path, *weights]) == 2
    assert "1 information matrices for 2 pairs" in capsys.readouterr().err


def test_scores_recorded_results_by_hand(pair_bag, tmp_path):
    """--results: a node output bag whose first transform is exact and second 0.5 m off (no model run)."""
    bag, gts = pair_bag
    results = tmp_path / "outbag"
    with BagWriter(results) as w:
        for k, pose in enumerate([gts[0], gts[1] @ make_pose((0, 0, 0), (0.5, 0, 0))]):
            stamp = DEFAULT_START_NS + k * 1_000_000_000
            msg = transform_stamped("tgt_camera", "src_camera", stamp, pose)
            w.write("/registrar/transform", msg, stamp + 2_000_000)  # recorded 2 ms after the stamp
    out = tmp_path / "ev"
    assert run([bag, "--gt-topic", "/ground_truth", "--results", results, "--out", out]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["recall"]["recall_rre15_rte0.3"] == pytest.approx(0.5)
    assert summary["rte_m_mean"] == pytest.approx(0.25, abs=1e-5)
    assert summary["latency_ms_median"] == pytest.approx(2.0)


def test_clear_errors(pair_bag, weights, tmp_path, capsys):
    bag, _ = pair_bag
    assert run([bag, "--source-topic", "/nope", "--out", tmp_path, *weights]) == 2
    err = capsys.readouterr().err
    assert "/nope" in err and "/source/points" in err  # names the missing topic and those present
    assert run([bag, "--gt-topic", "/gt_missing", "--out", tmp_path, *weights]) == 2
    assert "/gt_missing" in capsys.readouterr().err
    assert run([bag, "--mode", "odometry", "--gt-tf", "--out", tmp_path, *weights]) == 2  # no /points
    assert run([tmp_path / "no_bag", "--out", tmp_path, *weights]) == 2


def test_odometry_mode_trajectories(tmp_path, weights, modelnet_cloud):
    poses = [make_pose((0, 0, 3 * k), (0.05 * k, 0, 0)) for k in range(3)]
    scans = [m.transform_points(m.invert_poses(p), modelnet_cloud).astype(np.float32) for p in poses]
    bag = tmp_path / "seq"
    write_sequence_bag(bag, scans, poses)
    out = tmp_path / "ev"
    assert run([bag, "--mode", "odometry", "--gt-tf", "-p", "acceptance.min_confidence=0.0", "-p", "acceptance.min_inlier_keypoints=0",
                "-p", "input.max_points=400", "--out", out, *weights]) == 0
    for name in ("estimate_tum.txt", "groundtruth_tum.txt", "estimate_kitti.txt", "groundtruth_kitti.txt",
                 "frames.csv", "trajectory.png", "error_cdf.png", "latency.png", "summary.md"):
        assert (out / name).is_file(), name
    gt_lines = [ln for ln in (out / "groundtruth_kitti.txt").read_text().splitlines() if ln.strip()]
    assert len(gt_lines) == 3
    gt = np.array([float(v) for v in gt_lines[-1].split()]).reshape(3, 4)
    np.testing.assert_allclose(gt[:, 3], poses[-1][:3, 3], atol=1e-6)  # relative to the first scan
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ate_rmse_m"] is not None
    assert "not the KITTI standard" in summary["drift"]["label"]
