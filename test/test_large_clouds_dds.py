"""Sensor-size clouds from another process reach the node with its defaults (docs/NODE.md, "Large clouds
over DDS"): a driver stand-in (``test/cloud_stream_publisher.py``, a separate process) publishes 100 real
KITTI-360 sweeps at 10 Hz, 1.4 MB (x y z) and 3.9 MB (a driver's 32-byte points) each.

* a reliable publisher with Fast DDS's default transports: >= 99 % received (the node's ``auto`` input
  subscribes reliable);
* a best-effort publisher (what drivers use) with the shipped ``regtr_ros/config/fastdds.xml``: >= 99 %;
* a best-effort publisher without it, whose clouds DDS loses: the node warns (log and ``/diagnostics``).

Every received scan is processed or counted as a queue drop. The node runs with no parameters but the mode,
without the profile (what ``ros2 run regtr_ros registrar`` gets)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(900)

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402

from regtr_ros.live import ClientSession, NodeProcess, Recorder, output_topics, profile_env  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cloud_stream_publisher import publisher_process, summary  # noqa: E402

COUNT, RATE = 100, 10.0
CASES = [("reliable", False), ("best_effort", True)]  # (publisher reliability, the shipped profile)
CASE_IDS = ["reliable-default-transports", "best-effort-profile"]


@pytest.fixture(scope="module")
def kitti360(shared_dir):
    if not (shared_dir / "data" / "kitti360_sweeps").is_dir():
        pytest.skip("../shared/data/kitti360_sweeps is not available")
    return shared_dir


def publish(shared: Path, reliability: str, layout: str, profile: bool, topics: list[str],
            count: int = COUNT) -> subprocess.Popen:
    return publisher_process(shared, reliability, layout, topics, count, RATE, profile_env(profile))


class NodeUnderTest:
    """The node process with its defaults (and ``mode``), and a client session recording its outputs."""

    def __init__(self, proc: NodeProcess, session: ClientSession, name: str, mode: str) -> None:
        self.proc, self.session, self.name = proc, session, name
        self.rec = Recorder(session.node, output_topics(mode, name))

    def counts(self) -> dict[str, int]:
        return self.session.settled_counts(self.rec, self.name)

    def diagnostics(self) -> dict[str, str]:
        return self.rec.diagnostics(self.name)

    def stream(self, publisher: subprocess.Popen, timeout: float = 120.0) -> tuple[dict, set[str]]:
        """Spin while ``publisher`` runs; its summary, and the input subscriptions the node reported meanwhile
        (``<topic>: <reliability>``)."""
        seen = set()

        def finished() -> bool:
            seen.update(f"{k[len('input'):-len('/subscription')]}: {v}" for k, v in self.diagnostics().items()
                        if k.startswith("input/") and k.endswith("/subscription"))
            return publisher.poll() is not None
        assert self.session.spin_until(finished, timeout), "publisher did not finish"
        assert self.proc.alive(), self.proc.log()[-3000:]
        return summary(publisher), seen


def node_under_test(mode: str, name: str, tmp_path_factory: pytest.TempPathFactory):
    proc = NodeProcess({"mode": mode}, name, log_path=tmp_path_factory.mktemp(name) / "node.log",
                       env=profile_env(False))  # what `ros2 run regtr_ros registrar` gets
    with proc, ClientSession(f"{name}_client") as session:
        session.wait_for_node(proc)
        yield NodeUnderTest(proc, session, name, mode)


@pytest.fixture(scope="module")
def odometry_node(kitti360, tmp_path_factory):
    yield from node_under_test("odometry", "registrar_large", tmp_path_factory)


@pytest.fixture(scope="module")
def pair_node(kitti360, tmp_path_factory):
    yield from node_under_test("pair", "registrar_large_pair", tmp_path_factory)


def delta(after: dict[str, int], before: dict[str, int], key: str) -> int:
    return after.get(key, 0) - before.get(key, 0)


# in this order on one node: each reliable publisher follows a best-effort one (the node re-subscribes)
ODOMETRY_CASES = [("best_effort", True, "xyz"), ("reliable", False, "xyz"),
                  ("best_effort", True, "lidar32"), ("reliable", False, "lidar32")]
ODOMETRY_IDS = ["best-effort-profile-1.4MB", "reliable-default-transports-1.4MB",
                "best-effort-profile-3.9MB", "reliable-default-transports-3.9MB"]


@pytest.mark.parametrize("reliability,profile,layout", ODOMETRY_CASES, ids=ODOMETRY_IDS)
def test_odometry_node_receives_sensor_size_clouds(odometry_node, kitti360, reliability, profile, layout):
    before = odometry_node.counts()
    sent, subscribed = odometry_node.stream(publish(kitti360, reliability, layout, profile, ["/points"]))
    after = odometry_node.counts()
    assert sent["bytes"] > (3_800_000 if layout == "lidar32" else 1_400_000)  # mean message size
    received = delta(after, before, "received_points")
    assert received >= 0.99 * COUNT, (received, odometry_node.diagnostics())
    assert delta(after, before, "bad_messages") == 0
    assert delta(after, before, "processed") + delta(after, before, "queue_drops") == received
    assert f"/points: {reliability}" in subscribed
    assert odometry_node.diagnostics()["input/points/subscription"] == "none"  # the publisher has left


def test_odometry_node_warns_when_a_best_effort_publishers_clouds_are_lost(odometry_node, kitti360):
    publisher = publish(kitti360, "best_effort", "lidar32", False, ["/points"], count=80)
    warnings = []

    def warned() -> bool:
        for msg in odometry_node.rec.on("/diagnostics"):
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if status.name.startswith(f"{odometry_node.name}:") and values.get("input/points/warning"):
                    warnings.append((status.level, status.message, values))
        return bool(warnings)
    assert odometry_node.session.spin_until(warned, 60.0), odometry_node.diagnostics()
    odometry_node.stream(publisher)
    level, message, values = warnings[0]
    assert level == DiagnosticStatus.WARN
    assert "/points" in message and "FASTRTPS_DEFAULT_PROFILES_FILE" in message
    assert values["input/points/matched"] == "1" and values["input/points/publisher_reliability"] == "best_effort"
    assert values["input/points/seconds_since_message"]
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" in odometry_node.proc.log()  # logged too (rate: test_inputs.py)


@pytest.mark.parametrize("reliability,profile", CASES, ids=CASE_IDS)
def test_pair_node_receives_sensor_size_pairs(pair_node, kitti360, reliability, profile):
    before = pair_node.counts()
    _, subscribed = pair_node.stream(publish(kitti360, reliability, "xyz", profile,
                                             ["/source/points", "/target/points"]))
    after = pair_node.counts()
    for side in ("source", "target"):
        assert delta(after, before, f"received_{side}") >= 0.99 * COUNT, pair_node.diagnostics()
        assert f"/{side}/points: {reliability}" in subscribed
    assert delta(after, before, "bad_messages") == 0
    pairs = min(delta(after, before, "received_source"), delta(after, before, "received_target"))
    assert delta(after, before, "processed") + delta(after, before, "queue_drops") >= pairs - 1
