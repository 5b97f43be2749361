"""ICP refinement of REGTR poses (regtr_core.inference.refine) and its use by Registrar.register."""
from __future__ import annotations

import numpy as np
import pytest

from scipy.spatial import cKDTree

from regtr_core.evaluation import metrics as m
from regtr_core.inference.refine import (NORMAL_NEIGHBOURS, inlier_fraction, pca_normals, point_to_plane_icp, polish_best,
                               refine_flag, shifted_poses, target_normals)
from regtr_core.inference.registrar import Registrar

from test_baselines import make_pose, room  # shared pose helper and synthetic room (same test folder)


def moved_room(pose: np.ndarray) -> np.ndarray:
    """(N, 3) float32 source cloud that ``pose`` maps onto :func:`room` (the target)."""
    return m.transform_points(m.invert_poses(pose), room()).astype(np.float32)


def test_normals_of_a_plane_are_its_axis():
    pts = room()
    floor = pts[pts[:, 2] == 0.0]
    normals = target_normals(floor)
    assert np.allclose(np.abs(normals[:, 2]), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.abs(normals), np.abs(pca_normals(cKDTree(floor), floor, floor, NORMAL_NEIGHBOURS)),
                               atol=1e-6)  # the same axis as our own PCA


def test_icp_recovers_a_small_offset():
    tgt = room().astype(np.float32)
    gt = make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))
    src = moved_room(gt)
    fit = point_to_plane_icp(src, tgt, np.eye(4), max_distance=0.5, min_distance=0.05, iterations=20)
    assert fit.accepted and fit.fitness_after > fit.fitness_before
    assert np.allclose(fit.pose, gt, atol=1e-4)


def test_icp_keeps_the_initial_pose_when_it_cannot_improve():
    tgt = room()
    far = make_pose((0, 0, 0), (50.0, 0, 0))  # nothing within any gate
    fit = point_to_plane_icp(tgt, tgt, far, max_distance=0.5, min_distance=0.05)
    assert not fit.accepted and np.array_equal(fit.pose, far)
    assert fit.fitness_before == 0.0


def test_icp_on_tiny_clouds_returns_init():
    pts = np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32)
    fit = point_to_plane_icp(pts, pts, np.eye(4), 1.0, 0.1)
    assert not fit.accepted and np.array_equal(fit.pose, np.eye(4))


def test_icp_rejects_bad_distances():
    with pytest.raises(ValueError):
        point_to_plane_icp(room(), room(), np.eye(4), 0.0, 0.1)


def test_inlier_fraction_counts_points_within_distance():
    pts = room()
    tree = cKDTree(pts)
    assert inlier_fraction(tree, pts, np.eye(4), 1e-6) == 1.0
    assert inlier_fraction(tree, pts, make_pose((0, 0, 0), (100.0, 0, 0)), 1.0) == 0.0


def test_polish_best_keeps_the_seed_that_fits_best():
    tgt = room().astype(np.float32)
    gt = make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))
    src = moved_room(gt)
    far = make_pose((0, 0, 0), (50.0, 0, 0))
    best, fit = polish_best(src, tgt, [far, np.eye(4)], max_distance=0.5, min_distance=0.05, iterations=20)
    assert best == 1 and np.allclose(fit.pose, gt, atol=1e-4) and fit.fitness == fit.fitness_after
    assert not fit.seeds_agree  # the far seed's run ended elsewhere
    tie, shared = polish_best(src, tgt, [np.eye(4), np.eye(4)], 0.5, 0.05)
    assert tie == 0 and shared.seeds_agree  # the earlier seed wins ties; one start polished once agrees with itself
    _, single = polish_best(src, tgt, [np.eye(4)], 0.5, 0.05)
    assert not single.seeds_agree
    with pytest.raises(ValueError, match="seed"):
        polish_best(src, tgt, [], 0.5, 0.05)


def room_and_half_copy(shift: float = 50.0) -> np.ndarray:
    """(M, 3) float32 target: :func:`room` and, ``shift`` along x, a copy of its half at x below the median: a
    second, partial fit of the room's source elsewhere."""
    pts = room()
    half = pts[pts[:, 0] < np.median(pts[:, 0])] + np.array([shift, 0.0, 0.0])
    return np.concatenate([pts, half]).astype(np.float32)


