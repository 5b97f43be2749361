"""Jump recovery of the default odometry (``Pipeline.odometry_step``) on the real KITTI-360 stream: a block of
sweeps removed with the stamps going on (a 10 m jump the motion model does not expect), the sweeps after it
turned by 90 deg (a kidnap-like change of heading), and an unrelated scan inserted, which must be refused (predicted
and flagged, never a wrong relocalisation). The reference is the odometry of the full stream; docs/ODOMETRY.md,
"Jump recovery"."""
import numpy as np
import pytest

from regtr_core.evaluation.metrics import yaw_pose

from regtr_core.evaluation.jump_streams import (JumpCase, expected_pose, full_stream, jump_stream, resume_for_jump,
                                                run_stream, score)

pytestmark = pytest.mark.timeout(600)  # ends by itself (~1 min); backstop
LAST = 5  # the last sweep before the jump: the tracker has a few steps of history


def test_jump_stream_turns_the_later_sweeps_and_expects_the_turned_pose():
    sweeps = [np.full((4, 3), k, np.float32) + np.eye(4, 3, dtype=np.float32) for k in range(8)]
    reference = [np.eye(4) for _ in range(8)]
    for k, pose in enumerate(reference):
        pose[0, 3] = 1.5 * k  # 1.5 m per sweep along x
    positions = np.array([pose[:3, 3] for pose in reference])
    assert resume_for_jump(positions, 1, 4.6) == 4  # sweep 4 is 4.5 m on from sweep 1, sweep 5 6 m
    case = JumpCase("", 1, 4, 2, yaw_deg=90.0)
    items = jump_stream(sweeps, case)
    assert [(i.index, i.after_jump) for i in items] == [(0, False), (1, False), (4, True), (5, True)]
    np.testing.assert_allclose(items[2].xyz, sweeps[4] @ yaw_pose(90.0)[:3, :3].T, atol=1e-6)
    # the turned sweep's points seen from the expected pose land where the reference puts the original points
    pose = expected_pose(reference, 4, case)
    np.testing.assert_allclose(items[2].xyz @ pose[:3, :3].T + pose[:3, 3],
                               sweeps[4] @ reference[4][:3, :3].T + reference[4][:3, 3], atol=1e-5)
    assert len(full_stream(sweeps)) == 8


@pytest.fixture(scope="module")
def kitti(shared_dir):
    from msg_tools.real_sweeps import kitti360_sweeps

    if not (shared_dir / "data" / "kitti360_sweeps").is_dir():
        pytest.skip("../shared/data/kitti360_sweeps is not available")
    return kitti360_sweeps(shared_dir, 31)  # the 20 m case resumes at sweep 27


@pytest.fixture(scope="module")
def registrar():
    from regtr_core import Registrar

    return Registrar.default(profile="lidar")  # the node's profile in odometry mode


@pytest.fixture(scope="module")
def reference(kitti, registrar):
    """Sensor poses (4, 4) of the full stream from the default odometry."""
    from regtr_core.inference.pipeline import Pipeline
    from regtr_core.inference.pipeline_config import PipelineConfig

    records = run_stream(Pipeline(registrar, PipelineConfig()).odometry_step, full_stream(kitti))
    assert all(r.status in ("initial", "accepted") for r in records)
    return [r.odometry.pose for r in records]


def _run(kitti, registrar, case):
    from regtr_core.inference.pipeline import Pipeline
    from regtr_core.inference.pipeline_config import PipelineConfig

    items = jump_stream(kitti, case)
    return items, run_stream(Pipeline(registrar, PipelineConfig()).odometry_step, items)


