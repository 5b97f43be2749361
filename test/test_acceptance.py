"""Pair-mode acceptance (regtr_core.inference.acceptance, docs/ACCEPTANCE.md): the geometric rule, the thresholds in
force (node value or the model's calibrated one), the inlier statistics it reads, and the rule on the
bundled pair bag with the bundled models (the wrong LiDAR pair 4 of bags/synthetic_pairs is refused)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from regtr_core.inference.acceptance import (CONFIRMED_MAX_INLIER_RMS, MAX_FREE_SPACE_VIOLATION, MAX_INLIER_RMS, MIN_FITNESS,
                                   MIN_TRANSLATION_CONDITIONING, MIN_RIVAL_MARGIN, REVERSE_AGREE_DEG, REVERSE_AGREE_GATES, RULE_KEYS,
                                   Evidence, Thresholds, accepts, decide, needs_confirmation, rejection,
                                   reverse_agreement)
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import ACCEPTED, REJECTED, Cloud
from regtr_core.inference.refine import inlier_stats


def geometric_rejection(fitness: float, rms: float, free_space: float, conditioning: float, seeds_agree: bool,
                        *rule: float, reverse_confirmed: bool = False) -> str:
    """:func:`rejection` of one pose's evidence with the thresholds ``rule`` in RULE_KEYS order."""
    return rejection(Evidence(fitness, rms, free_space, conditioning, seeds_agree), Thresholds(*rule),
                     reverse_confirmed)


def rule_thresholds(model: dict, *given: float) -> tuple:
    """:meth:`Thresholds.in_force` with ``given`` in RULE_KEYS order, as a tuple in that order."""
    in_force = Thresholds.in_force(model, dict(zip(RULE_KEYS, given)))
    return tuple(getattr(in_force, key) for key in RULE_KEYS)


def test_geometric_rule_reasons():
    nan = float("nan")
    # min_fitness, max_inlier_rms, max_free_space_violation, min_translation_conditioning, the agreed_* two and
    # confirmed_max_inlier_rms
    rule = (0.3, 0.5, 0.1, 0.05, 0.3, 0.05, 0.0)
    assert rejection(None, Thresholds(*rule)) == ""  # no polish: no evidence, the rule does not apply
    assert geometric_rejection(0.8, 0.4, 0.05, 0.2, False, *rule) == ""
    assert "min_fitness" in geometric_rejection(0.2, 0.1, 0.0, 0.2, False, *rule)
    assert "max_inlier_rms" in geometric_rejection(0.8, 0.6, 0.0, 0.2, False, *rule)
    assert "max_free_space_violation" in geometric_rejection(0.8, 0.4, 0.3, 0.2, False, *rule)
    assert "min_translation_conditioning" in geometric_rejection(0.8, 0.4, 0.05, 0.01, False, *rule)
    defaults = (0.3, 0.5, MAX_FREE_SPACE_VIOLATION, MIN_TRANSLATION_CONDITIONING, 0.3, MIN_TRANSLATION_CONDITIONING,
                CONFIRMED_MAX_INLIER_RMS)
    assert geometric_rejection(0.8, 0.4, 0.3, 0.0, False, *defaults) == ""  # library defaults: both new tests off


def test_agreeing_seeds_relax_fitness_and_conditioning_only():
    rule = (0.3, 0.5, 0.1, 0.1, 0.2, 0.04, 0.0)
    low_fitness, sliding = (0.25, 0.4, 0.05, 0.2), (0.8, 0.4, 0.05, 0.06)
    for evidence, name in ((low_fitness, "min_fitness"), (sliding, "min_translation_conditioning")):
        assert name in geometric_rejection(*evidence, False, *rule)
        assert geometric_rejection(*evidence, True, *rule) == ""
    assert "(seeds agree)" in geometric_rejection(0.15, 0.4, 0.05, 0.2, True, *rule)
    assert "max_free_space_violation" in geometric_rejection(0.8, 0.4, 0.3, 0.2, True, *rule)  # not relaxed
    assert "max_inlier_rms" in geometric_rejection(0.8, 0.6, 0.0, 0.2, True, *rule)
    stricter = (0.3, 0.5, 0.1, 0.1, 0.5, 0.5, 0.0)  # an agreed_* value above its base one never tightens the rule
    assert geometric_rejection(0.35, 0.4, 0.05, 0.12, True, *stricter) == ""


