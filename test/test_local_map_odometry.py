"""Local-map odometry (regtr_core.inference.local_map, regtr_core.inference.tracking, Pipeline with odometry_method local_map):
the voxel map, accuracy on the real KITTI pairs, the acceptance rule, rejected steps and the base frame."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from regtr_core.inference.local_map import VoxelMap, cell_labels
from regtr_core.inference.odometry import OdometryState, in_base_frame, relative_motion
from regtr_core.inference.tracking import LocalMapTracker, auto_voxel
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import ACCEPTED, INITIAL, INVALID, REJECTED, Cloud

SEC = 1_000_000_000
PERIOD = 100_000_000


def test_cell_labels_are_fixed_to_the_odom_grid():
    pts = np.array([[0.1, 0.2, 0.3], [0.4, 0.4, 0.4], [-0.1, 0.2, 0.3], [1e5, -1e5, 3.0]])
    labels = cell_labels(pts, 0.5)
    assert labels[0] == labels[1] and labels[0] != labels[2] and len(set(labels.tolist())) == 3
    # the same point gets the same label whatever else is in the array
    assert cell_labels(pts[2:3], 0.5)[0] == labels[2]


def test_voxel_map_keeps_the_oldest_point_per_cell_and_crops_by_range():
    vmap = VoxelMap(cell=1.0, max_range=10.0)
    first = np.array([[0.2, 0.2, 0.2], [5.5, 0.5, 0.5]])
    normals = np.tile([0.0, 0.0, 1.0], (2, 1))
    assert vmap.add(first, normals, np.zeros(3)) == 2
    again = np.array([[0.8, 0.8, 0.8], [2.5, 0.5, 0.5], [2.6, 0.6, 0.6]])  # one old cell, one new cell twice
    assert vmap.add(again, np.tile([1.0, 0.0, 0.0], (3, 1)), np.zeros(3)) == 1
    assert len(vmap) == 3
    np.testing.assert_array_equal(vmap.points[0], first[0])  # the oldest point stays
    vmap.add(np.zeros((0, 3)), np.zeros((0, 3)), np.array([14.0, 0.0, 0.0]))  # sensor moved: far points go
    np.testing.assert_array_equal(vmap.points, first[1:])  # 8.5 from the sensor; 2.5 and 0.2 are > 10 away
    with pytest.raises(ValueError):
        VoxelMap(0.0, 1.0)


def test_auto_voxel_follows_range_and_spacing():
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(100000, 3))
    shell = dirs / np.linalg.norm(dirs, axis=1, keepdims=True) * 50.0
    assert auto_voxel(shell) == pytest.approx(1.0, rel=0.05)  # 99th-percentile range 50 / 50
    sparse = shell[:50]
    assert auto_voxel(sparse) > 2.0  # a few points far apart: the spacing decides


@pytest.fixture(scope="module")
def kitti_pairs(shared_dir):
    from msg_tools.real_sweeps import kitti00_pairs

    if not (shared_dir / "data" / "kitti00_sample").is_dir():
        pytest.skip("../shared/data/kitti00_sample is not available")
    return kitti00_pairs(shared_dir)


def test_tracker_reaches_kiss_icp_accuracy_on_real_kitti_pairs(kitti_pairs):
    """Issue 14's targets on the two consecutive real KITTI pairs: RTE <= 3 cm and RRE <= 0.1 deg
    (KITTI's ground truth itself is ICP-consistent to 7 / 17 mm there), from an identity guess."""
    assert [name for name, _, _ in kitti_pairs] == ["kitti00_94_95", "kitti00_198_199"]
    for name, (target, source), (pose_t, pose_s) in kitti_pairs:
        tracker = LocalMapTracker()
        tracker.integrate(tracker.downsample(target), np.eye(4))
        result = tracker.align(tracker.downsample(source), np.eye(4))
        trans, rot = relative_motion(np.linalg.inv(np.linalg.inv(pose_t) @ pose_s) @ result.pose)
        assert trans <= 0.03 and rot <= 0.1, (name, trans, rot)
        assert result.fitness >= 0.9 and np.all(np.isfinite(result.covariance))
        assert np.all(np.sqrt(np.diag(result.covariance)[:3]) < 0.05)  # cm-level position uncertainty


def _bundled_pipeline(**overrides):
    from regtr_core import Registrar

    return Pipeline(Registrar.default(profile="lidar"), PipelineConfig(**overrides))


def test_pipeline_accepts_real_steps_and_refuses_a_jump_to_another_place(kitti_pairs):
    """94 -> 95 is accepted (tracked from identity: no velocity yet); 198 next is 100+ m away with no
    overlap the map can explain: rejected, the odometry predicts with an inflated covariance and the map is
    not polluted, so 199 is still judged against the map of 94-95 (rejected as well, not chained)."""
    (_, (s94, s95), (p94, p95)), (_, (s198, s199), _) = kitti_pairs
    pipe = _bundled_pipeline()
    records = [pipe.odometry_step(Cloud(xyz, SEC + k * PERIOD, "velodyne")) for k, xyz in enumerate((s94, s95))]
    assert [r.status for r in records] == [INITIAL, ACCEPTED]
    assert records[1].pose_source == "local_map" and records[1].result is None  # the network was not needed
    trans, rot = relative_motion(np.linalg.inv(np.linalg.inv(p94) @ p95) @ records[1].odometry.pose)
    assert trans <= 0.03 and rot <= 0.1
    map_size = len(pipe.tracker.map)
    jump = pipe.odometry_step(Cloud(s198, SEC + 2 * PERIOD, "velodyne"))
    assert jump.status == REJECTED and "fitness" in jump.reason and jump.odometry.status == "predicted"
    assert len(pipe.tracker.map) == map_size
    assert np.all(np.diag(jump.odometry.covariance) > np.diag(records[1].odometry.covariance))
    # the prediction continues the measured motion: one more step of ~0.47 m
    step, _ = relative_motion(np.linalg.inv(records[1].odometry.pose) @ jump.odometry.pose)
    assert step == pytest.approx(relative_motion(records[1].odometry.pose)[0], rel=0.05)


def test_pipeline_rejects_invalid_scans_without_touching_the_state(kitti_pairs):
    (_, (s94, s95), _), _ = kitti_pairs
    pipe = _bundled_pipeline()
    assert pipe.odometry_step(Cloud(s94, SEC, "velodyne")).status == INITIAL
    for bad in (np.zeros((0, 3), np.float32), np.full((500, 3), np.nan, np.float32)):
        assert pipe.odometry_step(Cloud(bad, SEC + PERIOD, "velodyne")).status == INVALID
    assert pipe.odometry_step(Cloud(s95, SEC, "velodyne")).status == INVALID  # duplicated stamp
    second = pipe.odometry_step(Cloud(s95, SEC + PERIOD, "velodyne"))
    assert second.status == ACCEPTED and second.odometry.status == "chained"


def test_tracking_config_is_validated():
    for bad in ({"odometry_method": "teleport"}, {"tracking_voxel_size": -1.0}, {"min_tracking_fitness": 1.5}):
        with pytest.raises(ValueError):
            PipelineConfig(**bad)
    assert PipelineConfig().odometry_method == "local_map" and PipelineConfig().odometry_fallback == "constant_velocity"


def test_in_base_frame_moves_pose_twist_and_covariance():
    """T_odom_base = T_bs T_s0_s T_bs^-1: a sensor 1 m ahead of the base, yawed 90 deg; the robot turns
    in place by 30 deg, so the sensor swings on a circle while the base stays put."""
    base_to_sensor = np.eye(4)
    base_to_sensor[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    base_to_sensor[:3, 3] = [1.0, 0.0, 0.5]
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    sensor_motion = np.linalg.inv(base_to_sensor) @ turn @ base_to_sensor  # what the sensor odometry sees
    twist = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    cov = np.diag([1e-4] * 3 + [1e-6] * 3)
    state = in_base_frame(OdometryState(7, sensor_motion, twist, "chained", True, cov), base_to_sensor)
    np.testing.assert_allclose(state.pose, turn, atol=1e-12)
    # a sensor spinning about its own z: the base spins about a parallel axis through the sensor, so its
    # origin moves with p x omega (adjoint of T_bs)
    np.testing.assert_allclose(state.twist[3:], [0.0, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(state.twist[:3], np.cross(base_to_sensor[:3, 3], [0.0, 0.0, 0.5]), atol=1e-12)
    assert state.covariance.shape == (6, 6) and np.allclose(state.covariance, state.covariance.T)
    assert state.stamp_ns == 7 and state.status == "chained"


def test_fitness_gate_is_relative_to_recent_steps_with_a_floor():
    from regtr_core.inference.tracking import FitnessGate

    gate = FitnessGate(floor=0.5, ratio=0.85, window=3, min_history=2)
    assert gate.threshold == 0.5 and gate.accepts(0.55) and not gate.accepts(0.45)
    gate.record(0.95)
    assert gate.threshold == 0.5  # one step is too little history
    for value in (0.96, 0.94):
        gate.record(value)
    assert gate.threshold == pytest.approx(0.85 * 0.95) and not gate.accepts(0.75)  # an HDL-64 stream
    assert gate.relaxed_threshold(0.9) == pytest.approx(0.9 * 0.85 * 0.95)  # the jump recovery's, below the gate
    for value in (0.6, 0.6, 0.6):  # a sparser sensor: the median follows, the floor stays
        gate.record(value)
    assert gate.threshold == pytest.approx(0.51) and gate.accepts(0.55)
    gate.reset()
    assert gate.threshold == 0.5 and gate.relaxed_threshold(0.9) == 0.5  # the floor is never relaxed
    for bad in ({"floor": 1.5}, {"min_history": 0}, {"window": 3, "min_history": 4}):
        with pytest.raises(ValueError):
            FitnessGate(**bad)
