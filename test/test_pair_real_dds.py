"""The node with its defaults (bundled weights, ``profile: auto``, the calibrated acceptance rule) in pair
mode over real DDS on real RGB-D fragments of a test scene no model was trained, selected or calibrated on
(3dmatch_real, mit_lab_hj, 3DMatch pair 33 <- 37): it publishes ``~/transform``, ``~/pose``, the
correspondences and the overlap for that correct pair, and a pair whose source is a fragment of another
scene (hotel3) is refused, not published."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(600)

from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from regtr_core.evaluation import metrics  # noqa: E402
from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg, output_topics  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402

SEC = 1_000_000_000
SCENE, SOURCE, TARGET = "sun3d-mit_lab_hj-lab_hj_tea_nov_2_2012_scan1_erika", 37, 33
OTHER_SCENE, OTHER_FRAGMENT = "sun3d-hotel_umd-maryland_hotel3", 8


@pytest.fixture(scope="module")
def real_pair(real_scene):
    scene = real_scene(SCENE)
    other = real_scene(OTHER_SCENE).fragment(OTHER_FRAGMENT)
    return {"src_xyz": scene.fragment(SOURCE), "tgt_xyz": scene.fragment(TARGET),
            "pose": scene.relative_pose(TARGET, SOURCE)}, other


def test_node_defaults_publish_a_correct_real_pair_and_refuse_a_wrong_one(real_pair, tmp_path):
    pair, other = real_pair
    # the node's defaults: its input follows the reliable publishers below (input.qos_reliability auto)
    proc = NodeProcess({}, log_path=tmp_path / "node.log")
    with proc, ClientSession("test_pair_real_client") as session:
        session.wait_for_node(proc)
        rec = Recorder(session.node, output_topics("pair"))
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        pubs = [session.node.create_publisher(PointCloud2, topic, qos)
                for topic in ("/source/points", "/target/points")]
        session.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 20.0)

        stamp = 20 * SEC
        pubs[0].publish(cloud_msg(pair["src_xyz"], stamp, "cam_src"))
        pubs[1].publish(cloud_msg(pair["tgt_xyz"], stamp, "cam_tgt"))
        assert session.spin_until(lambda: rec.on("/registrar/transform"), 120.0), proc.log()[-3000:]
        session.spin_until(lambda: len(rec.on("/registrar/correspondences")) >= 2 and rec.on("/registrar/overlap")
                           and rec.on("/registrar/pose"), 10.0)
        tf = rec.on("/registrar/transform")[0]
        assert (tf.header.frame_id, tf.child_frame_id, stamp_to_ns(tf.header.stamp)) == ("cam_tgt", "cam_src", stamp)
        pose = pose_from_msg(tf.transform)
        assert metrics.relative_rotation_error(pair["pose"], pose) < 5.0
        assert metrics.relative_translation_error(pair["pose"], pose) < 0.1
        np.testing.assert_allclose(pose_from_msg(rec.on("/registrar/pose")[0].pose.pose), pose, atol=1e-6)
        assert {m.header.frame_id for m in rec.on("/registrar/correspondences")[:2]} == {"cam_src", "cam_tgt"}
        assert rec.on("/registrar/overlap")[0].width > 0

        # a fragment of another scene against this target: no overlap, nothing published
        stamp2 = 21 * SEC
        pubs[0].publish(cloud_msg(other, stamp2, "cam_src"))
        pubs[1].publish(cloud_msg(pair["tgt_xyz"], stamp2, "cam_tgt"))
        assert session.spin_until(lambda: rec.count("rejected") >= 1, 60.0), {k: v for k, v in rec.diagnostics().items() if k.startswith(("count", "last"))}
        assert all(stamp_to_ns(m.header.stamp) != stamp2 for m in rec.on("/registrar/transform"))
        assert rec.count("accepted") == 1
        assert proc.alive(), proc.log()[-3000:]