def test_a_reverse_confirmation_waives_fitness_and_conditioning_only():
    """A pose the reverse registration confirms needs neither the fitness nor the conditioning test, but its
    inliers must sit within confirmed_max_inlier_rms (0 = no confirmation counts), and free space still holds."""
    rule = (0.3, 0.5, 0.1, 0.1, 0.2, 0.04, 0.45)
    for evidence in ((0.05, 0.4, 0.05, 0.2), (0.8, 0.4, 0.05, 0.0), (0.05, 0.4, 0.05, 0.0)):
        assert geometric_rejection(*evidence, False, *rule)
        assert geometric_rejection(*evidence, False, *rule, reverse_confirmed=True) == ""
        off = geometric_rejection(*evidence, False, *rule[:6], 0.0, reverse_confirmed=True)
        assert off == geometric_rejection(*evidence, False, *rule)  # 0: the confirmation changes nothing
    loose = geometric_rejection(0.05, 0.47, 0.05, 0.2, False, *rule, reverse_confirmed=True)
    assert "max_inlier_rms 0.450" in loose and "confirmed by the reverse registration" in loose
    assert "max_free_space_violation" in geometric_rejection(0.8, 0.4, 0.3, 0.2, True, *rule, reverse_confirmed=True)
    assert "max_inlier_rms" in geometric_rejection(0.8, 0.6, 0.0, 0.2, True, *rule[:6], 0.9, reverse_confirmed=True)


def test_nan_evidence_is_refused_by_its_test():
    """One NaN behaviour for one pose and for arrays: a NaN piece of evidence fails its test."""
    rule = Thresholds(0.3, 0.5, 0.1, 0.05, 0.3, 0.05, 0.45)
    good = (0.8, 0.4, 0.05, 0.2)
    for k, name in enumerate(("min_fitness", "max_inlier_rms", "max_free_space_violation",
                              "min_translation_conditioning")):
        evidence = list(good)
        evidence[k] = float("nan")
        assert name in rejection(Evidence(*evidence), rule) and "nan" in rejection(Evidence(*evidence), rule)
        assert not accepts(Evidence(*evidence), rule) and not accepts(Evidence(*evidence), rule, True)
        assert not decide(Evidence(*evidence), rule, True)
        column = np.array([good, evidence]).T
        np.testing.assert_array_equal(accepts(Evidence(*column), rule), [True, False])
        np.testing.assert_array_equal(decide(Evidence(*column), rule, np.array([True, True])), [True, False])


def test_one_rule_for_one_pose_and_for_arrays():
    """accepts / decide / needs_confirmation on (N,) arrays (the calibration script's use) equal the one-pose
    answers, which are "" from rejection exactly when accepted; decide equals the node's order: the rule alone,
    else (where a confirmation could help) the reverse confirmation."""
    rng = np.random.default_rng(0)
    n = 400
    columns = (rng.uniform(0.0, 0.6, n), rng.uniform(0.3, 0.7, n), rng.uniform(0.0, 0.2, n),
               rng.uniform(0.0, 0.2, n), rng.random(n) < 0.5)
    agrees = rng.random(n) < 0.5
    for rule in (Thresholds(0.3, 0.5, 0.1, 0.1, 0.2, 0.04, 0.45), Thresholds(0.25, 0.6, 0.06, 0.1, 0.1, 0.05, 0.0)):
        table = Evidence(*columns)
        plain, confirmed, chosen = accepts(table, rule), accepts(table, rule, agrees), decide(table, rule, agrees)
        needs = needs_confirmation(table, rule)
        for k in range(n):
            one = Evidence(*(float(c[k]) for c in columns[:4]), bool(columns[4][k]))
            assert plain[k] == accepts(one, rule) == (rejection(one, rule) == "")
            assert confirmed[k] == accepts(one, rule, bool(agrees[k]))
            assert needs[k] == needs_confirmation(one, rule)
            assert chosen[k] == (accepts(one, rule) or (needs_confirmation(one, rule) and bool(agrees[k])))
        assert 0 < plain.sum() < chosen.sum() < n or rule.confirmed_max_inlier_rms == 0.0


