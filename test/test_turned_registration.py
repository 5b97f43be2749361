"""Pair mode's turned network registrations (regtr_core.inference.pair_registration, step 7;
regtr_core.inference.camera_turns) on real 3DMatch pairs of the held-back train scene: a pair that every earlier step
refuses is registered by the network with the source turned about its camera's vertical axis, and an accepted pose is
published only when a second registration confirms it."""
from __future__ import annotations

import numpy as np
import pytest

from regtr_core.evaluation import metrics as m
from regtr_core.inference.camera_turns import (BODY_VERTICAL, OPTICAL_VERTICAL, turned_headings,
                                               untwisted, vertical_axis)
from regtr_core.inference.pair_registration import TURN_SOURCE
from regtr_core.inference.records import ACCEPTED, REJECTED
from regtr_core.inference.registrar import RegistrationResult
from validation_pairs import bundled_registrar, register_fragments, validation_scene

#: pairs (source, target) of the validation scene (validation_pairs.SCENE) that the network, its finer scale and the
#: classical fallback all refuse: turned by 60 deg the network's pose is right, and the other turns reach it too ...
WITNESSED = (31, 19)
#: ... turned the network's pose is right and its own reverse registration confirms it ...
CONFIRMED = (56, 46)
#: ... and turned by -60 deg the network's pose is accepted by the rule but wrong (90 deg off), and nothing confirms it
UNCONFIRMED = (21, 10)

scene, registrar = validation_scene, bundled_registrar  # the module's fixtures
register = register_fragments  # pair mode with the defaults and the test's config


def errors(scene, pair: tuple[int, int], pose: np.ndarray) -> tuple[float, float]:
    """(RRE degrees, RTE m) of ``pose`` against the scene's ground truth (source -> target)."""
    gt = scene.relative_pose(pair[1], pair[0])
    return float(m.relative_rotation_error(gt, pose)), float(m.relative_translation_error(gt, pose))


@pytest.mark.parametrize("pair, confirmed", [(WITNESSED, False), (CONFIRMED, True)])
def test_a_pair_every_earlier_step_refuses_is_registered_with_the_source_turned(registrar, scene, pair, confirmed):
    record = register(registrar, scene, pair)  # the defaults
    assert record.status == ACCEPTED and record.reason == "" and record.pose_source == TURN_SOURCE
    assert record.reverse_confirmed == confirmed
    rre, rte = errors(scene, pair, record.pose)
    assert rre < 6.0 and rte < 0.2  # 2.6-4.5 deg, 7-12 cm
    assert record.timings_ms["turn"] > 0 and record.timings_ms["fallback"] > 0 and record.timings_ms["rescale"] > 0
    assert record.covariance.shape == (6, 6) and np.isfinite(record.covariance).all()
    src = scene.fragment(pair[0])  # the record's result is the unturned source's
    assert np.allclose(record.result.pose, record.pose) and record.result.src_keypoints.shape[1] == 3
    assert np.abs(record.result.src_keypoints).max() <= np.abs(src).max() + 1e-3
    refused = register(registrar, scene, pair, turn_deg=0.0)
    assert refused.status == REJECTED and "turn" not in refused.timings_ms


def test_a_turned_pose_nothing_confirms_is_not_published(registrar, scene):
    record = register(registrar, scene, UNCONFIRMED)
    assert record.status == REJECTED and record.pose_source == "network"
    assert "; with the source turned about its y axis the network's poses are refused too (+60 deg: " in record.reason
    assert "-60 deg: accepted, but no second registration confirms it" in record.reason
    assert record.reason.index("fallback's pose is refused too") < record.reason.index("with the source turned")


def test_accepted_pairs_and_clouds_outside_sensor_frames_are_not_turned(registrar, scene):
    accepted = register(registrar, scene, (15, 0))  # a pair the network registers
    assert accepted.status == ACCEPTED and accepted.pose_source == "network" and "turn" not in accepted.timings_ms
    mapped = register(registrar, scene, CONFIRMED, sensor_frames=False)  # no camera axis to turn about
    assert "turn" not in mapped.timings_ms and mapped.pose_source != TURN_SOURCE


def test_the_vertical_axis_follows_the_frame_convention():
    rng = np.random.default_rng(0)
    ahead = rng.uniform([-1.0, -1.0, 0.5], [1.0, 1.0, 4.0], (500, 3))  # in front along z: an optical frame
    assert vertical_axis(ahead) == OPTICAL_VERTICAL == 1
    assert vertical_axis(ahead[:, [2, 0, 1]] * [1.0, -1.0, -1.0]) == BODY_VERTICAL == 2  # x forward, z up


def test_turns_and_the_untwisted_result():
    assert turned_headings(60.0) == (60.0, -60.0, 120.0, -120.0)
    turn = m.axis_rotation_pose(1, 90.0)
    assert np.allclose(turn[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 0.0, -1.0])  # about y: x onto -z
    rng = np.random.default_rng(1)
    pose = m.axis_rotation_pose(2, 20.0)
    pose[:3, 3] = [0.3, -0.2, 0.1]
    src = rng.normal(size=(8, 3)).astype(np.float32)
    turned = src @ turn[:3, :3].T.astype(np.float32)
    result = RegistrationResult(pose=pose, src_keypoints=turned, src_corr=turned @ pose[:3, :3].T + pose[:3, 3],
                                src_overlap=np.ones(8, np.float32), tgt_keypoints=src, tgt_corr=turned,
                                tgt_overlap=np.ones(8, np.float32), coarse_pose=pose, fitness=0.5)
    back = untwisted(result, turn)
    assert np.allclose(back.src_keypoints, src, atol=1e-6) and back.src_keypoints.dtype == np.float32
    assert np.allclose(back.tgt_corr, src, atol=1e-6)
    moved = src @ back.pose[:3, :3].T + back.pose[:3, 3]  # the unturned source under the untwisted pose
    assert np.allclose(moved, result.src_corr, atol=1e-5) and np.allclose(back.coarse_pose, back.pose)
    assert back.fitness == 0.5 and np.array_equal(back.src_corr, result.src_corr)
