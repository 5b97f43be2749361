"""msg_tools.bags / ground_truth / record / cli.bag: real rosbag2 (mcap, sqlite3) and ROS 1 files."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path as PathMsg
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from bag_compare import assert_bags_match  # decoded-content comparison (same test folder)
from msg_tools import BagError, GroundTruthError
from msg_tools.bags import (BagWriter, RawMessage, bag_info, from_rclpy, read_messages, serialize, to_rclpy,
                            typestore)
from msg_tools.cli.bag import main as bag_main
from msg_tools.ground_truth import (TransformBuffer, Trajectory, read_kitti, read_tum, trajectory_from_topic,
                                    write_kitti, write_tum)
from msg_tools.pointcloud2 import create_cloud_xyz32, read_xyz
from msg_tools.record import DEMO_PAIRS, tf_message, transform_stamped, write_pair_bag, write_sequence_bag
from msg_tools.transforms import make_transform, quat_to_matrix

SEC = 1_000_000_000
REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("REGTR_SHARED", REPO / ".." / "shared"))


def stamp(ns: int) -> Time:
    return Time(sec=ns // SEC, nanosec=ns % SEC)


def header(frame: str, ns: int) -> Header:
    return Header(frame_id=frame, stamp=stamp(ns))


def rot_z(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def sample_messages(ns: int) -> dict:
    """One rclpy message of every type the writer must support, keyed by topic."""
    cloud = create_cloud_xyz32(header("lidar", ns), np.arange(30, dtype=np.float32).reshape(10, 3))
    tf = transform_stamped("map", "lidar", ns, make_transform(rot_z(30), [1, 2, 3]))
    odom = Odometry(header=header("odom", ns), child_frame_id="base")
    odom.pose.pose.position.x, odom.pose.pose.orientation.w = 4.0, 1.0
    odom.pose.covariance[0] = 0.5
    path = PathMsg(header=header("map", ns), poses=[PoseStamped(header=header("map", ns + k)) for k in range(3)])
    markers = MarkerArray(markers=[Marker(header=header("map", ns), ns="corr", id=k, type=Marker.LINE_LIST)
                                   for k in range(2)])
    diag = DiagnosticArray(header=header("", ns), status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name="registrar", message="slow", values=[KeyValue(key="ms", value="120")])])
    cov = PoseWithCovarianceStamped(header=header("map", ns))
    cov.pose.pose.orientation.w = 1.0
    cov.pose.covariance = [float(i) for i in range(36)]
    return {"/points": cloud, "/tf_msg": tf, "/odom": odom, "/path": path, "/markers": markers,
            "/diagnostics": diag, "/pose_cov": cov}


# ---------------------------------------------------------------- write -> read round trips

@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_all_message_kinds(tmp_path, storage):
    bag = tmp_path / f"bag_{storage}"
    written = {}
    with BagWriter(bag, storage) as w:
        for k in range(2):
            for topic, msg in sample_messages(SEC + k * SEC).items():
                w.write(topic, msg, SEC + k * SEC)  # (b) rclpy messages
                written.setdefault(topic, []).append(msg)
            raw = serialize(sample_messages(SEC + k * SEC)["/tf_msg"])
            w.write("/raw", raw.data, SEC + k * SEC, msgtype=raw.msgtype)  # (a) raw CDR + type name
            tfm = tf_message([written["/tf_msg"][-1]])
            w.write("/tf", tfm, stamp_ns=SEC + k * SEC)  # (c) rosbags typestore message
    info = bag_info(bag)
    assert info.storage == storage and info.message_count == 2 * 9
    assert info.topics["/points"].msgtype == "sensor_msgs/msg/PointCloud2" and info.topics["/points"].count == 2
    assert info.topics["/tf"].msgtype == "tf2_msgs/msg/TFMessage"
    assert info.start_ns == SEC and info.end_ns == 2 * SEC and info.duration_ns == SEC
    got: dict = {}
    for topic, t, msg in read_messages(bag):
        got.setdefault(topic, []).append((t, msg))
    for topic, msgs in written.items():
        assert [t for t, _ in got[topic]] == [SEC, 2 * SEC]
        for original, (_, back) in zip(msgs, got[topic]):
            assert to_rclpy(back) == original, topic
    np.testing.assert_array_equal(read_xyz(got["/points"][0][1]), read_xyz(written["/points"][0]))
    assert to_rclpy(got["/raw"][0][1]) == written["/tf_msg"][0]
    assert got["/tf"][1][1].transforms[0].child_frame_id == "lidar"
    # topic selection, time window, raw mode
    sel = list(read_messages(bag, ["/odom"], start_ns=2 * SEC))
    assert [(t, ts) for t, ts, _ in sel] == [("/odom", 2 * SEC)]
    (_, _, raw_msg), = read_messages(bag, ["/points"], raw=True, stop_ns=2 * SEC)
    assert isinstance(raw_msg, RawMessage) and raw_msg.msgtype == "sensor_msgs/msg/PointCloud2"
    assert to_rclpy(raw_msg) == written["/points"][0]


def test_conversions_and_writer_errors(tmp_path):
    msg = sample_messages(5 * SEC)["/odom"]
    assert to_rclpy(from_rclpy(msg)) == msg
    assert type(to_rclpy(RawMessage(serialize(msg).data, "nav_msgs/msg/Odometry"))) is Odometry
    assert serialize(msg) == serialize(msg)  # deterministic bytes (padding zeroed)
    with pytest.raises(BagError, match="need a msgtype"):
        serialize(b"\x00\x01")
    with pytest.raises(BagError, match="not available"):
        to_rclpy(RawMessage(b"", "no_such_pkg/msg/Thing"))
    with pytest.raises(BagError, match="unknown storage"):
        BagWriter(tmp_path / "x", "rosbag9")
    bag = tmp_path / "b"
    with BagWriter(bag) as w:
        w.write("/odom", msg)  # record time from header.stamp
        with pytest.raises(BagError, match="no header stamp"):
            w.write("/tf", tf_message([]))
        with pytest.raises(BagError, match="another type"):
            w.write("/odom", sample_messages(0)["/path"])
    with pytest.raises(BagError, match="exists already"):
        BagWriter(bag)
    (tmp_path / "plain").mkdir()
    with pytest.raises(BagError, match="not a rosbag2 directory"):
        BagWriter(tmp_path / "plain", overwrite=True)
    with BagWriter(bag, "sqlite3", overwrite=True) as w:
        w.write("/odom", msg)
    assert bag_info(bag).storage == "sqlite3"


def test_ros1_bag_is_read(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    path = tmp_path / "old.bag"
    odom = from_rclpy(sample_messages(3 * SEC)["/odom"])
    ros1_odom = ros1.deserialize_ros1(typestore().cdr_to_ros1(serialize(odom).data, "nav_msgs/msg/Odometry"),
                                      "nav_msgs/msg/Odometry")
    with Writer(path) as w:
        conn = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ros1)
        w.write(conn, 3 * SEC, ros1.serialize_ros1(ros1_odom, "nav_msgs/msg/Odometry"))
    info = bag_info(path)
    assert info.storage == "ros1" and info.topics["/odom"].count == 1
    (topic, t, back), = read_messages(path, ["/odom"])
    assert (topic, t, back.child_frame_id, back.pose.pose.position.x) == ("/odom", 3 * SEC, "base", 4.0)
    traj = trajectory_from_topic(path, "/odom")
    assert traj.frame_id == "odom" and traj.poses[0][0, 3] == 4.0


# ---------------------------------------------------------------- broken input

@pytest.fixture()
def small_bag(tmp_path):
    def make(storage: str = "mcap") -> Path:
        bag = tmp_path / f"small_{storage}"
        with BagWriter(bag, storage) as w:
            for k in range(20):
                w.write("/points", create_cloud_xyz32(header("lidar", SEC + k * SEC),
                                                      np.full((500, 3), k, dtype=np.float32)))
            w.write("/tf", tf_message([]), stamp_ns=SEC)
        return bag
    return make


def test_missing_file_and_missing_topic(tmp_path, small_bag):
    with pytest.raises(BagError, match="bag not found: .*nothing_here"):
        bag_info(tmp_path / "nothing_here")
    with pytest.raises(BagError, match="bag not found"):
        read_messages(tmp_path / "nothing_here")
    bag = small_bag()
    with pytest.raises(BagError, match=r"\['/missing'\] not in bag; topics present: \['/points', '/tf'\]") as err:
        read_messages(bag, ["/points", "/missing"])
    assert str(bag) in str(err.value)
    assert issubclass(BagError, ValueError)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_truncated_and_corrupt_bags(small_bag, storage):
    bag = small_bag(storage)
    data_file = next(f for f in bag.iterdir() if f.suffix in (".mcap", ".db3"))
    content = data_file.read_bytes()
    data_file.write_bytes(content[: len(content) // 2])  # truncated
    with pytest.raises(BagError, match=str(bag.name)):
        for _ in read_messages(bag, ["/points"]):
            pass
    data_file.write_bytes(b"\x89garbage" * 100)  # corrupt
    with pytest.raises(BagError, match="cannot read bag"):
        list(read_messages(bag))
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed")
    with pytest.raises(BagError, match="cannot read bag"):
        bag_info(bag)


# ---------------------------------------------------------------- ground truth: /tf chains

def tf_bag(tmp_path: Path) -> Path:
    """world -> odom dynamic (0, 1, 2 s; rotates 0/90/90 deg about z, moves along x), static odom -> base -> lidar."""
    bag = tmp_path / "tf_bag"
    samples = [(0, 0.0, [0, 0, 0]), (SEC, 90.0, [2, 0, 0]), (2 * SEC, 90.0, [2, 4, 0])]
    with BagWriter(bag) as w:
        w.write("/tf_static", tf_message([
            transform_stamped("odom", "base", 0, make_transform(np.eye(3), [0, 0, 1])),
            transform_stamped("base", "lidar", 0, make_transform(rot_z(180), [0.5, 0, 0]))]), stamp_ns=0)
        for t, deg, trans in samples:
            w.write("/tf", tf_message([transform_stamped("world", "odom", t, make_transform(rot_z(deg), trans))]),
                    stamp_ns=t)
    return bag


def test_tf_chain_static_dynamic_interpolation(tmp_path):
    buf = TransformBuffer.from_bag(tf_bag(tmp_path))
    assert buf.frames() == {"world", "odom", "base", "lidar"}
    base_lidar = make_transform(rot_z(180), [0.5, 0, 0])
    odom_base = make_transform(np.eye(3), [0, 0, 1])
    # exact sample, three hops
    want = make_transform(rot_z(90), [2, 0, 0]) @ odom_base @ base_lidar
    np.testing.assert_allclose(buf.lookup("world", "lidar", SEC), want, atol=1e-12)
    # interpolation at 0.5 s: 45 deg, translation halfway
    mid = make_transform(rot_z(45), [1, 0, 0]) @ odom_base @ base_lidar
    np.testing.assert_allclose(buf.lookup("world", "lidar", SEC // 2), mid, atol=1e-12)
    # reverse direction is the inverse; vectorised over stamps
    many = buf.lookup("lidar", "world", [0, SEC // 2, 3 * SEC // 2])
    assert many.shape == (3, 4, 4)
    np.testing.assert_allclose(many[1] @ mid, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(many[2], np.linalg.inv(make_transform(rot_z(90), [2, 2, 0]) @ odom_base @ base_lidar),
                               atol=1e-12)
    # static-only chain works at any time; identity for the same frame
    np.testing.assert_allclose(buf.lookup("odom", "lidar", 10**18), odom_base @ base_lidar, atol=1e-12)
    np.testing.assert_allclose(buf.lookup("lidar", "lidar", 5), np.eye(4))
    # extrapolation refused unless within tolerance
    with pytest.raises(GroundTruthError, match="outside the samples"):
        buf.lookup("world", "lidar", 3 * SEC)
    np.testing.assert_allclose(buf.lookup("world", "lidar", 2 * SEC + 5, tolerance_ns=10),
                               buf.lookup("world", "lidar", 2 * SEC))
    with pytest.raises(GroundTruthError, match="unknown"):
        buf.lookup("world", "camera", 0)
    buf.add_samples("x", "y", np.array([0]), np.eye(4)[None], static=True)
    with pytest.raises(GroundTruthError, match="no transform chain"):
        buf.lookup("world", "y", 0)


def test_tf_missing_topics(tmp_path, small_bag):
    bag = tmp_path / "no_tf"
    with BagWriter(bag) as w:
        w.write("/odom", sample_messages(SEC)["/odom"])
    with pytest.raises(BagError, match="none of the tf topics"):
        TransformBuffer.from_bag(bag)


# ---------------------------------------------------------------- ground truth: pose topics and files

def test_pose_topics(tmp_path):
    bag = tmp_path / "poses"
    poses = [make_transform(rot_z(10 * k), [k, 2 * k, 0.5]) for k in range(4)]
    with BagWriter(bag, "sqlite3") as w:
        for k, pose in enumerate(poses):
            t = SEC * (k + 1)
            tf = transform_stamped("map", "base", t, pose)
            ps = PoseStamped(header=header("map", t))
            ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (tf.transform.translation.x,
                                                                          tf.transform.translation.y, 0.5)
            ps.pose.orientation = tf.transform.rotation
            odom = Odometry(header=header("odom", t), child_frame_id="base")
            odom.pose.pose = ps.pose
            cov = PoseWithCovarianceStamped(header=header("map", t))
            cov.pose.pose = ps.pose
            for topic, msg in (("/gt_tf", tf), ("/gt_pose", ps), ("/odom", odom), ("/cov", cov)):
                w.write(topic, msg)
            w.write("/cloud", create_cloud_xyz32(header("base", t), np.zeros((1, 3), np.float32)))
    for topic, frame, child in (("/gt_tf", "map", "base"), ("/gt_pose", "map", ""), ("/odom", "odom", "base"),
                                ("/cov", "map", "")):
        traj = trajectory_from_topic(bag, topic)
        assert (traj.frame_id, traj.child_frame_id, len(traj)) == (frame, child, 4)
        np.testing.assert_allclose(traj.poses, np.stack(poses), atol=1e-12)
        np.testing.assert_array_equal(traj.stamps_ns, SEC * np.arange(1, 5))
        np.testing.assert_allclose(traj.at(SEC * 3 // 2)[:3, 3], [0.5, 1.0, 0.5], atol=1e-12)
    with pytest.raises(GroundTruthError, match="does not carry poses"):
        trajectory_from_topic(bag, "/cloud")
    with pytest.raises(BagError, match="topics present"):
        trajectory_from_topic(bag, "/nope")


def test_tum_and_kitti_files(tmp_path):
    rng = np.random.default_rng(3)
    q = rng.standard_normal((5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    poses = make_transform(quat_to_matrix(q), rng.standard_normal((5, 3)))
    stamps = 1_700_000_000 * SEC + np.arange(5) * 123_456_789
    traj = Trajectory(stamps, poses)
    write_tum(tmp_path / "t.txt", traj)
    back = read_tum(tmp_path / "t.txt")
    np.testing.assert_array_equal(back.stamps_ns, stamps)  # exact to the nanosecond
    np.testing.assert_allclose(back.poses, poses, atol=1e-12)
    (tmp_path / "hand.txt").write_text("# t x y z qx qy qz qw\n1.5 1 2 3 0 0 0 1\n2.5 3 2 1 0 0 1 0\n")
    hand = read_tum(tmp_path / "hand.txt")
    np.testing.assert_array_equal(hand.stamps_ns, [1_500_000_000, 2_500_000_000])
    np.testing.assert_allclose(hand.at(2 * SEC)[:3, 3], [2, 2, 2])
    np.testing.assert_allclose(hand.poses[1][:3, :3], rot_z(180), atol=1e-12)

    write_kitti(tmp_path / "k.txt", traj)
    k = read_kitti(tmp_path / "k.txt")
    np.testing.assert_allclose(k.poses, poses, atol=1e-12)
    np.testing.assert_array_equal(k.stamps_ns, np.arange(5) * 100_000_000)
    (tmp_path / "times.txt").write_text("\n".join(f"{0.1 * i:.6e}" for i in range(5)))
    np.testing.assert_array_equal(read_kitti(tmp_path / "k.txt", tmp_path / "times.txt").stamps_ns,
                                  np.arange(5) * 100_000_000)
    with pytest.raises(GroundTruthError, match="5 poses but 2 times"):
        read_kitti(tmp_path / "k.txt", [0.0, 0.1])
    with pytest.raises(GroundTruthError, match="need 12 numbers"):
        read_kitti(tmp_path / "t.txt")
    with pytest.raises(GroundTruthError, match="file not found"):
        read_tum(tmp_path / "absent.txt")
    (tmp_path / "bad.txt").write_text("1 2 3 4 5 6 7 x\n")
    with pytest.raises(GroundTruthError, match="not a TUM file"):
        read_tum(tmp_path / "bad.txt")


# ---------------------------------------------------------------- record helpers + fixture + CLI

def test_write_pair_and_sequence_bags(tmp_path):
    rng = np.random.default_rng(0)
    src = rng.standard_normal((50, 3)).astype(np.float32)
    t = make_transform(rot_z(20), [0.1, 0.2, 0.3])
    tgt = (src @ t[:3, :3].T + t[:3, 3]).astype(np.float32)
    n = write_pair_bag(tmp_path / "pairs", [(src, tgt, t), (tgt, src, None)], storage="sqlite3")
    assert n == 2
    msgs = list(read_messages(tmp_path / "pairs"))
    assert [m[0] for m in msgs] == ["/source/points", "/target/points", "/ground_truth",
                                    "/source/points", "/target/points"]
    assert msgs[0][2].header.stamp == msgs[1][2].header.stamp
    assert msgs[3][1] - msgs[0][1] == SEC
    gt = trajectory_from_topic(tmp_path / "pairs", "/ground_truth")
    assert (gt.frame_id, gt.child_frame_id) == ("tgt_camera", "src_camera")
    np.testing.assert_allclose(read_xyz(msgs[0][2]) @ gt.poses[0][:3, :3].T + gt.poses[0][:3, 3],
                               read_xyz(msgs[1][2]), atol=1e-5)
    poses = [make_transform(rot_z(5 * k), [k, 0, 0]) for k in range(3)]
    assert write_sequence_bag(tmp_path / "seq", [src] * 3, poses, sensor_frame="velodyne") == 3
    buf = TransformBuffer.from_bag(tmp_path / "seq")
    stamps = [ts for _, ts, _ in read_messages(tmp_path / "seq", ["/points"])]
    np.testing.assert_allclose(buf.lookup("world", "velodyne", stamps[2]), poses[2], atol=1e-12)
    with pytest.raises(ValueError, match="fewer poses"):
        write_sequence_bag(tmp_path / "seq2", [src] * 3, poses[:2])
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        write_pair_bag(tmp_path / "bad", [(src[:, :2], tgt, t)])


def test_3dmatch_demo_fixture():
    bag = REPO / "bags" / "3dmatch_demo"
    info = bag_info(bag)
    assert info.storage == "mcap" and info.message_count == 12
    assert sum(f.stat().st_size for f in bag.iterdir()) < 10 * 2**20
    msgs = list(read_messages(bag))
    src = [m for t, _, m in msgs if t == "/source/points"]
    tgt = [m for t, _, m in msgs if t == "/target/points"]
    gts = [m for t, _, m in msgs if t == "/ground_truth"]
    assert len(src) == len(tgt) == len(gts) == len(DEMO_PAIRS) == 4
    for s, t, g in zip(src, tgt, gts):
        assert s.header.stamp == t.header.stamp == g.header.stamp
        assert (s.header.frame_id, t.header.frame_id) == ("src_camera", "tgt_camera")
        assert (g.header.frame_id, g.child_frame_id) == ("tgt_camera", "src_camera")
    expected = SHARED / "conformance" / "expected" / "3dmatch_pair0_seed1234.npz"
    if not expected.is_file():
        pytest.skip("shared conformance data not available")
    ref = np.load(expected)
    np.testing.assert_array_equal(read_xyz(src[0]), ref["src_xyz"])
    np.testing.assert_array_equal(read_xyz(tgt[0]), ref["tgt_xyz"])
    gt = trajectory_from_topic(bag, "/ground_truth")
    np.testing.assert_allclose(gt.poses[0], ref["gt_pose"], atol=2e-4)  # pkl rotation is not orthonormal


def test_3dmatch_demo_ground_truth_aligns_each_pair():
    """The /ground_truth transform maps each source cloud onto its target: a fair share of the source points
    land within 3.75 cm of a target point (the benchmarks' overlap radius), their median distance ~1-2 cm."""
    bag = REPO / "bags" / "3dmatch_demo"
    msgs = list(read_messages(bag))
    src = [read_xyz(m) for t, _, m in msgs if t == "/source/points"]
    tgt = [read_xyz(m) for t, _, m in msgs if t == "/target/points"]
    poses = trajectory_from_topic(bag, "/ground_truth").poses
    for pair, s, t, pose in zip(DEMO_PAIRS, src, tgt, poses):
        dist, _ = cKDTree(t).query(s.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3])
        near = dist < 0.0375
        assert near.mean() > 0.2 and np.median(dist[near]) < 0.025, pair  # the inverse pose gives ~3 %


