"""The node under hostile input over real DDS: >= 1,000 malformed messages interleaved with valid pairs
(node survives, every valid pair answered correctly), and overload at ~5x the processing rate
(bounded queue, drops counted, bounded latency and RSS)."""
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(900)  # DDS tests end by themselves; this is a backstop
psutil = pytest.importorskip("psutil")

from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from regtr_ros.fuzz import publish_hostile  # noqa: E402
from regtr_ros.live import ClientSession, NodeProcess, Recorder, cloud_msg, output_topics  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402

SEC = 1_000_000_000
ANSWER_TIMEOUT = 90.0
HOSTILE_PER_ROUND = 260
ROUNDS = 4
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # every hostile message arrives


@pytest.fixture(scope="module")
def clouds(shared_dir):
    z = np.load(shared_dir / "conformance" / "expected" / "modelnet_pair0_seed1234.npz")
    return z["src_xyz"], z["tgt_xyz"]


@pytest.fixture(scope="module")
def node(conformance_weights, tmp_path_factory):
    params = {"checkpoint": str(conformance_weights("modelnet")), "config": "modelnet", "device": "cpu",
              "num_threads": 1, "acceptance.min_confidence": 0.0, "acceptance.min_inlier_keypoints": 0}
    proc = NodeProcess(params, node_name="registrar_fuzz", log_path=tmp_path_factory.mktemp("fuzz") / "node.log")
    with proc, ClientSession("fuzz_client") as session:
        session.wait_for_node(proc)
        rec = Recorder(session.node, output_topics("pair", "registrar_fuzz"))
        pubs = [session.node.create_publisher(PointCloud2, t, RELIABLE) for t in ("/source/points", "/target/points")]
        session.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 20.0)
        yield proc, session, rec, pubs


def _answer(rec, stamp):
    return [m for m in rec.on("/registrar_fuzz/transform") if stamp_to_ns(m.header.stamp) == stamp]


def test_hostile_messages_interleaved(node, clouds, conformance_weights):
    from regtr_core import Registrar

    proc, session, rec, pubs = node
    src, tgt = clouds
    registrar = Registrar.from_checkpoint(conformance_weights("modelnet"), config="modelnet")
    rng = np.random.default_rng(7)
    sent, valid = 0, []
    for k in range(ROUNDS):
        kinds = publish_hostile(pubs, rng, HOSTILE_PER_ROUND, (1000 + k * 10 * HOSTILE_PER_ROUND) * SEC,
                                pause=lambda: session.spin_until(lambda: False, 0.02), burst=10)
        sent += sum(kinds.values())
        rot = Rotation.from_euler("z", 20 * k, degrees=True).as_matrix().astype(np.float32)
        pair = (src, tgt @ rot.T)
        stamp = (100000 + k) * SEC  # newer than every hostile stamp: the sync evicts oldest first
        pubs[0].publish(cloud_msg(pair[0], stamp, "src"))
        pubs[1].publish(cloud_msg(pair[1], stamp, "tgt"))
        assert session.spin_until(lambda: _answer(rec, stamp) or not proc.alive(), ANSWER_TIMEOUT)
        assert proc.alive(), proc.log()[-3000:]
        assert _answer(rec, stamp), f"valid pair {k} not answered:\n{proc.log()[-3000:]}"
        valid.append((stamp, pair))
    assert sent >= 1000
    for stamp, (s, t) in valid:
        msg = _answer(rec, stamp)[0]
        assert msg.header.frame_id == "tgt" and msg.child_frame_id == "src"
        np.testing.assert_allclose(pose_from_msg(msg.transform), registrar.register(s, t).pose, atol=2e-4)
    def received():
        return rec.count("received_source", "registrar_fuzz") + rec.count("received_target", "registrar_fuzz")
    assert session.spin_until(lambda: received() >= 1000 + 2 * ROUNDS, 10.0), rec.diagnostics("registrar_fuzz")
    assert rec.count("bad_messages", "registrar_fuzz") >= 0.6 * sent
    assert proc.alive()


def test_overload_bounded(node, clouds):
    proc, session, rec, pubs = node
    src, tgt = clouds
    rss = psutil.Process(proc.proc.pid)
    session.spin_until(lambda: float(rec.diagnostics("registrar_fuzz").get("timing_ms/mean/total", 0)) > 0, 10)
    per_pair_s = float(rec.diagnostics("registrar_fuzz")["timing_ms/mean/total"]) / 1e3
    period = per_pair_s / 5.0
    assert session.call(Trigger, "/registrar_fuzz/reset", Trigger.Request()).success  # start from idle
    session.spin_until(lambda: False, 2 * per_pair_s + 1.0)
    drops0, processed0 = rec.count("queue_drops", "registrar_fuzz"), rec.count("processed", "registrar_fuzz")
    rss_start = rss.memory_info().rss
    depths, sent, t_end = [], 0, time.monotonic() + max(8.0, 6 * per_pair_s)
    while time.monotonic() < t_end:
        stamp = (20000 + sent) * SEC
        pubs[0].publish(cloud_msg(src, stamp, "src"))
        pubs[1].publish(cloud_msg(tgt, stamp, "tgt"))
        sent += 1
        session.spin_until(lambda: False, period)
        depths.append(int(rec.diagnostics("registrar_fuzz").get("queue_depth", 0)))
    session.spin_until(lambda: False, 3 * per_pair_s + 1.0)
    diag = rec.diagnostics("registrar_fuzz")
    processed = rec.count("processed", "registrar_fuzz") - processed0
    drops = rec.count("queue_drops", "registrar_fuzz") - drops0
    assert proc.alive()
    assert max(depths) <= 1
    assert drops > 0 and processed < sent
    assert processed + drops <= sent
    assert float(diag["timing_ms/last/latency"]) < 1e3 * (3 * per_pair_s + 1.0)
    assert rss.memory_info().rss - rss_start < 200 * 2 ** 20
