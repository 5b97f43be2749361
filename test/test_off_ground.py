"""The points off the ground (regtr_core.inference.off_ground) and the search's score by their fit
(refine.polish_best's ``scored``): on a sweep-like scene, two discs of ground around each sensor and one wall, the fit
of all points prefers laying the sensors onto each other, the fit of the points off the ground the true pose."""
from __future__ import annotations

import numpy as np
import pytest

from regtr_core.inference.off_ground import HEIGHT_VOXELS, MIN_POINTS, off_ground_mask, off_ground_points
from regtr_core.inference.refine import RefineResult, polish_best, run_score

VOXEL = 0.25
GROUND_Z = -1.7


def ground_disc(radius: float, slope: float = 0.0) -> np.ndarray:
    """(N, 3) a square grid of VOXEL spacing within ``radius`` of the origin at GROUND_Z, rising ``slope`` along x."""
    axis = np.arange(-radius, radius + 1e-9, VOXEL)
    xy = np.stack(np.meshgrid(axis, axis), -1).reshape(-1, 2)
    xy = xy[np.linalg.norm(xy, axis=1) <= radius]
    return np.column_stack([xy, GROUND_Z + slope * xy[:, 0]])


def wall(x: float) -> np.ndarray:
    """(K, 3) a 2 m wide wall in the plane x = ``x``, from 0.7 m above the ground up to 1 m above the sensor."""
    y, z = np.meshgrid(np.arange(-1.0, 1.0 + 1e-9, VOXEL), np.arange(GROUND_Z + 0.7, 1.0 + 1e-9, VOXEL))
    return np.column_stack([np.full(y.size, x), y.ravel(), z.ravel()])


def test_ground_stays_ground_on_a_slope_and_structure_stands_off_it():
    ground = ground_disc(10.0, slope=0.05)  # 5 %: 0.2 m across a 4-voxel column, under the 0.5-voxel height
    structure = wall(5.0)
    mask = off_ground_mask(np.concatenate([ground, structure]), VOXEL)
    assert not mask[:len(ground)].any()
    assert mask[len(ground):].all()
    # a point just above its column's ground is still ground; one clearly above is not
    near = np.array([[0.1, 0.1, GROUND_Z], [0.2, 0.2, GROUND_Z + 0.9 * HEIGHT_VOXELS * VOXEL],
                     [0.3, 0.1, GROUND_Z + 2.0 * HEIGHT_VOXELS * VOXEL]])
    assert off_ground_mask(near, VOXEL).tolist() == [False, False, True]


def test_too_little_structure_scores_by_all_points_and_bad_voxels_are_refused():
    ground = ground_disc(5.0)
    assert off_ground_points(ground, VOXEL) is None
    few = np.concatenate([ground, wall(3.0)[:MIN_POINTS - 1]])
    assert off_ground_points(few, VOXEL) is None
    enough = np.concatenate([ground, wall(3.0)[:MIN_POINTS]])
    assert off_ground_points(enough, VOXEL).tolist() == list(range(len(ground), len(enough)))
    assert off_ground_mask(np.zeros((0, 3)), VOXEL).shape == (0,)
    with pytest.raises(ValueError, match="voxel must be positive"):
        off_ground_mask(ground, 0.0)


def test_the_search_score_by_the_points_off_the_ground_finds_the_pose_the_ground_hides():
    """Each sensor sees the ground within 10 m of itself and one wall; the target sensor stands 6 m ahead, so the
    wall at x = 5 in the source frame is at x = -1 in the target's. Laid onto each other (identity) the ground discs
    coincide and explain 98 % of the source; the true pose explains the wall and only 60 % of the ground."""
    src = np.concatenate([ground_disc(10.0), wall(5.0)])
    tgt = np.concatenate([ground_disc(10.0), wall(-1.0)])
    true = np.eye(4)
    true[0, 3] = -6.0
    seeds = [np.eye(4), true]
    best_all, fit_all = polish_best(src, tgt, seeds, 0.5, 0.3, 5)
    scored = off_ground_points(src, VOXEL)
    best_off, fit_off = polish_best(src, tgt, seeds, 0.5, 0.3, 5, scored=scored)
    assert best_all == 0 and best_off == 1
    assert np.allclose(fit_off.pose[:3, 3], [-6.0, 0.0, 0.0], atol=0.05)
    # the evidence the rule judges stays the fit of all points; the margin is the off-ground score's
    _, alone = polish_best(src, tgt, [true], 0.5, 0.3, 5)
    assert abs(fit_off.fitness - alone.fitness) < 1e-9 and fit_off.fitness < 0.7 < fit_all.fitness
    assert fit_off.rival_margin > 0.9 and fit_all.rival_margin < 0.5


def test_run_score_counts_the_scored_fit_and_never_scores_an_empty_run():
    fit = RefineResult(pose=np.eye(4), accepted=True, fitness_before=0.1, fitness_after=0.8)
    assert run_score(fit, None) == pytest.approx(0.8)
    assert run_score(fit, lambda pose: 0.1, lambda pose: 0.5) == pytest.approx(0.4)
    empty = RefineResult(pose=np.eye(4), accepted=False, fitness_before=0.0, fitness_after=0.0)
    assert run_score(empty, None, lambda pose: pytest.fail("an empty run is not scored")) == -np.inf
