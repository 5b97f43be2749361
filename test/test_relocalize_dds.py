"""The relocalisation entry point over real DDS (docs/NODE.md, "Relocalisation"), with the bundled weights and the
calibrated acceptance rule on real RGB-D fragments of the 3DMatch test scene of test_pair_real_dds.py (3dmatch_real,
mit_lab_hj, pair 33 <- 37, ground truth from the scene's fragment poses):

* pair mode: a reference cloud latched on ``~/relocalize/reference`` (published once, transient local) arms the
  registration of the next source cloud; the accepted pose on ``~/relocalize/pose`` is the sweep's sensor frame in
  the reference frame within 5 deg / 0.1 m of the ground truth; ``~/relocalize`` (Trigger) answers with it. A sweep
  of another scene (hotel3) is refused: no pose, the reason in the diagnostics and in the service's answer.
* odometry mode: without a reference the service registers the newest scan against the odometry's keyframe
  (refusing while the newest scan is the keyframe itself) and gives the pose in ``frames.odom``.

The nodes run with their defaults but for the mode-specific parameters below, and the sweeps come best effort
(``qos_profile_sensor_data``, what drivers use; the node's ``auto`` input follows it). The fragments are
under Fast DDS's 512 KiB shared-memory segment, so no profile is needed; sensor-size clouds from another process
are test_large_clouds_dds.py's. The test ends by itself in about a minute (CPU)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(300)  # the waits below are bounded; this is a backstop

from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseWithCovarianceStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from regtr_core.evaluation import metrics  # noqa: E402
from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402
from regtr_ros.relocalize import reference_qos  # noqa: E402

SEC = 1_000_000_000
SCENE, SOURCE, TARGET = "sun3d-mit_lab_hj-lab_hj_tea_nov_2_2012_scan1_erika", 37, 33
OTHER_SCENE, OTHER_FRAGMENT = "sun3d-hotel_umd-maryland_hotel3", 0  # refused by its ICP inlier fraction, 0.18 < 0.25
MAX_RRE_DEG, MAX_RTE_M = 5.0, 0.1
WAIT_S = 60.0  # one registration of a fragment pair on one CPU thread takes a few seconds
POSE, DIAGNOSTICS = "/registrar/relocalize/pose", "/diagnostics"


@pytest.fixture(scope="module")
def fragments(real_scene):
    scene = real_scene(SCENE)
    return {"sweep": scene.fragment(SOURCE), "reference": scene.fragment(TARGET),
            "pose": scene.relative_pose(TARGET, SOURCE),  # sweep (source) frame -> reference (target) frame
            "other": real_scene(OTHER_SCENE).fragment(OTHER_FRAGMENT)}


def _within_ground_truth(pose: np.ndarray, truth: np.ndarray) -> bool:
    return (metrics.relative_rotation_error(truth, pose) < MAX_RRE_DEG
            and metrics.relative_translation_error(truth, pose) < MAX_RTE_M)


def _relocalize(session: ClientSession) -> Trigger.Response:
    return session.call(Trigger, "/registrar/relocalize", Trigger.Request(), timeout=WAIT_S)


def _count(rec: Recorder, key: str) -> int:
    return int(rec.diagnostics().get(f"relocalize/{key}", 0))


def _sweep_publisher(session: ClientSession, rec: Recorder, topic: str, proc: NodeProcess):
    """A best-effort publisher of ``topic``, returned once the node's input subscribes best effort to it."""
    pub = session.node.create_publisher(PointCloud2, topic, qos_profile_sensor_data)
    _wait_for(session, rec, lambda: rec.diagnostics().get(f"input{topic}/subscription") == "best_effort"
              and pub.get_subscription_count() > 0, proc)
    return pub


def _wait_for(session: ClientSession, rec: Recorder, predicate, proc: NodeProcess) -> None:
    assert session.spin_until(predicate, WAIT_S), (
        {k: v for k, v in rec.diagnostics().items() if k.startswith(("relocalize", "count", "last"))},
        proc.log()[-3000:])


