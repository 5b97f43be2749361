"""The odometry node over real DDS recovers from an unannounced 10 m jump in the raw KITTI-360 stream (sweeps
missing, stamps going on) with its default parameters: the pose after the jump is the full stream's, the
diagnostics count the global recovery. The in-process cases are in test_jump_recovery.py."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(900)  # ends by itself; backstop

from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from regtr_core.evaluation.jump_streams import (JumpCase, full_stream, jump_stream, resume_for_jump,  # noqa: E402
                                                run_stream)
from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg, output_topics  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402

SEC, PERIOD = 1_000_000_000, 100_000_000
NODE = "registrar_jump"
LAST = 5


@pytest.fixture(scope="module")
def sweeps(shared_dir):
    from msg_tools.real_sweeps import kitti360_sweeps

    if not (shared_dir / "data" / "kitti360_sweeps").is_dir():
        pytest.skip("../shared/data/kitti360_sweeps is not available")
    return kitti360_sweeps(shared_dir, 20)


def test_node_recovers_from_a_jump(sweeps, tmp_path):
    from regtr_core import Registrar
    from regtr_core.inference.pipeline import Pipeline
    from regtr_core.inference.pipeline_config import PipelineConfig

    pipe = Pipeline(Registrar.default(profile="lidar"), PipelineConfig())  # the node: lidar in odometry mode
    reference = [r.odometry.pose for r in run_stream(pipe.odometry_step, full_stream(sweeps))]
    positions = np.array([pose[:3, 3] for pose in reference])
    items = jump_stream(sweeps, JumpCase("10 m", LAST, resume_for_jump(positions, LAST, 10.0), 3))
    with NodeProcess({"mode": "odometry"}, NODE, log_path=tmp_path / "node.log") as proc, \
            ClientSession("jump_client") as s:
        s.wait_for_node(proc)
        rec = Recorder(s.node, output_topics("odometry", NODE))
        pub = s.node.create_publisher(PointCloud2, "/points", QoSProfile(depth=10,
                                                                         reliability=ReliabilityPolicy.RELIABLE))
        assert s.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)
        for i, item in enumerate(items):
            stamp = SEC + i * PERIOD  # the stamps go on as if no sweep were missing
            pub.publish(cloud_msg(item.xyz, stamp, "velodyne"))
            assert s.spin_until(lambda: any(stamp_to_ns(m.header.stamp) == stamp
                                            for m in rec.on(f"/{NODE}/odometry")) or not proc.alive(), 120.0), i
            assert proc.alive(), proc.log()[-3000:]
        s.spin_until(lambda: False, 1.0)
        diag = rec.diagnostics(NODE)
        odometry = {stamp_to_ns(m.header.stamp): pose_from_msg(m.pose.pose) for m in rec.on(f"/{NODE}/odometry")}
    assert int(diag.get("count/pose_source/global+local_map", 0)) >= 1 and int(diag["count/errors"]) == 0
    last_item = items[-1]
    pose = odometry[SEC + (len(items) - 1) * PERIOD]
    assert np.linalg.norm(pose[:3, 3] - reference[last_item.index][:3, 3]) < 0.2
    assert diag["last/odometry_status"] == "chained"