def test_polish_best_measures_the_margin_over_poses_found_elsewhere():
    tgt = room_and_half_copy()
    gt = make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))
    src = moved_room(gt)
    copy = make_pose((0, 0, 0), (50.0, 0, 0)) @ gt  # lays the source on the half copy
    _, fit = polish_best(src, tgt, [np.eye(4), copy], max_distance=0.5, min_distance=0.05, iterations=20)
    _, there = polish_best(src, tgt, [copy], 0.5, 0.05, 20)
    assert 0.2 < there.fitness < 0.8 * fit.fitness
    assert fit.rival_margin == pytest.approx(fit.fitness - there.fitness)  # its score less the copy's
    _, alone = polish_best(src, tgt, [np.eye(4), make_pose((0, 0, 0), (0.01, 0, 0))], 0.5, 0.05, 20)
    assert alone.rival_margin == float("inf")  # both runs end at one pose: no rival


def test_a_run_that_explains_nothing_neither_wins_nor_rivals():
    """A seed moved off the target matches nothing and stays put: fitness 0 and nothing to violate, so it scores
    -inf, not 0 above a real fit that the penalty pushes below 0."""
    tgt = room().astype(np.float32)
    gt = make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))
    src = moved_room(gt)
    far = make_pose((0, 0, 0), (50.0, 0, 0))
    best, fit = polish_best(src, tgt, [far, np.eye(4)], 0.5, 0.05, 20, penalty=lambda pose: 2.0)
    assert best == 1 and np.allclose(fit.pose, gt, atol=1e-4) and fit.rival_margin == float("inf")
    first, nothing = polish_best(src, tgt, [far, far @ make_pose((0, 0, 0), (5.0, 0, 0))], 0.5, 0.05, 20)
    assert first == 0 and nothing.fitness == 0.0 and np.array_equal(nothing.pose, far)  # no fit at all: the first seed


def test_polish_best_lists_the_near_ties_within_the_band():
    """With a tie band, the runs that end at rival poses and score within the band of the winner are listed once
    each, best first, with their score less the winner's; without a band, or when the winner leads by more, none."""
    tgt = room_and_half_copy()
    gt = make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))
    src = moved_room(gt)
    copy = make_pose((0, 0, 0), (50.0, 0, 0)) @ gt
    seeds = [copy, np.eye(4), copy @ make_pose((0, 0, 0), (0.001, 0, 0))]  # the copy's pose twice (one polish)
    best, fit = polish_best(src, tgt, seeds, 0.5, 0.05, iterations=20, tie_band=1.0)
    assert best == 1 and 0 < fit.rival_margin < fit.fitness
    assert [index for index, _ in fit.near_ties] == [0]  # the copy's pose once; the winner is not its own tie
    tie = fit.near_ties[0][1]
    assert np.allclose(tie.pose, copy, atol=1e-3) and tie.rival_margin == pytest.approx(-fit.rival_margin)
    assert polish_best(src, tgt, seeds, 0.5, 0.05, iterations=20)[1].near_ties == ()  # no band
    narrow = polish_best(src, tgt, seeds, 0.5, 0.05, iterations=20, tie_band=0.5 * fit.rival_margin)[1]
    assert narrow.near_ties == () and narrow.rival_margin == pytest.approx(fit.rival_margin)


def test_shifted_poses_move_along_each_direction_both_ways():
    pose = make_pose((0, 0, 30), (1.0, 2.0, 0.0))
    moved = shifted_poses(pose, np.eye(3)[:2], [5.0, 10.0])
    offsets = [tuple(np.round(m[:3, 3] - pose[:3, 3], 9)) for m in moved]
    assert offsets == [(-5, 0, 0), (5, 0, 0), (-10, 0, 0), (10, 0, 0), (0, -5, 0), (0, 5, 0), (0, -10, 0), (0, 10, 0)]
    assert all(np.array_equal(m[:3, :3], pose[:3, :3]) for m in moved)


