"""Pair mode's rescaled network registration (regtr_core.inference.pair_registration, step 5) on real 3DMatch pairs
of the held-back train scene: a pair whose network pose the rule refuses is registered by the network again at a
finer input scale before the classical fallback; an accepted pose says so in ``pose_source`` and the timings, and a
refused one adds why to the reason."""
from __future__ import annotations

import numpy as np
import pytest

from regtr_core.evaluation import metrics as m
from regtr_core.inference.pair_registration import RESCALE_SOURCE
from regtr_core.inference.records import ACCEPTED, REJECTED
from validation_pairs import bundled_registrar, register_fragments, validation_scene

#: 3DLoMatch pairs (source, target) of the validation scene (validation_pairs.SCENE): the network's pose is
#: refused, at the finer scale it is right and accepted ...
FINER = (31, 8)
#: ... and one that every step refuses
ALL_REFUSED = (20, 9)

scene, registrar = validation_scene, bundled_registrar  # the module's fixtures
register = register_fragments  # pair mode with the defaults and the test's config


def assert_right(scene, pair: tuple[int, int], pose: np.ndarray) -> None:
    """``pose`` (4, 4) source -> target near the truth: 10 deg / 0.3 m (this low-overlap pair's pose is 6 deg off at
    the finer scale, inside the 3DMatch criterion's 0.2 m RMSE)."""
    gt = scene.relative_pose(pair[1], pair[0])
    assert m.relative_rotation_error(gt, pose) < 10.0 and m.relative_translation_error(gt, pose) < 0.3


def test_the_network_at_a_finer_scale_registers_a_pair_whose_first_pose_is_refused(registrar, scene):
    record = register(registrar, scene, FINER)  # the defaults
    assert record.status == ACCEPTED and record.reason == "" and record.pose_source == RESCALE_SOURCE
    assert_right(scene, FINER, record.pose)
    assert record.timings_ms["rescale"] > 0 and "fallback" not in record.timings_ms  # accepted before it
    assert record.result.pose_source == "network" and record.covariance.shape == (6, 6)
    refused = register(registrar, scene, FINER, rescale_factor=0.0, pair_fallback="none")
    assert refused.status == REJECTED and refused.pose_source == "network"
    assert registrar.input_voxel(record.result) == pytest.approx(0.8 * registrar.input_voxel(refused.result))


def test_a_pair_every_step_refuses_says_why_for_each(registrar, scene):
    record = register(registrar, scene, ALL_REFUSED)
    assert record.status == REJECTED and record.pose_source == "network"
    assert "; at 0.8 x the input voxel the network's pose is refused too: " in record.reason
    assert record.reason.index("at 0.8 x") < record.reason.index("; the fpfh_sc2 fallback's pose is refused too: ")
    assert record.timings_ms["rescale"] > 0 and record.timings_ms["fallback"] > 0


def test_accepted_pairs_and_unpolished_results_are_not_rescaled(registrar, scene, conformance_weights):
    from regtr_core import Registrar

    accepted = register(registrar, scene, (15, 0))  # a pair the network registers
    assert accepted.status == ACCEPTED and accepted.pose_source == "network"
    assert not any(stage.startswith("rescale") for stage in accepted.timings_ms)
    official = Registrar.from_checkpoint(conformance_weights("3dmatch"), config="3dmatch")  # no ICP refinement
    record = register(official, scene, FINER)
    assert not any(stage.startswith("rescale") for stage in record.timings_ms)


def test_input_voxel_is_the_voxel_that_registers_at_the_same_scale(registrar, scene):
    src, tgt = (scene.fragment(k) for k in (15, 0))
    auto = registrar.register(src, tgt)
    again = registrar.register(src, tgt, voxel_size=registrar.input_voxel(auto))
    assert again.scale == pytest.approx(auto.scale)
    rgbd = registrar.registrar("rgbd")
    assert registrar.input_voxel(auto) == pytest.approx(rgbd.config.first_subsampling_dl / auto.scale)
