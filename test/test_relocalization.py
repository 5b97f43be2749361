"""regtr_core.inference.relocalization with the bundled RGB-D weights on real fragments of a 3DMatch test scene
(3dmatch_real, mit_lab_hj 33, 37, 36; ground truth from the scene's fragment poses): a sweep against a reference
cloud, and against the keyframe of a running local-map odometry whose keyframe is not at the identity, without
changing the odometry."""
from __future__ import annotations

import numpy as np
import pytest

from regtr_core.evaluation import metrics
from regtr_core.inference import relocalization
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import ACCEPTED, INVALID, Cloud

SCENE, FIRST, SECOND, SWEEP = "sun3d-mit_lab_hj-lab_hj_tea_nov_2_2012_scan1_erika", 33, 37, 36
SEC = 1_000_000_000


@pytest.fixture(scope="module")
def scene(real_scene):
    return real_scene(SCENE)


@pytest.fixture(scope="module")
def registrar():
    import torch

    from regtr_core.inference.registrar import Registrar

    torch.set_num_threads(1)
    return Registrar.default(profile="rgbd", device="cpu")


def _close(pose: np.ndarray, truth: np.ndarray) -> bool:
    return metrics.relative_rotation_error(truth, pose) < 5.0 and metrics.relative_translation_error(truth, pose) < 0.1


def test_against_reference_is_the_pair_registration(scene, registrar):
    pipeline = Pipeline(registrar, PipelineConfig())
    record = relocalization.against_reference(pipeline, Cloud(scene.fragment(SWEEP), 3 * SEC, "cam"),
                                              Cloud(scene.fragment(FIRST), 0, "map"))
    assert record.status == ACCEPTED, record.reason
    assert (record.source_frame, record.target_frame, record.odometry) == ("cam", "map", None)
    assert _close(record.pose, scene.relative_pose(FIRST, SWEEP))
    text = relocalization.describe(record, "map", record.pose, "cam")
    assert text.startswith(f"accepted: pose of cam in map at stamp {3 * SEC}: xyz [") and "quaternion [" in text


def test_against_keyframe_composes_with_the_keyframe_pose_and_leaves_the_odometry(scene, registrar):
    pipeline = Pipeline(registrar, PipelineConfig())  # local-map odometry, as the node runs it
    fresh = relocalization.against_keyframe(pipeline, Cloud(scene.fragment(SWEEP), 3 * SEC, "cam"))
    assert fresh.status == INVALID and "no odometry keyframe" in fresh.reason
    for stamp, fragment in ((1, FIRST), (2, SECOND)):
        assert pipeline.odometry_step(Cloud(scene.fragment(fragment), stamp * SEC, "cam")).status in ("initial",
                                                                                                       ACCEPTED)
    keyframe, last = pipeline.frames.chain.reference, pipeline.frames.chain.last
    assert keyframe.stamp_ns == 2 * SEC and not np.allclose(keyframe.pose, np.eye(4))  # the second scan

    itself = relocalization.against_keyframe(pipeline, keyframe.payload[0])
    assert itself.status == INVALID and "not newer than the odometry's keyframe" in itself.reason
    assert relocalization.describe(itself, "", None, "").startswith("invalid: the newest sweep")

    record = relocalization.against_keyframe(pipeline, Cloud(scene.fragment(SWEEP), 3 * SEC, "cam"))
    assert record.status == ACCEPTED, record.reason
    assert _close(record.pose, scene.relative_pose(SECOND, SWEEP))  # the pair: sweep -> keyframe scan
    state = record.odometry
    assert _close(state.pose, scene.relative_pose(FIRST, SWEEP))  # odom = the first scan's frame
    assert (state.stamp_ns, state.status, state.keyframe) == (3 * SEC, "relocalized", False)
    assert np.all(np.isfinite(state.covariance)) and np.trace(state.covariance) >= np.trace(keyframe.covariance)
    assert pipeline.frames.chain.reference is keyframe and pipeline.frames.chain.last is last  # odometry unchanged