def test_refine_modes_map_to_register_flags():
    assert [refine_flag(mode) for mode in ("auto", "on", "off")] == [None, True, False]
    with pytest.raises(ValueError, match="refine"):
        refine_flag("maybe")


@pytest.fixture(scope="module")
def default_registrar() -> Registrar:
    return Registrar.default(profile="lidar")


def test_bundled_model_refines_by_default_and_can_skip_it(default_registrar):
    assert default_registrar.refinement(None) is not None
    assert default_registrar.refinement(False) is None
    tgt = room().astype(np.float32)
    src = moved_room(make_pose((0, 0, 4.0), (0.1, 0.05, 0.0)))
    refined = default_registrar.register(src, tgt)
    coarse = default_registrar.register(src, tgt, refine=False)
    assert "refine" in refined.timings_ms and "refine" not in coarse.timings_ms
    assert np.array_equal(coarse.pose, coarse.coarse_pose) and not coarse.refined
    assert np.allclose(refined.coarse_pose, coarse.pose)
    if refined.refined:
        assert not np.array_equal(refined.pose, refined.coarse_pose)
    else:
        assert np.array_equal(refined.pose, refined.coarse_pose)


def test_initial_guess_is_refined_next_to_the_network_pose(default_registrar):
    """A good guess (odometry prediction) wins when it explains more of the source; a far-off one
    never replaces the network's pose; without refinement the guess is ignored."""
    tgt = room().astype(np.float32)
    gt = make_pose((0, 0, 4.0), (0.1, 0.05, 0.0))
    src = moved_room(gt)
    plain = default_registrar.register(src, tgt)
    guided = default_registrar.register(src, tgt, initial_guess=gt)
    assert guided.fitness >= plain.fitness and np.isfinite(guided.fitness)
    assert float(m.relative_rotation_error(gt, guided.pose)) < 1.0 and float(m.relative_translation_error(gt, guided.pose)) < 0.05
    if guided.pose_source == "initial_guess":
        assert guided.refined and guided.fitness > plain.fitness
    else:
        np.testing.assert_allclose(guided.pose, plain.pose)
    far = default_registrar.register(src, tgt, initial_guess=make_pose((0, 0, 0), (80.0, 0, 0)))
    assert far.pose_source == "network" and np.allclose(far.pose, plain.pose)
    off = default_registrar.register(src, tgt, refine=False, initial_guess=gt)
    assert off.pose_source == "network" and np.isnan(off.fitness) and np.isnan(off.polish_gate)
    last_gate = default_registrar.refinement(None)["min_distance"]
    assert plain.polish_gate == pytest.approx(last_gate / plain.scale)  # the polish's inlier distance, metres


@pytest.mark.parametrize("guess,match", [(np.eye(3), "4x4"), (np.full((4, 4), np.nan), "4x4"),
                                         (np.diag([1.0, 1.0, -1.0, 1.0]), "rigid"), (2 * np.eye(4), "rigid")])
def test_bad_initial_guess_raises(default_registrar, guess, match):
    from regtr_core.errors import RegistrationInputError

    pts = room().astype(np.float32)
    with pytest.raises(RegistrationInputError, match=match):
        default_registrar.register(pts, pts, initial_guess=guess)


def test_official_presets_do_not_refine_unless_asked(conformance_weights):
    reg = Registrar.from_checkpoint(conformance_weights("modelnet", 1234), config="modelnet")
    assert reg.refinement(None) is None
    settings = reg.refinement(True)
    dl = reg.config.first_subsampling_dl
    assert settings == {"max_distance": 8 * dl, "min_distance": 1.5 * dl, "iterations": 15}