def test_pair_mode_relocalises_a_sweep_on_a_latched_reference_and_refuses_a_wrong_one(fragments, tmp_path):
    proc = NodeProcess({}, log_path=tmp_path / "node.log")
    with proc, ClientSession("test_relocalize_client") as session:
        session.wait_for_node(proc)
        rec = Recorder(session.node, {POSE: PoseWithCovarianceStamped, DIAGNOSTICS: DiagnosticArray})
        answer = _relocalize(session)
        assert (answer.success, answer.message) == (False, "no sweep received yet")

        # a map crop, published once and latched before the node's subscription has matched
        reference_pub = session.node.create_publisher(PointCloud2, "/registrar/relocalize/reference", reference_qos())
        reference_pub.publish(cloud_msg(fragments["reference"], 5 * SEC, "map"))
        _wait_for(session, rec, lambda: _count(rec, "references") >= 1, proc)
        answer = _relocalize(session)
        assert (answer.success, answer.message) == (False, "no sweep received yet")

        sweep_pub = _sweep_publisher(session, rec, "/source/points", proc)
        stamp = 20 * SEC
        sweep_pub.publish(cloud_msg(fragments["sweep"], stamp, "cam"))
        _wait_for(session, rec, lambda: rec.on(POSE), proc)
        msg = rec.on(POSE)[0]
        assert (msg.header.frame_id, stamp_to_ns(msg.header.stamp)) == ("map", stamp)
        pose = pose_from_msg(msg.pose.pose)
        assert _within_ground_truth(pose, fragments["pose"]), (pose, fragments["pose"])
        variances = np.diag(np.reshape(msg.pose.covariance, (6, 6)))
        assert np.all(np.isfinite(variances)) and np.all(variances > 0) and np.all(variances < 1.0)

        answer = _relocalize(session)  # the newest sweep against the newest reference, once more
        assert answer.success, answer.message
        assert answer.message.startswith(f"accepted: pose of cam in map at stamp {stamp}: xyz ["), answer.message
        _wait_for(session, rec, lambda: len(rec.on(POSE)) >= 2, proc)
        # registered anew (another random subsample of the sweep): the same pose up to the registration's noise
        assert _within_ground_truth(pose_from_msg(rec.on(POSE)[1].pose.pose), fragments["pose"])

        # the reference again (re-arms), then a sweep of another scene: refused, nothing published, reason given
        reference_pub.publish(cloud_msg(fragments["reference"], 6 * SEC, "map"))
        _wait_for(session, rec, lambda: _count(rec, "references") >= 2, proc)
        sweep_pub.publish(cloud_msg(fragments["other"], stamp + SEC, "cam"))
        _wait_for(session, rec, lambda: _count(rec, "rejected") >= 1, proc)
        reason = rec.diagnostics()["relocalize/last_reason"]
        assert reason and rec.diagnostics()["relocalize/last_status"] == "rejected"
        answer = _relocalize(session)
        assert not answer.success and answer.message.startswith("rejected: "), answer.message
        session.spin_until(lambda: False, 1.5)  # a late pose would show here
        assert len(rec.on(POSE)) == 2 and _count(rec, "accepted") == 2
        assert _count(rec, "requests") == 4 and _count(rec, "timeouts") == 0

        # a wait shorter than any registration: the service answers "timed out" while the worker goes on
        assert session.set_parameter("relocalize.service_timeout", 0.01).successful
        answer = _relocalize(session)
        assert not answer.success and answer.message.startswith("timed out after 0.01 s"), answer.message
        _wait_for(session, rec, lambda: _count(rec, "rejected") >= 3, proc)  # ... and finished the registration
        assert _count(rec, "timeouts") == 1 and len(rec.on(POSE)) == 2
        assert rec.count("accepted") == 0  # the pair outputs saw no pair (no target cloud was sent)
        assert proc.alive(), proc.log()[-3000:]


def test_odometry_mode_relocalises_the_newest_scan_on_the_keyframe(fragments, tmp_path):
    # a tracking floor of 1 refuses every local-map step, so the first scan stays the keyframe and the second
    # scan is the one the odometry lost; the RGB-D weights, as the auto profile picks for these fragments in pair mode
    proc = NodeProcess({"mode": "odometry", "profile": "rgbd", "odometry.min_tracking_fitness": 1.0,
                        "odometry.relocalize_after": 0}, log_path=tmp_path / "node.log")
    with proc, ClientSession("test_relocalize_odometry_client") as session:
        session.wait_for_node(proc)
        rec = Recorder(session.node, {POSE: PoseWithCovarianceStamped, "/registrar/odometry": Odometry,
                                      DIAGNOSTICS: DiagnosticArray})
        scans = _sweep_publisher(session, rec, "/points", proc)
        scans.publish(cloud_msg(fragments["reference"], 10 * SEC, "cam"))
        _wait_for(session, rec, lambda: len(rec.on("/registrar/odometry")) >= 1, proc)
        answer = _relocalize(session)
        assert not answer.success and answer.message.startswith("invalid: the newest sweep"), answer.message

        scans.publish(cloud_msg(fragments["sweep"], 11 * SEC, "cam"))
        _wait_for(session, rec, lambda: len(rec.on("/registrar/odometry")) >= 2, proc)
        assert rec.on("/registrar/odometry")[1].header.frame_id == "odom"
        answer = _relocalize(session)
        assert answer.success, answer.message
        assert answer.message.startswith(f"accepted: pose of cam in odom at stamp {11 * SEC}: "), answer.message
        _wait_for(session, rec, lambda: rec.on(POSE), proc)
        msg = rec.on(POSE)[0]
        assert (msg.header.frame_id, stamp_to_ns(msg.header.stamp)) == ("odom", 11 * SEC)
        # odom = the first scan's sensor frame (frames.base empty), so the pose is the pair's ground truth
        assert _within_ground_truth(pose_from_msg(msg.pose.pose), fragments["pose"])
        assert proc.alive(), proc.log()[-3000:]


def test_relocalisations_wait_in_their_own_lane_ahead_of_the_stream():
    """The worker's queue: a relocalisation is taken before pending stream jobs, is not dropped by newer stream jobs
    nor cleared by a reset, and the oldest one is handed back when more than its lane holds arrive."""
    from regtr_ros.registrar_node import LatestSlot

    slot = LatestSlot(depth=2, urgent_depth=2)
    assert slot.put("scan1") is None and slot.put("reloc1", urgent=True) is None
    assert slot.put("scan2") is None and slot.put("scan3") == "scan1"  # the stream: newest wins
    assert slot.put("reloc2", urgent=True) is None and slot.put("reloc3", urgent=True) == "reloc1"
    assert len(slot) == 4 and slot.clear()  # a reset clears the stream's jobs only
    assert [slot.take(0.0) for _ in range(3)] == ["reloc2", "reloc3", None]
