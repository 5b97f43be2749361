"""Free-space consistency (regtr_core.inference.free_space): the cube-map range image, and the violation of a correct
and of a wrong pose on clouds seen from their sensors."""
from __future__ import annotations

import numpy as np
import pytest

from regtr_core.inference.free_space import RangeImage, direction_cells, free_space_violation


def room_view(pose_world_sensor: np.ndarray, rng: np.random.Generator, n: int = 6000) -> np.ndarray:
    """(n, 3) points of a 4 x 4 x 3 m box's inner walls seen from a sensor at ``pose_world_sensor`` (sensor
    frame, sensor at the origin): the first wall hit along each of n random rays."""
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    world_dirs = dirs @ pose_world_sensor[:3, :3].T
    origin = pose_world_sensor[:3, 3]
    half = np.array([2.0, 2.0, 1.5])
    with np.errstate(divide="ignore"):
        hits = np.where(world_dirs > 0, (half - origin) / world_dirs, (-half - origin) / world_dirs)
    reach = hits.min(axis=1)
    return (dirs * reach[:, None]).astype(np.float64)


def test_direction_cells_cover_every_direction_once():
    bins = 8
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(20000, 3))
    cells, ranges = direction_cells(dirs * 3.0, bins)
    assert cells.min() >= 0 and cells.max() < 6 * bins * bins
    assert len(np.unique(cells)) == 6 * bins * bins  # no pole, no empty face
    np.testing.assert_allclose(ranges, 3.0 * np.linalg.norm(dirs, axis=1), rtol=1e-12)
    same, _ = direction_cells(dirs * 0.5, bins)
    np.testing.assert_array_equal(same, cells)  # a cell is a direction, not a distance


def test_range_image_keeps_the_nearest_point_per_cell():
    pts = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 1.0], [0.0, 0.0, 3.0], [5.0, 0.0, 0.0]])
    image = RangeImage.of(pts, 4)
    assert len(image.cells) == 2
    assert sorted(image.depth.tolist()) == [1.0, 5.0]
    assert image.violation(np.array([[0.0, 0.0, 0.5]]), 0.1) == 1.0  # in front of the nearest surface
    assert image.violation(np.array([[0.0, 0.0, 2.5]]), 0.1) == 0.0  # behind it: occluded, allowed
    assert image.violation(np.array([[0.0, -4.0, 0.0]]), 0.1) == 0.0  # a cell the sensor saw nothing in


def test_correct_pose_respects_free_space_and_a_wrong_one_does_not():
    """Two views of one box from sensors 0.6 m apart: the true pose leaves (almost) no point in the other's free
    space, the same pose shifted by 1 m along the floor (floor still on floor) puts much of it there."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    world_tgt = np.eye(4)
    world_src = np.eye(4)
    world_src[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.5]).as_matrix()
    world_src[:3, 3] = [0.5, -0.3, 0.1]
    tgt, src = room_view(world_tgt, rng), room_view(world_src, rng)
    true_pose = np.linalg.inv(world_tgt) @ world_src
    assert free_space_violation(src, tgt, true_pose, margin=0.1) < 0.02
    wrong = true_pose.copy()
    wrong[0, 3] -= 1.0
    assert free_space_violation(src, tgt, wrong, margin=0.1) > 0.1


@pytest.mark.parametrize("cloud", [np.zeros((0, 3)), np.zeros((5, 3))])
def test_degenerate_clouds_give_no_violation(cloud):
    """Empty clouds and points at the sensor itself: nothing to contradict, no crash."""
    tgt = np.random.default_rng(2).normal(size=(50, 3))
    assert free_space_violation(cloud, tgt, np.eye(4), 0.1) == 0.0
    assert 0.0 <= free_space_violation(tgt, cloud, np.eye(4), 0.1) <= 1.0


@pytest.mark.parametrize("src,pose,needle", [
    (np.full((5, 3), np.nan), np.eye(4), "src has NaN"),
    (np.zeros((5, 2)), np.eye(4), r"src must have shape \(N, 3\)"),
    (np.ones((5, 3)), np.full((4, 4), np.inf), "pose has NaN"),
    (np.ones((5, 3)), np.eye(3), r"pose must have shape \(4, 4\)")])
def test_bad_input_is_a_clear_error(src, pose, needle):
    with pytest.raises(ValueError, match=needle):
        free_space_violation(src, np.ones((5, 3)), pose, 0.1)


def test_free_space_test_scores_many_poses_like_the_function():
    """The class keeps both range images for a pair and gives each pose the function's value."""
    from regtr_core.inference.free_space import FreeSpaceTest

    rng = np.random.default_rng(3)
    src, tgt = room_view(np.eye(4), rng), room_view(np.eye(4), rng)
    test = FreeSpaceTest(src, tgt, margin=0.1)
    for shift in (0.0, 0.4, 1.0):
        pose = np.eye(4)
        pose[0, 3] = shift
        assert test(pose) == free_space_violation(src, tgt, pose, margin=0.1)
    with pytest.raises(ValueError, match="pose has NaN"):
        test(np.full((4, 4), np.nan))
