"""The odometry node over real DDS on a stream of raw real KITTI-360 sweeps with faults injected: dropped
sweeps, a duplicated stamp, an empty and an all-NaN sweep, a malformed message and a sudden unannounced
jump; the base frame (base_to_sensor) and /tf + /tf_static (when tf2_msgs or tf2_ros is importable)."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(900)  # ends by itself; backstop

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg, output_topics  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402
from regtr_ros.parameters import pose_matrix  # noqa: E402

SEC = 1_000_000_000
PERIOD = 100_000_000
NODE = "registrar_stream"
BASE_TO_SENSOR = [1.2, 0.0, 1.7, 0.0, 0.0, 0.0871557, 0.9961947]  # 1.2 m ahead, 1.7 m up, yawed 10 deg
# (sweep index, stamp index): sweeps 4-5 dropped (stamps jump too), sweeps 9-11 skipped with the stamps
# going on as if nothing happened (~3 m the motion model does not expect)
STREAM = [(0, 0), (1, 1), (2, 2), (3, 3), (6, 6), (7, 7), (8, 8), (12, 9), (13, 10), (14, 11)]


@pytest.fixture(scope="module")
def sweeps(shared_dir):
    from msg_tools.real_sweeps import kitti360_sweeps

    if not (shared_dir / "data" / "kitti360_sweeps").is_dir():
        pytest.skip("../shared/data/kitti360_sweeps is not available")
    return kitti360_sweeps(shared_dir, 15)


@pytest.fixture(scope="module")
def reference(sweeps):
    """Sensor poses of the clean stream from the node's own processing, in-process."""
    from regtr_core import Registrar
    from regtr_core.inference.pipeline import Pipeline
    from regtr_core.inference.pipeline_config import PipelineConfig
    from regtr_core.inference.records import Cloud

    pipe = Pipeline(Registrar.default(profile="lidar"), PipelineConfig())  # the node: lidar in odometry mode
    return {k: pipe.odometry_step(Cloud(sweeps[k], SEC + t * PERIOD, "velodyne")).odometry.pose for k, t in STREAM}


def _tf_types():
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None
    return TFMessage


def test_node_survives_faults_and_keeps_the_trajectory(sweeps, reference, tmp_path):
    params = {"mode": "odometry", "base_frame": "base_link", "base_to_sensor": BASE_TO_SENSOR}  # else defaults
    tf_type = _tf_types()
    base_to_sensor = pose_matrix(BASE_TO_SENSOR)
    with NodeProcess(params, NODE, log_path=tmp_path / "node.log") as proc, ClientSession("stream_client") as s:
        s.wait_for_node(proc)
        rec = Recorder(s.node, output_topics("odometry", NODE))
        tf_msgs, static_msgs = [], []
        if tf_type is not None:
            s.node.create_subscription(tf_type, "/tf", tf_msgs.append,
                                       QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
            s.node.create_subscription(tf_type, "/tf_static", static_msgs.append,
                                       QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                  durability=DurabilityPolicy.TRANSIENT_LOCAL))
        pub = s.node.create_publisher(PointCloud2, "/points", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        assert s.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)

        def odometry_at(stamp):
            return [m for m in rec.on(f"/{NODE}/odometry") if stamp_to_ns(m.header.stamp) == stamp]

        def send_and_wait(msg, what):
            before = rec.count("processed", NODE) + rec.count("bad_messages", NODE)
            pub.publish(msg)
            assert s.spin_until(lambda: rec.count("processed", NODE) + rec.count("bad_messages", NODE) > before
                                or not proc.alive(), 120.0), what
            assert proc.alive(), proc.log()[-3000:]

        for position, (k, t) in enumerate(STREAM):
            stamp = SEC + t * PERIOD
            send_and_wait(cloud_msg(sweeps[k], stamp, "velodyne"), f"sweep {k}")
            assert s.spin_until(lambda: odometry_at(stamp), 30.0), f"no odometry for sweep {k}"
            if position == 5:  # faults between valid sweeps
                send_and_wait(cloud_msg(sweeps[k + 1], stamp, "velodyne"), "duplicated stamp")
                send_and_wait(cloud_msg(np.zeros((0, 3), np.float32), stamp + PERIOD // 2, "velodyne"), "empty")
                send_and_wait(cloud_msg(np.full((5000, 3), np.nan, np.float32), stamp + PERIOD // 2, "velodyne"),
                              "all NaN")
                broken = cloud_msg(sweeps[k], stamp + PERIOD // 3, "velodyne")
                broken.point_step = 7
                send_and_wait(broken, "malformed")
        s.spin_until(lambda: False, 1.5)
        diag = rec.diagnostics(NODE)
        odometry = {stamp_to_ns(m.header.stamp): m for m in rec.on(f"/{NODE}/odometry")}
        assert proc.alive(), proc.log()[-3000:]

    # every valid sweep got an odometry message of the base in odom; the faults were counted, not chained
    assert len(odometry) == len(STREAM)
    assert all(m.header.frame_id == "odom" and m.child_frame_id == "base_link" for m in odometry.values())
    assert int(diag["count/invalid"]) >= 1 and int(diag["count/bad_messages"]) >= 3  # duplicate; empty, NaN, malformed
    assert int(diag["count/errors"]) == 0 and diag["last/odometry_status"] == "chained"
    # the base odometry is the sensor odometry seen from the base: T_bs T_s T_bs^-1, and it matches the clean run
    for k, t in STREAM:
        base = pose_from_msg(odometry[SEC + t * PERIOD].pose.pose)
        sensor = np.linalg.inv(base_to_sensor) @ base @ base_to_sensor
        assert np.linalg.norm(sensor[:3, 3] - reference[k][:3, 3]) < 0.05, k
    travelled = np.linalg.norm(reference[STREAM[-1][0]][:3, 3])
    assert travelled > 10.0  # ~1 m per sweep: the drop and the unannounced jump were both tracked
    if tf_type is not None:
        frames = {(t.header.frame_id, t.child_frame_id) for m in tf_msgs for t in m.transforms}
        assert ("odom", "base_link") in frames
        statics = [t for m in static_msgs for t in m.transforms]
        assert statics and statics[-1].header.frame_id == "base_link" and statics[-1].child_frame_id == "velodyne"
        np.testing.assert_allclose(pose_from_msg(statics[-1].transform), base_to_sensor, atol=1e-6)
