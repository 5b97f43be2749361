"""Pair mode's classical fallback (regtr_core.inference.classical_fallback) on real 3DMatch pairs of a train scene:
a pair whose network pose the rule refuses is registered from FPFH matches (by second-order spatial compatibility,
the default, or RANSAC), polished and judged by the same rule, and the record and the diagnostics say which method
produced the pose."""
from __future__ import annotations


import numpy as np
import pytest

from regtr_core.evaluation import metrics as m
from regtr_core.inference.classical_fallback import ClassicalFallback, overlap_filter
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import ACCEPTED, REJECTED, Cloud
from validation_pairs import bundled_registrar, register_fragments, validation_scene

#: 3DLoMatch pairs (source, target) of the validation scene (validation_pairs.SCENE): the network's pose is wrong
#: and refused, the fallback's is right (both methods) ...
RESCUED = (9, 0)
#: ... one where the fallback's pose is refused for its conditioning alone and confirmed the other way round ...
CONFIRMED = (33, 5)
#: ... and one where both poses are refused
BOTH_REFUSED = (29, 0)

scene, registrar = validation_scene, bundled_registrar  # the module's fixtures


#: the pipeline's defaults without the network's rescaled registration before the fallback and its turned ones after
#: it (test_rescaled_registration.py, test_turned_registration.py), so that a refused pair's replacement is the
#: fallback's
FALLBACK_ONLY = {"rescale_factor": 0.0, "turn_deg": 0.0}


def register(registrar, scene, pair: tuple[int, int], **config):
    """Pair mode on ``pair`` of ``scene`` with FALLBACK_ONLY and ``config``."""
    return register_fragments(registrar, scene, pair, **{**FALLBACK_ONLY, **config})


def errors(scene, pair: tuple[int, int], pose: np.ndarray) -> tuple[float, float]:
    """(RRE degrees, RTE m) of ``pose`` against the scene's ground truth (source -> target)."""
    gt = scene.relative_pose(pair[1], pair[0])
    return float(m.relative_rotation_error(gt, pose)), float(m.relative_translation_error(gt, pose))


def test_the_fallback_registers_a_pair_whose_network_pose_is_refused(registrar, scene):
    without = register(registrar, scene, RESCUED, pair_fallback="none")
    assert without.status == REJECTED and without.pose_source == "network" and "fallback" not in without.reason
    rre, rte = errors(scene, RESCUED, without.pose)
    assert rre > 10 or rte > 0.5  # the network's pose is wrong, and refused

    record = register(registrar, scene, RESCUED)  # the default fallback: fpfh_sc2
    assert record.status == ACCEPTED and record.reason == "" and record.pose_source == "fpfh_sc2"
    rre, rte = errors(scene, RESCUED, record.pose)
    assert rre < 5.0 and rte < 0.2  # a 3DLoMatch pair: within the benchmark's 0.2 m RMSE
    assert record.result.pose_source == "fpfh_sc2" and not record.result.seeds_agree
    assert record.confidence == pytest.approx(record.result.fitness)  # geometric evidence only
    assert record.covariance.shape == (6, 6) and record.timings_ms["fallback"] > 0
    assert record.timings_ms["total"] >= record.timings_ms["fallback"] + record.timings_ms["register"] - 1e-6


def test_a_fallback_pose_refused_for_its_conditioning_is_confirmed_the_other_way_round(registrar, scene):
    record = register(registrar, scene, CONFIRMED)
    assert record.status == ACCEPTED and record.pose_source == "fpfh_sc2" and record.reverse_confirmed
    rre, rte = errors(scene, CONFIRMED, record.pose)
    assert rre < 5.0 and rte < 0.2
    assert record.result.translation_conditioning < 0.15  # below the model's threshold: waived by the confirmation


def test_a_fallback_pose_the_rule_refuses_too_keeps_the_network_pose_and_says_why(registrar, scene):
    record = register(registrar, scene, BOTH_REFUSED)
    assert record.status == REJECTED and record.pose_source == "network"
    assert "; the fpfh_sc2 fallback's pose is refused too: " in record.reason
    assert record.timings_ms["fallback"] > 0


def test_the_ransac_fallback_is_still_there_by_name(registrar, scene):
    record = register(registrar, scene, RESCUED, pair_fallback="fpfh_ransac")
    assert record.status == ACCEPTED and record.pose_source == "fpfh_ransac"
    rre, rte = errors(scene, RESCUED, record.pose)
    assert rre < 5.0 and rte < 0.2