def test_polish_best_runs_near_identical_seeds_once(monkeypatch):
    import regtr_core.inference.refine as refine

    tgt = room().astype(np.float32)
    src = moved_room(make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03)))
    steps = []
    real = refine._icp_steps
    monkeypatch.setattr(refine, "_icp_steps", lambda *a: steps.append(len(a[4])) or real(*a))  # a[4]: the poses
    nudged = make_pose((0.1, 0.0, 0.0), (0.001, 0.0, 0.0))  # 0.1 deg, 1 mm: the same start
    other = make_pose((3.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # another start in the same basin
    best, fit = polish_best(src, tgt, [np.eye(4), nudged, other], 0.5, 0.05, iterations=15)
    # the nudged seed never runs; the other one stops once it has caught up with the first run
    assert 15 < sum(steps) < 30 and fit.fitness > 0.9 and fit.seeds_agree


def test_polish_best_reports_seeds_that_converge_to_one_pose():
    tgt = room().astype(np.float32)
    gt = make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))
    src = moved_room(gt)
    starts = [np.eye(4), make_pose((-1.0, 0.5, 0.0), (0.0, 0.06, -0.04))]  # two starts, one basin
    _, fit = polish_best(src, tgt, starts, 0.5, 0.05, iterations=20)
    assert fit.seeds_agree and np.allclose(fit.pose, gt, atol=1e-3)


def test_polish_best_subtracts_the_penalty_from_the_fitness():
    """Without a penalty the run that explains most of the source wins; a penalty on that run's pose (the
    registrar's free-space violation, weighted) hands the choice to the other run, and is asked once per run."""
    tgt = room().astype(np.float32)
    gt = make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))
    src = moved_room(gt)
    far = make_pose((40.0, 0.0, 0.0), (0.5, 0.0, 0.0))  # another basin
    best, fit = polish_best(src, tgt, [np.eye(4), far], 0.5, 0.05)
    assert best == 0 and np.allclose(fit.pose, gt, atol=1e-3)
    asked = []

    def penalty(pose: np.ndarray) -> float:
        asked.append(1)
        return 10.0 if np.allclose(pose, gt, atol=1e-3) else 0.0

    best, fit = polish_best(src, tgt, [np.eye(4), far, far], 0.5, 0.05, penalty=penalty)
    assert best == 1 and not np.allclose(fit.pose, gt, atol=1e-3) and len(asked) == 2


def test_polish_best_agreement_counts_only_the_witnesses():
    """The registrar's consensus seed is no independent witness: with witnesses given, only their runs count, and
    all of them must end at the returned pose."""
    tgt = room().astype(np.float32)
    gt = make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))
    src = moved_room(gt)
    near = make_pose((-1.0, 0.5, 0.0), (0.0, 0.06, -0.04))  # the basin of the true pose
    far = make_pose((40.0, 0.0, 0.0), (0.5, 0.0, 0.0))  # another basin
    assert polish_best(src, tgt, [np.eye(4), far, near], 0.5, 0.05)[1].seeds_agree is False  # far disagrees
    assert polish_best(src, tgt, [np.eye(4), far, near], 0.5, 0.05, witnesses=[0, 2])[1].seeds_agree
    assert not polish_best(src, tgt, [np.eye(4), far, near], 0.5, 0.05, witnesses=[0, 1])[1].seeds_agree
    assert not polish_best(src, tgt, [np.eye(4), near], 0.5, 0.05, witnesses=[0])[1].seeds_agree  # no other


@pytest.mark.parametrize("bounded_radius", [None, 0.05, 0.2])
def test_target_index_answers_like_ckdtree(bounded_radius):
    """The ICP's Open3D index gives cKDTree's nearest neighbours: within the bound, none beyond it (inf and
    index M), and none for a non-finite point (which cKDTree refuses); by k-NN search for a bound above
    ``bounded_radius`` (0.1 here) and by fixed-radius search for one within it."""
    from scipy.spatial import cKDTree

    from regtr_core.inference.refine import TargetIndex

    rng = np.random.default_rng(4)
    tgt = rng.uniform(-1, 1, (500, 3))
    points = rng.uniform(-1.5, 1.5, (300, 3))
    expected = cKDTree(tgt).query(points, k=1, distance_upper_bound=0.1)
    points[7] = np.nan
    index = TargetIndex(tgt, bounded_radius=bounded_radius)
    got = index.query(points, k=1, distance_upper_bound=0.1)
    assert np.isinf(got[0][7]) and got[1][7] == 500
    keep = np.arange(300) != 7
    assert np.array_equal(got[1][keep], expected[1][keep])
    np.testing.assert_allclose(got[0][keep], expected[0][keep], rtol=1e-9, atol=1e-12)
    assert np.isinf(got[0]).sum() > 50  # points beyond the bound
    empty = index.query(np.zeros((0, 3)), 1, 0.1)
    assert empty[0].shape == (0,) and empty[1].shape == (0,)


