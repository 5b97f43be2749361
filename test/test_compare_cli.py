"""regtr-compare: baselines side by side on small real bags written here and on the shared 3DMatch demo data."""
import json
from pathlib import Path

import numpy as np
import pytest

from msg_tools.record import write_pair_bag, write_sequence_bag
from regtr_core.evaluation import metrics as m
from regtr_ros.cli import compare

from test_baselines import make_pose, room  # shared pose helper and synthetic room (same test folder)


def run(argv) -> int:
    return compare.main([str(a) for a in argv] + ["--no-progress"])


@pytest.fixture(scope="module")
def pair_bag(tmp_path_factory, shared_dir: Path) -> Path:
    from regtr_core.pointcloud_io import load_points

    cloud = load_points(shared_dir / "conformance/data/modelnet_demo_data/modelnet_test_2_1.ply")
    out = tmp_path_factory.mktemp("bags") / "pairs"
    gts = [make_pose((4, 2, 1), (0.03, 0, 0)), make_pose((0, 3, 5), (0, 0.02, 0.01))]
    write_pair_bag(out, [(m.transform_points(m.invert_poses(g), cloud).astype(np.float32), cloud, g) for g in gts])
    return out


def test_pair_bag_table_and_plots(pair_bag, conformance_weights, tmp_path):
    pytest.importorskip("regtr_core.inference.registrar")
    out = tmp_path / "cmp"
    rc = run([pair_bag, "--gt-topic", "/ground_truth", "--methods", "regtr,icp,gicp,kiss_icp", "-p", "input.max_points=400",
              "--checkpoint", conformance_weights("modelnet"), "--config", "modelnet", "--device", "cpu",
              "--out", out])
    assert rc == 0
    table = json.loads((out / "comparison.json").read_text())["methods"]
    by_name = {r["method"]: r for r in table}
    assert set(by_name) == {"regtr", "icp", "gicp", "kiss_icp"}
    assert "skipped" in by_name["kiss_icp"]["note"]
    assert by_name["icp"]["success_rate"] == 1.0  # small known motion: local methods converge
    for name in ("regtr", "icp", "gicp"):
        assert by_name[name]["pairs"] == 2 and by_name[name]["time_ms_median"] > 0
        assert (out / name / "pairs.csv").is_file()
    assert (out / "regtr" / "correspondence_errors.png").is_file()
    assert not (out / "icp" / "correspondence_errors.png").exists()
    text = (out / "comparison.md").read_text()
    assert "| icp |" in text and "kiss_icp" in text
    assert (out / "comparison_bars.png").is_file() and (out / "comparison_cdf.png").is_file()


def test_odometry_bag_with_kiss_icp(tmp_path):
    world = room()
    poses = [make_pose((0, 0, 2 * k), (0.3 * k, 0.05 * k, 0)) for k in range(6)]
    bag = tmp_path / "seq"
    write_sequence_bag(bag, [m.transform_points(m.invert_poses(p), world).astype(np.float32) for p in poses], poses)
    out = tmp_path / "cmp"
    assert run([bag, "--mode", "odometry", "--gt-tf", "--methods", "kiss_icp,gicp", "-p", "input.voxel_size=0.3",
                "--out", out]) == 0
    table = {r["method"]: r for r in json.loads((out / "comparison.json").read_text())["methods"]}
    assert table["kiss_icp"]["ate_m"] < 0.2 and table["gicp"]["scans"] == 6
    assert (out / "comparison_trajectory.png").is_file()
    assert (out / "kiss_icp" / "estimate_tum.txt").is_file()


def test_benchmark_dataset_input(shared_dir: Path, tmp_path):
    out = tmp_path / "cmp"
    assert run([shared_dir / "conformance/data", "--benchmark", "3DMatch", "--skip-missing", "--methods", "icp",
                "--out", out]) == 0
    rows = json.loads((out / "comparison.json").read_text())["methods"]
    assert rows[0]["method"] == "icp" and rows[0]["pairs"] == 2
    assert (out / "icp" / "7-scenes-redkitchen" / "est.log").is_file()


def test_bad_method_and_input(pair_bag, tmp_path, capsys):
    assert run([pair_bag, "--methods", "icp,bogus", "--out", tmp_path]) == 2
    assert "bogus" in capsys.readouterr().err
    assert run([tmp_path / "nothing_here", "--methods", "icp", "--out", tmp_path]) == 2