def test_the_fallback_does_not_run_for_accepted_pairs_or_without_a_polish(registrar, scene, conformance_weights):
    from regtr_core import Registrar

    accepted = register(registrar, scene, (15, 0))  # a pair the network registers
    assert accepted.status == ACCEPTED and accepted.pose_source == "network" and "fallback" not in accepted.timings_ms
    official = Registrar.from_checkpoint(conformance_weights("3dmatch"), config="3dmatch")  # no ICP refinement:
    record = register(official, scene, RESCUED)  # nothing to judge a pose with, so no fallback
    assert "fallback" not in record.timings_ms and record.pose_source == "network"


def test_the_fallback_is_kept_to_indoor_size_pairs(registrar, scene):
    """A pair wider than fallback.max_extent (here the rescued pair scaled to 30 m) gets no fallback; with no limit
    it does."""
    from regtr_core.inference.pair_registration import PairRegistration

    src, tgt = (Cloud(scene.fragment(k) * 10, 0, name) for k, name in zip(RESCUED, ("src", "tgt")))
    rgbd = registrar.registrar("rgbd")  # the model the unscaled pair gets
    wide = PairRegistration(rgbd, PipelineConfig(voxel_size=0.25)).register_pair(src, tgt)  # the defaults
    assert wide.status == REJECTED and "fallback" not in wide.timings_ms and "fallback" not in wide.reason
    assert not {"rescale", "turn"} & set(wide.timings_ms)  # RGB-D pairs only
    anywhere = PairRegistration(rgbd, PipelineConfig(voxel_size=0.25, fallback_max_extent=0.0, **FALLBACK_ONLY)
                                ).register_pair(src, tgt)
    assert "fallback" in anywhere.timings_ms


def test_polish_pose_judges_a_given_pose_with_the_networks_evidence(registrar, scene):
    src, tgt = (scene.fragment(k) for k in (15, 0))
    network = registrar.register(src, tgt)
    gt = scene.relative_pose(0, 15)
    right = registrar.polish_pose(src, tgt, gt, network, "given")
    wrong_pose = gt.copy()
    wrong_pose[:3, 3] += [1.0, 0.0, 0.0]
    wrong = registrar.polish_pose(src, tgt, wrong_pose, network, "given")
    assert right.pose_source == "given" and np.allclose(right.coarse_pose, gt)
    assert errors(scene, (15, 0), right.pose)[1] < 0.15  # a 3DLoMatch pair: ICP at the last gate keeps it close
    assert right.fitness > wrong.fitness and right.fitness >= network.fitness - 0.05
    np.testing.assert_array_equal(right.src_keypoints, network.src_keypoints)  # the network's outputs are kept
    assert not right.seeds_agree and right.polish_gate == pytest.approx(network.polish_gate)


def test_overlap_filter_keeps_the_points_near_confident_keypoints():
    keypoints = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    keep = overlap_filter(keypoints, np.array([0.9, 0.1]), 0.3)
    points = np.array([[1.0, 0, 0], [9.0, 0, 0], [4.9, 0, 0], [5.1, 0, 0]])
    np.testing.assert_array_equal(keep(points), [True, False, True, False])


def test_fallback_settings_come_from_the_pipeline_config():
    assert (PipelineConfig().pair_fallback, PipelineConfig().fallback_max_iterations,
            PipelineConfig().fallback_min_overlap) == ("fpfh_sc2", 200_000, 0.3)
    assert (ClassicalFallback().max_iteration, ClassicalFallback().min_overlap, ClassicalFallback().name) == (
        PipelineConfig().fallback_max_iterations, PipelineConfig().fallback_min_overlap, PipelineConfig().pair_fallback)
    with pytest.raises(ValueError, match="pair_fallback"):
        PipelineConfig(pair_fallback="icp")


def test_diagnostics_count_accepted_poses_by_source_and_carry_the_refused_pose():
    from regtr_core.inference.records import RegistrationRecord
    from regtr_ros.diagnostics import Stats, pose_from_text

    stats = Stats()
    from scipy.spatial.transform import Rotation

    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("zyx", [30, -10, 5], degrees=True).as_matrix()
    pose[:3, 3] = [1.0, -2.0, 0.5]
    for source, status in (("network", ACCEPTED), ("fpfh_sc2", ACCEPTED), ("fpfh_sc2", ACCEPTED),
                           ("network", REJECTED)):
        stats.record(RegistrationRecord(status, "", 0, "src", pose=pose, pose_source=source))
    _, _, values = stats.values([], 0)
    values = dict(values)
    assert values["count/pose_source/network"] == 1 and values["count/pose_source/fpfh_sc2"] == 2
    assert values["last/status"] == REJECTED and values["last/pose_source"] == "network"
    np.testing.assert_allclose(pose_from_text(values["last/pose"]), pose, atol=1e-5)  # the refused pose
    assert pose_from_text("") is None