def test_3dmatch_demo_holds_no_training_pair():
    """No pair of bags/3dmatch_demo comes from a scene a model was trained on (3dmatch_real train scenes).
    DEMO_PAIRS describes the bag: same pair count here, same content in the regeneration test."""
    from regtr_core.training.datasets.threedmatch_real import TEST_SCENES, TRAIN_SCENES, scene_splits

    bag = REPO / "bags" / "3dmatch_demo"
    assert len(list(read_messages(bag, ["/ground_truth"]))) == len(DEMO_PAIRS)
    scenes = {pair.scene for pair in DEMO_PAIRS}
    assert not scenes & set(TRAIN_SCENES)
    assert {pair.scene for pair in DEMO_PAIRS if pair.info_entry is None} <= set(TEST_SCENES)
    real = SHARED / "data" / "3dmatch_real"
    if real.is_dir():  # the dataset's manifest may mark more scenes
        splits = scene_splits(real)
        assert all(splits.get(scene) != "train" for scene in scenes)


def test_3dmatch_demo_real_pairs_follow_the_selection_rule():
    """Each 3dmatch_real demo pair is the first gt.log pair of its list that the 3DMatch protocol scores and
    the other list does not also hold (a rule on the lists, not on any registration result)."""
    real = SHARED / "data" / "3dmatch_real" / "benchmarks"
    if not real.is_dir():
        pytest.skip("shared 3dmatch_real data not available")
    from regtr_core.evaluation.metrics import protocol_pair_mask, read_gt_log

    picked = [pair for pair in DEMO_PAIRS if pair.info_entry is None]
    assert {pair.benchmark for pair in picked} == {"3DMatch", "3DLoMatch"}
    for pair in picked:
        logs = {bench: read_gt_log(real / bench / pair.scene / "gt.log") for bench in ("3DMatch", "3DLoMatch")}
        own = logs[pair.benchmark]
        other = {tuple(p) for bench, log in logs.items() if bench != pair.benchmark for p in log.pairs.tolist()}
        first = next(tuple(p) for p, scored in zip(own.pairs.tolist(), protocol_pair_mask(own))
                     if scored and tuple(p) not in other)
        assert (pair.src, pair.tgt) == first


