"""regtr-replay: --offline and --live write the same topics and the same transforms."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(900)  # DDS tests end by themselves; this is a backstop

from msg_tools.bags import bag_info, read_messages  # noqa: E402
from msg_tools.record import write_pair_bag  # noqa: E402
from regtr_ros.cli import replay  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402


@pytest.fixture(scope="module")
def pair_bag(shared_dir, tmp_path_factory):
    z = np.load(shared_dir / "conformance" / "expected" / "modelnet_pair0_seed1234.npz")
    src, tgt = z["src_xyz"], z["tgt_xyz"]
    path = tmp_path_factory.mktemp("replay") / "in_bag"
    write_pair_bag(path, [(src, tgt, None), (tgt[::2], src[::2], None)])
    return path


def _args(weights, bag, out, *extra):
    return [str(bag), "--out", str(out), "--checkpoint", str(weights), "--config", "modelnet",
            "-p", "device=cpu", "-p", "num_threads=1", "-p", "acceptance.min_confidence=0.0",
            "-p", "acceptance.min_inlier_keypoints=0", *extra]


def _transforms(bag):
    return {stamp_to_ns(m.header.stamp): (m.header.frame_id, m.child_frame_id, pose_from_msg(m.transform))
            for _, _, m in read_messages(bag, ["/registrar/transform"])}


def test_offline_and_live_agree(conformance_weights, pair_bag, tmp_path, capsys):
    weights = conformance_weights("modelnet")
    offline, live = tmp_path / "offline", tmp_path / "live"
    assert replay.main(_args(weights, pair_bag, offline, "--offline")) == 0
    assert replay.main(_args(weights, pair_bag, live, "--live")) == 0
    assert "2 jobs, 2 accepted" in capsys.readouterr().out
    topics_off, topics_live = set(bag_info(offline).topics), set(bag_info(live).topics)
    assert topics_off == topics_live >= {"/registrar/transform", "/registrar/pose", "/registrar/correspondences",
                                         "/registrar/overlap", "/registrar/markers", "/diagnostics"}
    a, b = _transforms(offline), _transforms(live)
    assert len(a) == 2 and a.keys() == b.keys()
    for stamp in a:
        assert a[stamp][:2] == b[stamp][:2] == ("tgt_camera", "src_camera")
        np.testing.assert_allclose(a[stamp][2], b[stamp][2], atol=1e-5)
    assert bag_info(offline).topics["/registrar/correspondences"].count == 4


def test_bad_arguments(pair_bag, tmp_path, capsys):
    assert replay.main([str(pair_bag), "--out", str(tmp_path / "o"), "-p", "mode=bogus"]) == 2
    assert "mode" in capsys.readouterr().err
    assert replay.main([str(pair_bag), "--out", str(tmp_path / "o"), "--source-topic", "/nope",
                        "--checkpoint", "/nonexistent.pth"]) == 1


def test_offline_odometry(conformance_weights, shared_dir, tmp_path):
    from msg_tools.record import write_sequence_bag

    z = np.load(shared_dir / "data" / "modelnet_airplane_2048.npz")
    cloud = z["points"][1, ::5, :3].astype(np.float32)
    poses = [np.eye(4) for _ in range(3)]
    for k, pose in enumerate(poses):
        pose[0, 3] = 0.05 * k
    scans = [cloud - pose[:3, 3].astype(np.float32) for pose in poses]
    bag, out = tmp_path / "seq", tmp_path / "odo_out"
    write_sequence_bag(bag, scans, poses, sensor_frame="lidar")
    args = _args(conformance_weights("modelnet"), bag, out, "--offline", "--mode", "odometry")
    assert replay.main(args) == 0
    odo = [m for _, _, m in read_messages(out, ["/registrar/odometry"])]
    paths = [m for _, _, m in read_messages(out, ["/registrar/path"])]
    assert len(odo) == 3 and [len(p.poses) for p in paths] == [1, 2, 3]
    assert all(m.header.frame_id == "odom" and m.child_frame_id == "lidar" for m in odo)
    transforms = [m for _, _, m in read_messages(out, ["/registrar/transform"])]
    chained = pose_from_msg(transforms[0].transform) @ pose_from_msg(transforms[1].transform)
    np.testing.assert_allclose(pose_from_msg(odo[2].pose.pose), chained, atol=1e-5)
