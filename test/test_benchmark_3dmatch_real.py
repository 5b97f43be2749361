"""``regtr-benchmark 3dmatch`` on the ``3dmatch_real`` layout: a hand-made layout with an oracle method, and
a small slice of the real ../shared/data/3dmatch_real (skipped when absent)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from regtr_core.evaluation import metrics
from regtr_core.cli import benchmark as bench
from regtr_core.evaluation import protocols
from regtr_core.training.datasets.threedmatch_real import TEST_SCENES, TRAIN_SCENES
from threedmatch_real_layout import make_layout

TRAIN_A, TRAIN_B = TRAIN_SCENES[:2]
SCORED = [[1, 3], [2, 4]]          # the layout's gt.log pairs with j - i > 1 (the first pair is (0, 1))


class Oracle:
    """Returns the ground-truth pose of any fragment pair of the layout (fragments are looked up by their
    bytes), moved by 0.3 m for the source fragments in ``wrong``."""

    name = "oracle"

    def __init__(self, scenes: dict, wrong: tuple[int, ...] = ()) -> None:
        self.world = {}
        for scene in scenes.values():
            for k, pose in enumerate(scene["poses"]):
                a, b = scene["offsets"][k], scene["offsets"][k + 1]
                self.world[scene["points"][a:b].tobytes()] = (k, pose)
        self.wrong = wrong

    def register(self, src, tgt, init=None):
        k, src_pose = self.world[src.tobytes()]
        pose = metrics.invert_poses(self.world[tgt.tobytes()][1]) @ src_pose
        if k in self.wrong:
            pose[:3, 3] += [0.3, 0.0, 0.0]
        return pose, 2.0


@pytest.fixture()
def layout(tmp_path: Path) -> tuple[Path, dict]:
    scenes = make_layout(tmp_path / "layout")
    return tmp_path / "layout", scenes


def test_auto_detects_the_layout_and_scores_the_protocol_pairs(layout, tmp_path: Path):
    root, scenes = layout
    found = protocols.locate_3dmatch(root, "3DMatch")
    assert isinstance(found, protocols.RealLayout) and found.gt_dir == root / "benchmarks" / "3DMatch"
    summary = protocols.run_3dmatch(Oracle(scenes), found, tmp_path / "out", "3DMatch", show_progress=False)
    assert summary["layout"] == "3dmatch_real" and not summary["partial"]
    assert list(summary["per_scene"]) == sorted(TEST_SCENES)          # default: the reporting scenes
    for scene in TEST_SCENES:
        assert summary["per_scene"][scene]["pairs"] == summary["per_scene"][scene]["successes"] == 2
        est = metrics.read_gt_log(tmp_path / "out" / scene / "est.log")
        np.testing.assert_array_equal(est.pairs, SCORED)            # header: tgt_idx src_idx
    assert summary["registration_recall"] == pytest.approx(1.0)
    # gt.log stores 9 significant digits (translations ~5000 here)
    assert summary["rte_m"] == pytest.approx(0.0, abs=1e-3) and summary["rre_deg"] == pytest.approx(0.0, abs=1e-3)
    assert summary["all_pairs"]["pairs"] == 4 and summary["time_ms_median"] == pytest.approx(2.0)
    assert len((tmp_path / "out" / "pairs.csv").read_text().splitlines()) == 1 + 4


def test_failures_subsets_and_scene_sets(layout, tmp_path: Path):
    root, scenes = layout
    found = protocols.locate_3dmatch(root, "3DMatch", layout="3dmatch_real")
    s = protocols.run_3dmatch(Oracle(scenes, wrong=(4,)), found, tmp_path / "a", "3DMatch", scenes=["train"],
                          show_progress=False)
    assert list(s["per_scene"]) == [TRAIN_A, TRAIN_B]
    assert all(v["successes"] == 1 and v["recall"] == pytest.approx(0.5) for v in s["per_scene"].values())
    assert s["all_pairs"]["recall"] == pytest.approx(0.5) and s["all_pairs"]["successes"] == 2
    s = protocols.run_3dmatch(Oracle(scenes), found, tmp_path / "b", "3DMatch", scenes=[TRAIN_A, "test"],
                          pairs_per_scene=1, show_progress=False)
    assert s["partial"] and s["subset"] and s["pairs_evaluated"] == 3
    assert [v["pairs"] for v in s["per_scene"].values()] == [1, 1, 1] and s["registration_recall"] == 1.0
    s = protocols.run_3dmatch(Oracle(scenes), found, tmp_path / "c", "3DMatch", scenes=["all"], limit=3,
                          show_progress=False)
    assert s["pairs_evaluated"] == 3 and "**Partial**" in protocols.format_3dmatch(s)
    with pytest.raises(protocols.BenchmarkDataError, match="no gt.log"):
        found.pairs(["val"])                                           # hotel1 is not in this layout


def test_protocol_pair_mask_is_what_the_scene_evaluation_scores(layout):
    root, scenes = layout
    gt = metrics.read_gt_log(root / "benchmarks" / "3DMatch" / TRAIN_A / "gt.log")
    info = metrics.read_gt_info(root / "benchmarks" / "3DMatch" / TRAIN_A / "gt.info")
    res = metrics.evaluate_3dmatch_scene(gt, info, gt.pairs, gt.matrices)
    np.testing.assert_array_equal(gt.pairs[metrics.protocol_pair_mask(gt)], res.pairs)
    np.testing.assert_array_equal(res.pairs, SCORED)


def test_cli_runs_a_baseline_and_writes_the_reports(layout, tmp_path: Path, capsys):
    root, _ = layout
    out = tmp_path / "cli"
    rc = bench.main(["3dmatch", "--root", str(root), "--scenes", TRAIN_A, "--method", "icp", "--threads", "1",
                     "--out", str(out), "--no-progress"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "icp" and summary["pairs_evaluated"] == 2
    text = (out / "summary.md").read_text()
    assert "| **all pairs** |" in text and TRAIN_A in text and text in capsys.readouterr().out
    assert bench.main(["3dmatch", "--root", str(root), "--scenes", "nope", "--method", "icp", "--out", str(out),
                       "--no-progress"]) == 2


def test_real_data_slice(shared_dir: Path, tmp_path: Path):
    root = shared_dir / "data" / "3dmatch_real"
    if not (root / "manifest.json").is_file():
        pytest.skip("shared/data/3dmatch_real not present")
    out = tmp_path / "real"
    for method, extra in (("icp", ["--pairs-per-scene", "2"]), ("regtr", ["--limit", "1"])):
        rc = bench.main(["3dmatch", "--root", str(root), "--benchmark", "3DLoMatch", "--scenes", "val",
                         "--method", method, *extra, "--out", str(out / method), "--no-progress"])
        assert rc == 0
        summary = json.loads((out / method / "summary.json").read_text())
        assert summary["layout"] == "3dmatch_real" and summary["partial"]
        assert list(summary["per_scene"]) == ["sun3d-hotel_umd-maryland_hotel1"]
        assert summary["pairs_evaluated"] == int(extra[1]) and summary["time_ms_median"] > 0
        assert ("acceptance" in summary) == (method == "regtr")  # the node's pair mode says what it accepted
    verdicts = json.loads((out / "regtr" / "summary.json").read_text())["acceptance"]
    assert set(verdicts) == {"accepted", "precision", "recall", "accepted_by_source", "correct_by_source"}
    assert sum(verdicts["accepted_by_source"].values()) == verdicts["accepted"]
    row = (out / "regtr" / "pairs.csv").read_text().splitlines()
    assert "status" in row[0] and "pose_source" in row[0]


def test_acceptance_summary_counts_verdicts_against_the_ground_truth():
    from regtr_core.evaluation.protocols import acceptance_summary

    rows = [{"success": True, "status": "accepted", "pose_source": "network"},
            {"success": True, "status": "accepted", "pose_source": "fpfh_ransac"},
            {"success": False, "status": "accepted", "pose_source": "fpfh_ransac"},
            {"success": True, "status": "rejected", "pose_source": "network"},
            {"success": False, "status": "rejected", "pose_source": "network"}]
    summary = acceptance_summary(rows)
    assert summary["accepted"] == 3 and summary["precision"] == pytest.approx(2 / 3)
    assert summary["recall"] == pytest.approx(2 / 3)
    assert summary["accepted_by_source"] == {"fpfh_ransac": 2, "network": 1}
    assert summary["correct_by_source"] == {"fpfh_ransac": 1, "network": 1}
