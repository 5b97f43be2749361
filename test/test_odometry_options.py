"""One scan-topic option name in every tool (``--points-topic``, ``--topic`` as its alias) and
``--scan-stride`` (every K-th scan) of regtr-eval / regtr-compare."""
import pytest

from regtr_ros.cli import compare, evaluate, replay
from regtr_ros.evaluation import options


@pytest.mark.parametrize("parser,dest", [(evaluate.build_parser, "topic"), (compare.build_parser, "topic"),
                                         (replay.build_parser, "points_topic")])
def test_points_topic_and_its_alias(parser, dest, tmp_path):
    for flag in ("--points-topic", "--topic"):
        args = parser().parse_args(["bag", "--out", str(tmp_path), flag, "/velodyne_points"])
        assert getattr(args, dest) == "/velodyne_points"


def test_scan_stride_keeps_every_kth_scan(repo_root, tmp_path):
    bag = repo_root / "bags" / "synthetic_sequence"  # 20 scans
    stamps = {}
    for stride in (1, 3):
        args = evaluate.build_parser().parse_args([str(bag), "--mode", "odometry", "--out", str(tmp_path),
                                                   "--scan-stride", str(stride)])
        scans, total = options.scan_source(args)
        stamps[stride] = [c.stamp_ns for c in scans()]
        assert len(stamps[stride]) == total
    assert len(stamps[1]) == 20 and stamps[3] == stamps[1][::3]
    args = evaluate.build_parser().parse_args([str(bag), "--mode", "odometry", "--out", str(tmp_path),
                                               "--scan-stride", "0"])
    with pytest.raises(options.EvaluationInputError, match="scan-stride"):
        options.scan_source(args)