def make_pose(degrees_about_z: float, translation: tuple[float, float, float]) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("z", degrees_about_z, degrees=True).as_matrix()
    pose[:3, 3] = translation
    return pose


def test_reverse_agreement_compares_a_pose_with_the_inverse_of_the_reverse_pose():
    pose = make_pose(40.0, (1.0, -2.0, 0.5))
    gate = 0.05
    agrees, degrees, distance = reverse_agreement(pose, np.linalg.inv(pose), gate)
    assert agrees and degrees < 1e-6 and distance < 1e-9
    near = np.linalg.inv(make_pose(40.0 + 0.5 * REVERSE_AGREE_DEG, (1.0, -2.0, 0.5 + 0.5 * REVERSE_AGREE_GATES * gate)))
    assert reverse_agreement(pose, near, gate)[0]
    turned = np.linalg.inv(make_pose(40.0 + 1.5 * REVERSE_AGREE_DEG, (1.0, -2.0, 0.5)))
    assert not reverse_agreement(pose, turned, gate)[0]
    assert reverse_agreement(pose, turned, gate)[1] == pytest.approx(1.5 * REVERSE_AGREE_DEG)
    slid = np.linalg.inv(make_pose(40.0, (1.0, -2.0, 0.5 + 1.5 * REVERSE_AGREE_GATES * gate)))
    assert not reverse_agreement(pose, slid, gate)[0]
    assert not reverse_agreement(pose, np.linalg.inv(pose), float("nan"))[0]  # no polish: no gate
    broken = np.full((4, 4), np.nan)
    assert not reverse_agreement(pose, broken, gate)[0] and not reverse_agreement(broken, pose, gate)[0]


def test_thresholds_come_from_the_model_unless_given():
    model = {"min_fitness": 0.4, "max_inlier_rms": 0.45, "max_free_space_violation": 0.07,
             "min_translation_conditioning": 0.04, "agreed_min_fitness": 0.2, "agreed_min_translation_conditioning": 0.02,
             "confirmed_max_inlier_rms": 0.42, "min_rival_margin": 0.05}
    off = (-1.0,) * len(RULE_KEYS)
    assert rule_thresholds(model, *off) == (0.4, 0.45, 0.07, 0.04, 0.2, 0.02, 0.42, 0.05)
    assert rule_thresholds(model, 0.2, -1.0, 1.0, 0.0, 0.1, -1.0, 0.0, 0.0) == (0.2, 0.45, 1.0, 0.0, 0.1, 0.02, 0.0,
                                                                              0.0)
    base_only = {k: model[k] for k in RULE_KEYS[:4]}  # calibrated before the later keys: no relaxation, no confirming
    assert rule_thresholds(base_only, *off) == (0.4, 0.45, 0.07, 0.04, 0.4, 0.04, CONFIRMED_MAX_INLIER_RMS,
                                                MIN_RIVAL_MARGIN)
    assert rule_thresholds(base_only, 0.25, -1.0, -1.0, 0.08, -1.0, -1.0, -1.0, -1.0)[4:6] == (0.25, 0.08)
    assert rule_thresholds({}, -1.0, 0.6, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0) == (
        MIN_FITNESS, 0.6, MAX_FREE_SPACE_VIOLATION, MIN_TRANSLATION_CONDITIONING, MIN_FITNESS,
        MIN_TRANSLATION_CONDITIONING, CONFIRMED_MAX_INLIER_RMS, MIN_RIVAL_MARGIN)
    for name in ("max_inlier_rms", "max_free_space_violation", "min_translation_conditioning", "agreed_min_fitness",
                 "agreed_min_translation_conditioning", "confirmed_max_inlier_rms", "min_rival_margin"):
        with pytest.raises(ValueError, match=name):
            PipelineConfig(**{name: 1.5})