def test_3dmatch_demo_regenerates_same_content(tmp_path):
    """Same decoded content as the committed bag (not the same bytes: the ground truth is float64 math
    whose last bits depend on the CPU's SIMD kernels; tolerances in bag_compare)."""
    if not ((SHARED / "conformance" / "data" / "3dmatch_info").is_dir()
            and (SHARED / "data" / "3dmatch_real").is_dir()):
        pytest.skip("shared conformance / 3dmatch_real data not available")
    from msg_tools.record import main as record_main

    out = tmp_path / "3dmatch_demo"
    assert record_main(["3dmatch-demo", "--shared", str(SHARED), "--out", str(out)]) == 0
    assert_bags_match(out, REPO / "bags" / "3dmatch_demo")


def test_3dmatch_demo_readers_need_no_torch():
    """msg_tools reads the 3dmatch_real pairs through numpy-only regtr_core modules (no torch import)."""
    import subprocess
    import sys

    code = ("import sys, msg_tools.record, regtr_core.training.datasets.scene_fragments, regtr_core.evaluation.metrics; "
            "assert 'torch' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)


def test_3dmatch_demo_without_3dmatch_real_is_a_named_error(tmp_path, capsys):
    if not (SHARED / "conformance" / "data" / "3dmatch_info").is_dir():
        pytest.skip("shared conformance data not available")
    from msg_tools.record import main as record_main

    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "conformance").symlink_to((SHARED / "conformance").resolve())
    with pytest.raises(SystemExit) as exit_info:
        record_main(["3dmatch-demo", "--shared", str(tmp_path / "shared"), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "3dmatch_real/sun3d-mit_lab_hj" in err and "does not exist" in err
    assert not (tmp_path / "out").exists()


def test_bag_comparison_tolerates_rounding_only(tmp_path):
    """bag_compare: float rounding passes, anything else (values, frames, stamps, layout) fails."""
    rng = np.random.default_rng(1)
    src = rng.uniform(-5, 5, (200, 3)).astype(np.float32)
    pose = make_transform(rot_z(20), [0.1, 0.2, 0.3])

    def bag(name, points=src, t=pose, **kwargs):  # same bag name, so the same file names and metadata
        write_pair_bag(tmp_path / name / "pair", [(points, points, t)], **kwargs)
        return tmp_path / name / "pair"

    ref = bag("ref")
    assert_bags_match(bag("ulps", np.nextafter(src, np.float32(np.inf)), pose + 1e-15), ref)
    moved = src.copy()
    moved[7, 2] += 1e-3
    for other in (bag("moved", moved), bag("pose", t=pose + 1e-9), bag("frame", src_frame="cam"),
                  bag("stamp", start_ns=SEC), bag("fewer", src[:-1])):
        with pytest.raises(AssertionError):
            assert_bags_match(other, ref)


def test_cli_info(capsys, tmp_path):
    assert bag_main(["info", str(REPO / "bags" / "3dmatch_demo")]) == 0
    out = capsys.readouterr().out
    assert "storage:   mcap" in out and "duration:  3.000 s" in out and "messages:  12" in out
    assert "/source/points  sensor_msgs/msg/PointCloud2         4" in out
    assert "/ground_truth   geometry_msgs/msg/TransformStamped  4" in out
    assert bag_main(["info", str(tmp_path / "missing")]) == 2
    assert "bag not found" in capsys.readouterr().err
