"""The registrar node over real DDS (loopback): pair-mode outputs, frames, stamps, field layouts,
equality with Registrar.register, diagnostics, reset, rejection; odometry mode chaining."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(900)  # DDS tests end by themselves; this is a backstop

from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from msg_tools.pointcloud2 import read_points  # noqa: E402
from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg, output_topics  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402
from regtr_core.inference.pipeline import Pipeline  # noqa: E402
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402
from regtr_core.inference.records import Cloud  # noqa: E402

SEC = 1_000_000_000
ANSWER_TIMEOUT = 90.0


def _params(weights, **extra):
    return {"checkpoint": str(weights), "config": "modelnet", "device": "cpu", "num_threads": 1,
            "acceptance.min_confidence": 0.0, "acceptance.min_inlier_keypoints": 0, **extra}


@pytest.fixture(scope="module")
def clouds(shared_dir):
    z = np.load(shared_dir / "conformance" / "expected" / "modelnet_pair0_seed1234.npz")
    return z["src_xyz"], z["tgt_xyz"]


@pytest.fixture(scope="module")
def registrar(conformance_weights):
    from regtr_core import Registrar

    return Registrar.from_checkpoint(conformance_weights("modelnet"), config="modelnet")


@pytest.fixture(scope="module")
def pair_node(conformance_weights, tmp_path_factory):
    proc = NodeProcess(_params(conformance_weights("modelnet")),
                       log_path=tmp_path_factory.mktemp("node") / "pair.log")
    with proc, ClientSession("test_node_client") as session:
        session.wait_for_node(proc)
        recorder = Recorder(session.node, output_topics("pair"))
        pubs = [session.node.create_publisher(PointCloud2, topic, qos_profile_sensor_data)
                for topic in ("/source/points", "/target/points")]
        session.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 20.0)
        yield proc, session, recorder, pubs
        assert proc.alive(), proc.log()[-3000:]


def _publish_pair(session, pubs, src, tgt, stamp_ns):
    pubs[0].publish(cloud_msg(src, stamp_ns, "src_frame"))
    pubs[1].publish(cloud_msg(tgt, stamp_ns + 5_000_000, "tgt_frame"))


def _transform_at(recorder, stamp_ns):
    return [m for m in recorder.on("/registrar/transform") if stamp_to_ns(m.header.stamp) == stamp_ns]


def test_pair_outputs(pair_node, clouds, registrar):
    proc, session, rec, pubs = pair_node
    src, tgt = clouds
    stamp = 10 * SEC + 123
    _publish_pair(session, pubs, src, tgt, stamp)
    assert session.spin_until(lambda: _transform_at(rec, stamp), ANSWER_TIMEOUT), proc.log()[-3000:]
    session.spin_until(lambda: len(rec.on("/registrar/correspondences")) >= 2 and rec.on("/registrar/markers")
                       and rec.on("/registrar/overlap") and rec.on("/registrar/pose"), 10.0)
    tf = _transform_at(rec, stamp)[0]
    assert tf.header.frame_id == "tgt_frame" and tf.child_frame_id == "src_frame"

    expected = registrar.register(src, tgt)
    np.testing.assert_allclose(pose_from_msg(tf.transform), expected.pose, atol=2e-4)

    pose = rec.on("/registrar/pose")[0]
    assert stamp_to_ns(pose.header.stamp) == stamp and pose.header.frame_id == "tgt_frame"
    np.testing.assert_allclose(pose_from_msg(pose.pose.pose), expected.pose, atol=2e-4)
    cov = np.array(pose.pose.covariance).reshape(6, 6)
    local = Pipeline(registrar, PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0)).register_pair(
        Cloud(src, stamp, "src_frame"), Cloud(tgt, stamp + 5_000_000, "tgt_frame"))
    np.testing.assert_allclose(cov, local.covariance, rtol=1e-2, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(cov) > 0)

    corr = {int(read_points(m)["direction"][0]): m for m in rec.on("/registrar/correspondences")[:2]}
    assert set(corr) == {0, 1}
    for direction, frame, kp, pred, ov, st in ((0, "src_frame", expected.src_keypoints, expected.src_corr,
                                               expected.src_overlap, stamp),
                                              (1, "tgt_frame", expected.tgt_keypoints, expected.tgt_corr,
                                               expected.tgt_overlap, stamp + 5_000_000)):
        msg = corr[direction]
        assert msg.header.frame_id == frame and stamp_to_ns(msg.header.stamp) == st
        assert [(f.name, f.datatype) for f in msg.fields] == [
            ("x", 7), ("y", 7), ("z", 7), ("corr_x", 7), ("corr_y", 7), ("corr_z", 7), ("overlap", 7),
            ("direction", 2)]
        pts = read_points(msg)
        np.testing.assert_allclose(np.stack([pts["x"], pts["y"], pts["z"]], 1), kp, atol=1e-4)
        np.testing.assert_allclose(np.stack([pts["corr_x"], pts["corr_y"], pts["corr_z"]], 1), pred, atol=1e-3)
        np.testing.assert_allclose(pts["overlap"], ov, atol=1e-3)
        assert np.all(pts["direction"] == direction)

    overlap = rec.on("/registrar/overlap")[0]
    assert overlap.header.frame_id == "src_frame" and stamp_to_ns(overlap.header.stamp) == stamp
    assert [f.name for f in overlap.fields] == ["x", "y", "z", "overlap"]
    assert overlap.width == expected.src_keypoints.shape[0]

    marker = rec.on("/registrar/markers")[0].markers[0]
    assert marker.header.frame_id == "tgt_frame" and marker.type == marker.LINE_LIST
    n_lines = int((expected.src_overlap > 0.5).sum() + (expected.tgt_overlap > 0.5).sum())
    assert len(marker.points) == 2 * n_lines == len(marker.colors)


def test_diagnostics(pair_node):
    proc, session, rec, _ = pair_node
    assert session.spin_until(lambda: rec.count("processed") >= 1, 10.0)
    diag = rec.diagnostics()
    for key in ("rate_hz/processed", "count/queue_drops", "count/bad_messages", "count/rejected",
                "count/reverse_confirmed", "timing_ms/last/register", "timing_ms/mean/registrar/backbone", "last_reject_reason"):
        assert key in diag, key
    assert diag["last/pose_source"] in ("network", "")  # pair mode: never the odometry prior
    n = len(rec.on("/diagnostics"))
    assert session.spin_until(lambda: len(rec.on("/diagnostics")) >= n + 2, 5.0)  # >= 1 Hz


def test_rejection_and_runtime_parameters(pair_node, clouds):
    proc, session, rec, pubs = pair_node
    src, tgt = clouds
    bad = session.set_parameter("acceptance.min_confidence", 2.0)
    assert not bad.successful and "acceptance.min_confidence" in bad.reason
    static = session.set_parameter("mode", "odometry")
    assert not static.successful
    assert session.set_parameter("acceptance.min_confidence", 1.0).successful
    try:
        before = rec.count("rejected")
        stamp = 20 * SEC
        _publish_pair(session, pubs, src, tgt, stamp)
        assert session.spin_until(lambda: rec.count("rejected") > before, ANSWER_TIMEOUT), proc.log()[-3000:]
        assert "min_confidence" in rec.diagnostics()["last_reject_reason"]
        session.spin_until(lambda: False, 1.0)
        assert not _transform_at(rec, stamp)
    finally:
        assert session.set_parameter("acceptance.min_confidence", 0.0).successful


def test_reset_service(pair_node, clouds):
    from std_srvs.srv import Trigger

    proc, session, rec, pubs = pair_node
    src, tgt = clouds
    pubs[0].publish(cloud_msg(src, 30 * SEC, "src_frame"))  # unmatched: stays queued
    session.spin_until(lambda: False, 0.5)
    resp = session.call(Trigger, "/registrar/reset", Trigger.Request())
    assert resp.success and "pairing" in resp.message
    pubs[1].publish(cloud_msg(tgt, 30 * SEC, "tgt_frame"))  # its partner was cleared: no pair
    stamp = 31 * SEC
    _publish_pair(session, pubs, src, tgt, stamp)
    assert session.spin_until(lambda: _transform_at(rec, stamp), ANSWER_TIMEOUT)
    assert not _transform_at(rec, 30 * SEC)
    assert session.spin_until(lambda: rec.count("resets") >= 1, 5.0)


def _scan_sequence(shared_dir, n=4):
    from scipy.spatial.transform import Rotation

    z = np.load(shared_dir / "data" / "modelnet_airplane_2048.npz")
    cloud = z["points"][0, ::4, :3].astype(np.float32)  # 512 points
    scans, poses = [], []
    for k in range(n):
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_euler("z", 5 * k, degrees=True).as_matrix()
        pose[:3, 3] = [0.05 * k, 0.0, 0.0]
        scans.append(((cloud - pose[:3, 3]) @ pose[:3, :3]).astype(np.float32))  # world -> sensor k
        poses.append(pose)
    return scans


def test_odometry_mode(conformance_weights, registrar, shared_dir, tmp_path):
    from nav_msgs.msg import Odometry, Path

    scans = _scan_sequence(shared_dir)
    # the network on every scan (the default local-map odometry over DDS: test_odometry_stream_dds.py); the
    # reliable publisher gets a reliable input (input.qos_reliability auto), so no scan of this lock-step test is lost
    proc = NodeProcess(_params(conformance_weights("modelnet"), mode="odometry", **{
        "frames.odom": "map_odom", "odometry.method": "scan_to_scan"}),
                       node_name="registrar_odom", log_path=tmp_path / "odom.log")
    with proc, ClientSession("test_odom_client") as session:
        session.wait_for_node(proc)
        rec = Recorder(session.node, {"/registrar_odom/odometry": Odometry, "/registrar_odom/path": Path})
        pub = session.node.create_publisher(PointCloud2, "/points",
                                            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        session.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)
        for k, scan in enumerate(scans):
            pub.publish(cloud_msg(scan, (100 + k) * SEC, "lidar"))
            assert session.spin_until(lambda: len(rec.on("/registrar_odom/odometry")) > k, ANSWER_TIMEOUT), \
                proc.log()[-3000:]
        session.spin_until(lambda: len(rec.on("/registrar_odom/path")) >= len(scans), 5.0)
        odo = rec.on("/registrar_odom/odometry")
        paths = rec.on("/registrar_odom/path")
        assert proc.alive()
    assert [len(p.poses) for p in paths] == list(range(1, len(scans) + 1))
    assert all(o.header.frame_id == "map_odom" and o.child_frame_id == "lidar" for o in odo)
    assert [stamp_to_ns(o.header.stamp) for o in odo] == [(100 + k) * SEC for k in range(len(scans))]
    np.testing.assert_allclose(pose_from_msg(odo[0].pose.pose), np.eye(4), atol=1e-9)
    chained = np.eye(4)
    for k in range(1, len(scans)):
        chained = chained @ registrar.register(scans[k], scans[k - 1]).pose
        np.testing.assert_allclose(pose_from_msg(odo[k].pose.pose), chained, atol=1e-3)
        np.testing.assert_allclose(pose_from_msg(paths[-1].poses[k].pose), chained, atol=1e-3)