def test_a_searched_pose_needs_its_rival_margin():
    """The rival test refuses a searched pose that another pose nearly matches, and never a pose that was not
    searched (rival_margin inf: the network's own polish, the fallback's)."""
    rule = Thresholds(0.3, 0.5, 0.1, 0.05, 0.3, 0.05, 0.0, 0.05)
    good = (0.8, 0.4, 0.05, 0.2, False)
    assert rejection(Evidence(*good), rule) == ""  # rival_margin inf
    assert rejection(Evidence(*good, 0.2), rule) == ""
    assert "rival margin 0.030 < min_rival_margin 0.050" in rejection(Evidence(*good, 0.03), rule)
    assert "rival margin" in rejection(Evidence(*good, float("nan")), rule)
    assert rejection(Evidence(*good, 0.03), Thresholds(0.3, 0.5, 0.1, 0.05, 0.3, 0.05, 0.0, 0.0)) == ""  # off
    np.testing.assert_array_equal(accepts(Evidence(*(np.array([v, v]) for v in good), np.array([0.2, 0.01])), rule),
                                  [True, False])


def test_translation_conditioning_sees_a_corridor():
    """Floor + one wall leave the clouds free to slide along the wall (conditioning 0); a corner of three
    planes fixes every direction."""
    from regtr_core.inference.refine import target_normals, translation_conditioning

    grid = np.stack(np.meshgrid(np.linspace(0, 2, 21), np.linspace(0, 2, 21)), -1).reshape(-1, 2)
    floor = np.c_[grid, np.zeros(len(grid))]
    wall_x = np.c_[np.zeros(len(grid)), grid]
    wall_y = np.c_[grid[:, 0], np.zeros(len(grid)), grid[:, 1]]
    for planes, low in (((floor, wall_x), True), ((floor, wall_x, wall_y), False)):
        cloud = np.concatenate(planes)
        value = translation_conditioning(cKDTree(cloud), target_normals(cloud), cloud, np.eye(4), 0.05)
        assert (value < 0.01) if low else (value > 0.2), value


def test_inlier_stats_of_a_known_offset():
    rng = np.random.default_rng(0)
    tgt = rng.uniform(-1, 1, (4000, 3))
    tree = cKDTree(tgt)
    pose = np.eye(4)
    assert inlier_stats(tree, tgt, pose, 0.1) == (1.0, 0.0)
    pose[0, 3] = 5.0  # nothing lands: fraction 0, RMS ratio 1
    assert inlier_stats(tree, tgt, pose, 0.1) == (0.0, 1.0)
    shifted = tgt[:10] + np.array([0.0, 0.0, 0.05])  # far from every other point of the sparse set
    fraction, rms = inlier_stats(cKDTree(tgt[:10]), shifted, np.eye(4), 0.1)
    assert fraction == 1.0 and rms == pytest.approx(0.5, abs=0.05)


@pytest.fixture(scope="module")
def synthetic_pairs(repo_root):
    import regtr_ros.bag_dataset  # noqa: F401  registers "bag"
    from regtr_core.training.datasets import build_dataset

    bag = build_dataset("bag", path=str(repo_root / "bags" / "synthetic_pairs"), src_topic="/source/points",
                        tgt_topic="/target/points", gt_topic="/ground_truth")
    return [bag[k] for k in range(len(bag))]