@pytest.mark.parametrize("metres, yaw_deg", [(10.0, 0.0), (10.0, 90.0), (20.0, 0.0)], ids=["10m", "10m_yaw90", "20m"])
def test_odometry_recovers_from_a_jump_without_an_offset(kitti, registrar, reference, metres, yaw_deg):
    positions = np.array([pose[:3, 3] for pose in reference])
    case = JumpCase("jump", LAST, resume_for_jump(positions, LAST, metres), 4, yaw_deg=yaw_deg)
    items, records = _run(kitti, registrar, case)
    result = score(items, records, reference, case)
    # a real jump (its turn includes the road's: 5 deg over the 20 m)
    assert result.jump_m > metres - 1.5 and abs(result.jump_deg - yaw_deg) < 8.0, result
    assert result.recovered_after is not None and result.recovered_after <= 2, result
    assert result.max_error_m < 0.2 and result.max_error_deg < 1.0, result
    assert result.wrong == 0 and result.restarted_after is None, result
    recovering = records[len(records) - len(result.sources) + result.recovered_after - 1]
    # chained as a jump: no velocity measured from it (the one from before the jump goes on)
    assert recovering.odometry.status == "relocalized" and recovering.odometry.keyframe
    assert records[-1].status == "accepted" and records[-1].odometry.status == "chained"


def test_odometry_refuses_an_unrelated_scan_and_keeps_predicting(shared_dir, kitti, registrar, reference):
    from msg_tools.real_sweeps import lidar_keyframes

    if not (shared_dir / "data" / "lidar_keyframes").is_dir():
        pytest.skip("../shared/data/lidar_keyframes is not available")
    foreign = lidar_keyframes(shared_dir, "new_Riverside02_bag_281")[0][0]  # an Ouster scan of another city
    case = JumpCase("unrelated", LAST, LAST + 1, 3, foreign=foreign)
    items, records = _run(kitti, registrar, case)
    inserted = records[LAST + 1]
    assert inserted.status == "rejected" and inserted.odometry.status == "predicted", inserted.reason
    assert "global" in inserted.timings_ms  # the global recovery ran and found nothing it could trust
    result = score(items, records, reference, case)
    assert result.wrong == 0 and result.flagged == 1, result
    assert result.recovered_after == 1 and result.max_error_m < 0.2, result  # the stream goes on as before


def test_a_pose_along_a_repeating_street_is_refused_as_ambiguous(shared_dir, registrar):
    """Riverside02 (Ouster, a straight street): the keyframe 5 m on from keyframe 9, put 10 m further along the
    street, settles on the map of keyframes 0-9 at a pose about 9 m off whose fitness the gate accepts and that
    tracking no longer moves (as a wrong global registration there would). The recovery's map check refuses it as
    ambiguous, since the right pose fits clearly better, and accepts the right pose."""
    from msg_tools.real_sweeps import lidar_keyframes
    from regtr_core.inference.pipeline import Pipeline
    from regtr_core.inference.pipeline_config import PipelineConfig

    if not (shared_dir / "data" / "lidar_keyframes").is_dir():
        pytest.skip("../shared/data/lidar_keyframes is not available")
    scans = lidar_keyframes(shared_dir, "new_Riverside02_bag_281")[0][:20]
    reference = [r.odometry.pose for r in run_stream(Pipeline(registrar, PipelineConfig()).odometry_step,
                                                     full_stream(scans))]
    later = resume_for_jump(np.array([pose[:3, 3] for pose in reference]), 9, 5.0)
    pipeline = Pipeline(registrar, PipelineConfig())
    run_stream(pipeline.odometry_step, full_stream(scans[:10]))
    odometry = pipeline.frames
    points = odometry.tracker.downsample(scans[later])
    truth = reference[later]
    along = truth.copy()
    along[:3, 3] += 10.0 * truth[:3, 0]  # 10 m further along the sensor's x axis, the street
    wrong = odometry.tracker.align(points, along, wide=True)
    assert np.linalg.norm(wrong.pose[:3, 3] - truth[:3, 3]) > 5.0 and odometry.gate.accepts(wrong.fitness), wrong

    tracked, why = odometry._map_check(points, wrong.pose, "test")
    assert "ambiguous" in why, why
    tracked, why = odometry._map_check(points, truth, "test")
    assert why == "" and np.linalg.norm(tracked.pose[:3, 3] - truth[:3, 3]) < 0.2, why
