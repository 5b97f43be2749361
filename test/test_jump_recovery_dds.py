"""The odometry node over real DDS recovers from an unannounced 10 m jump in the raw KITTI-360 stream with its
default parameters, fed the way a driver feeds it: a separate process (``test/cloud_stream_publisher.py``)
publishes the real 1.4 MB sweeps best effort at a fixed rate, with a block of sweeps left out and the stamps going
on. The pose after the jump is the full stream's, and the diagnostics count the global recovery. The in-process
cases are in test_jump_recovery.py."""
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.timeout(900)  # ends by itself; backstop

from regtr_core.evaluation.jump_streams import (JumpCase, full_stream, jump_stream, resume_for_jump,  # noqa: E402
                                                run_stream)
from regtr_ros.live import ClientSession, NodeProcess, Recorder, output_topics, profile_env  # noqa: E402
from regtr_ros.messages import pose_from_msg, stamp_to_ns  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cloud_stream_publisher import SEC, publisher_process, summary  # noqa: E402

NODE = "registrar_jump"
LAST, AFTER = 5, 3
RATE = 0.5  # Hz: slower than a driver, so that the node's ~3 s recovery does not back the queue up on 2 cores
FIRST_STAMP_S = 1000  # the publisher's default


@pytest.fixture(scope="module")
def sweeps(shared_dir):
    from msg_tools.real_sweeps import kitti360_sweeps

    if not (shared_dir / "data" / "kitti360_sweeps").is_dir():
        pytest.skip("../shared/data/kitti360_sweeps is not available")
    return kitti360_sweeps(shared_dir, 20)


def test_node_recovers_from_a_jump_in_a_best_effort_stream(sweeps, shared_dir, tmp_path):
    from regtr_core import Registrar
    from regtr_core.inference.pipeline import Pipeline
    from regtr_core.inference.pipeline_config import PipelineConfig

    pipe = Pipeline(Registrar.default(profile="lidar"), PipelineConfig())  # the node: lidar in odometry mode
    reference = [r.odometry.pose for r in run_stream(pipe.odometry_step, full_stream(sweeps))]
    positions = np.array([pose[:3, 3] for pose in reference])
    items = jump_stream(sweeps, JumpCase("10 m", LAST, resume_for_jump(positions, LAST, 10.0), AFTER))
    indices = [item.index for item in items]
    last_stamp = FIRST_STAMP_S * SEC + round((len(indices) - 1) * SEC / RATE)
    with NodeProcess({"mode": "odometry"}, NODE, log_path=tmp_path / "node.log", env=profile_env(False)) as proc, \
            ClientSession("jump_client") as s:
        s.wait_for_node(proc)
        rec = Recorder(s.node, output_topics("odometry", NODE))
        publisher = publisher_process(shared_dir, "best_effort", "xyz", ["/points"], len(indices), RATE,
                                      profile_env(True), indices)
        try:
            assert s.spin_until(lambda: publisher.poll() is not None, 120.0), "publisher did not finish"
            sent = summary(publisher)
            assert s.spin_until(lambda: any(stamp_to_ns(m.header.stamp) == last_stamp
                                            for m in rec.on(f"/{NODE}/odometry")) or not proc.alive(), 120.0)
        finally:
            if publisher.poll() is None:
                publisher.kill()
        assert proc.alive(), proc.log()[-3000:]
        s.spin_until(lambda: False, 1.0)
        diag = rec.diagnostics(NODE)
        odometry = {stamp_to_ns(m.header.stamp): pose_from_msg(m.pose.pose) for m in rec.on(f"/{NODE}/odometry")}
    assert sent["sent"] == len(indices) and sent["bytes"] > 1_000_000  # real-size sweeps
    assert int(diag.get("count/pose_source/global+local_map", 0)) >= 1 and int(diag["count/errors"]) == 0
    assert np.linalg.norm(odometry[last_stamp][:3, 3] - reference[indices[-1]][:3, 3]) < 0.2
    assert diag["last/odometry_status"] == "chained"