def test_clouds_outside_their_sensor_frames_keep_free_space_out_of_the_choice(default_registrar, monkeypatch):
    """``sensor_frames=False`` (maps, object-centred shapes): the polish chooses by fitness alone, so the free-space
    test runs once, for the reported evidence, instead of once per ICP run and once more; the benchmark tools
    pass it for ModelNet."""
    import regtr_core.inference.registrar as registrar_module
    from regtr_core.evaluation.protocols import build_method

    calls = []
    real = registrar_module.FreeSpaceTest.__call__
    monkeypatch.setattr(registrar_module.FreeSpaceTest, "__call__",
                        lambda self, pose: calls.append(1) or real(self, pose))
    tgt = room().astype(np.float32)
    src = moved_room(make_pose((0, 0, 4.0), (0.1, 0.05, 0.0)))
    in_frames = default_registrar.register(src, tgt)
    assert len(calls) >= 2 and np.isfinite(in_frames.free_space_violation)
    calls.clear()
    elsewhere = default_registrar.register(src, tgt, sensor_frames=False)
    assert len(calls) == 1 and np.isfinite(elsewhere.pose).all()
    assert build_method("regtr", sensor_frames=False).sensor_frames is False


def test_polish_starts_from_four_seeds_and_two_witnesses(default_registrar, monkeypatch):
    """The registrar seeds the polish with the two per-direction robust fits, their consensus fit and the fit of the
    mutual feature matches (regtr_core.inference.matching); only the per-direction runs witness agreement. On a room the
    network sees well, the feature matches alone already give the pose (0.2 deg, 0.08 m here)."""
    import regtr_core.inference.registrar as registrar_module

    seen: dict = {}
    real_seeds, real_polish = registrar_module.Registrar._seed_poses, registrar_module.polish_best

    def polish(*args, **kwargs):
        seen["witnesses"] = kwargs["witnesses"]
        return real_polish(*args, **kwargs)

    monkeypatch.setattr(registrar_module.Registrar, "_seed_poses",
                        staticmethod(lambda *a: seen.setdefault("seeds", real_seeds(*a))))
    monkeypatch.setattr(registrar_module, "polish_best", polish)
    gt = make_pose((0.3, -0.2, 0.1), (0.1, 0.05, 0.0))
    result = default_registrar.register(moved_room(gt), room().astype(np.float32))
    assert list(seen["seeds"]) == ["source", "target", "consensus", "features"]
    assert seen["witnesses"] == [0, 1]
    features = seen["seeds"]["features"].copy()
    features[:3, 3] /= result.scale  # network units -> metres
    assert m.relative_rotation_error(gt, features) < 2.0 and m.relative_translation_error(gt, features) < 0.3
    assert m.relative_rotation_error(gt, result.pose) < 1.0


def test_icp_steps_of_several_poses_are_those_of_each_alone():
    """The lockstep runs share one nearest-neighbour query per gate; each pose's update is the one it gets alone,
    and a pose with fewer than 6 matches gets none."""
    import regtr_core.inference.refine as refine

    tgt = room().astype(np.float64)
    src = moved_room(make_pose((1.0, 1.5, 2.5), (0.05, -0.08, 0.03))).astype(np.float64)
    tree, normals = refine.TargetIndex(tgt), target_normals(tgt)
    poses = [np.eye(4), make_pose((-1.0, 0.5, 0.0), (0.0, 0.06, -0.04)), make_pose((0.0, 0.0, 0.0), (90.0, 0.0, 0.0))]
    together = refine._icp_steps(src, tgt, tree, normals, poses, 0.3)
    assert together[2] is None  # moved 90 m away: nothing within the gate
    for pose, update in zip(poses[:2], together[:2]):
        np.testing.assert_allclose(update, refine._icp_steps(src, tgt, tree, normals, [pose], 0.3)[0], atol=1e-12)