def test_bundled_rule_refuses_the_wrong_lidar_pair(synthetic_pairs):
    """Pair 4 (outdoor LiDAR, general pose): the bundled LiDAR model's pose is 14 m off along the street;
    the node's defaults used to accept it (confidence 0.496). The calibrated rule refuses it and still
    accepts the correct outdoor pair 5 (bags/synthetic_pairs, docs/ACCEPTANCE.md). The accepted result
    carries all four pieces of evidence, each inside the model's calibrated thresholds."""
    from regtr_core import Registrar
    from regtr_core.evaluation import metrics

    pipe = Pipeline(Registrar.default(profile="lidar"), PipelineConfig())
    records = {k: pipe.register_pair(Cloud(p["src_xyz"], 0, "src"), Cloud(p["tgt_xyz"], 0, "tgt"))
               for k, p in enumerate(synthetic_pairs) if k in (4, 5)}
    assert records[4].status == REJECTED, records[4].reason
    assert metrics.relative_translation_error(synthetic_pairs[4]["pose"], records[4].pose) > 5.0
    assert records[5].status == ACCEPTED, records[5].reason
    assert metrics.relative_translation_error(synthetic_pairs[5]["pose"], records[5].pose) < 2.0  # outdoor criterion
    result = records[5].result
    rule = dict(zip(RULE_KEYS, rule_thresholds(result.acceptance, *(-1.0,) * len(RULE_KEYS))))
    assert set(RULE_KEYS) <= set(result.acceptance)  # the bundled model is calibrated for every test
    assert result.fitness >= rule["min_fitness"] and result.inlier_rms_ratio <= rule["max_inlier_rms"]
    assert 0.0 <= result.free_space_violation <= rule["max_free_space_violation"]
    assert rule["min_translation_conditioning"] <= result.translation_conditioning <= 1.0


def test_a_real_pair_refused_alone_is_published_once_the_reverse_registration_confirms_it(shared_dir):
    """A correct real pair of the validation scene (hotel1, 3DMatch 18 -> 5) whose matched surfaces leave the
    bundled rgbd model's rule unsure (conditioning 0.08): with the node's defaults the pipeline registers it the
    other way round too, and publishes it because both registrations agree. With ``confirmed_max_inlier_rms: 0`` no
    second registration runs and the pair is refused, with the same pose."""
    from regtr_core import Registrar
    from regtr_core.evaluation import metrics
    from regtr_core.training.datasets.scene_fragments import SceneFragments
    from regtr_core.training.datasets.threedmatch_real import VAL_SCENES
    from regtr_ros.diagnostics import Stats

    root = shared_dir / "data" / "3dmatch_real"
    if not (root / f"{VAL_SCENES[0]}.npz").is_file():
        pytest.skip("3dmatch_real is not in ../shared")
    scene = SceneFragments.load(root, VAL_SCENES[0])
    src, tgt, gt = scene.fragment(18), scene.fragment(5), scene.relative_pose(5, 18)
    registrar = Registrar.default()
    confirmed = Pipeline(registrar).register_pair(Cloud(src, 0, "src"), Cloud(tgt, 0, "tgt"))
    alone = Pipeline(registrar, PipelineConfig(confirmed_max_inlier_rms=0.0)).register_pair(
        Cloud(src, 0, "src"), Cloud(tgt, 0, "tgt"))
    assert alone.status == REJECTED and "min_translation_conditioning" in alone.reason
    assert "reverse" not in alone.timings_ms and not alone.reverse_confirmed
    assert confirmed.status == ACCEPTED and confirmed.reverse_confirmed, confirmed.reason
    assert confirmed.timings_ms["reverse"] > 0 and confirmed.timings_ms["total"] > confirmed.timings_ms["reverse"]
    np.testing.assert_allclose(confirmed.pose, alone.pose, atol=1e-9)
    assert metrics.relative_rotation_error(gt, confirmed.pose) < 5.0
    assert metrics.relative_translation_error(gt, confirmed.pose) < 0.2
    stats = Stats()  # the node's diagnostics count it
    for record in (confirmed, alone):
        stats.record(record)
    assert stats.counts["reverse_confirmed"] == 1 and stats.counts["accepted"] == 1
