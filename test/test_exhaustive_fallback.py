"""Pair mode's exhaustive last step (regtr_core.inference.pair_registration, step 8; ``exhaustive_iterations``, off
by default) on a real 3DMatch pair of the held-back train scene: a pair that every other step refuses is registered
by FPFH + RANSAC at the baseline's budget, polished and judged by the same rule, and the record says so."""
from __future__ import annotations

import numpy as np
import pytest

from regtr_core.evaluation import metrics as m
from regtr_core.inference.feature_ransac import LITERATURE_RANSAC_ITERATIONS
from regtr_core.inference.pair_registration import EXHAUSTIVE_SOURCE
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import ACCEPTED, REJECTED
from validation_pairs import bundled_registrar, register_fragments, validation_scene

#: a 3DMatch pair (source, target) of the validation scene (validation_pairs.SCENE) whose network, rescaled, fallback
#: and turned poses are all refused, and that FPFH + RANSAC with 4 000 000 hypotheses registers
EXHAUSTIVE = (52, 49)

scene, registrar = validation_scene, bundled_registrar  # the module's fixtures
register = register_fragments  # pair mode with the defaults and the test's config


def test_a_pair_every_other_step_refuses_is_registered_by_the_exhaustive_step(registrar, scene):
    refused = register(registrar, scene, EXHAUSTIVE)  # the defaults: the step is off
    assert refused.status == REJECTED and "exhaustive" not in refused.timings_ms
    assert EXHAUSTIVE_SOURCE not in refused.reason
    record = register(registrar, scene, EXHAUSTIVE, exhaustive_iterations=LITERATURE_RANSAC_ITERATIONS)
    assert record.status == ACCEPTED and record.reason == "" and record.pose_source == EXHAUSTIVE_SOURCE
    gt = scene.relative_pose(EXHAUSTIVE[1], EXHAUSTIVE[0])
    assert m.relative_rotation_error(gt, record.pose) < 5.0 and m.relative_translation_error(gt, record.pose) < 0.15
    assert record.timings_ms["exhaustive"] > 0 and record.timings_ms["turn"] > 0  # the last step
    assert record.result.pose_source == EXHAUSTIVE_SOURCE and record.covariance.shape == (6, 6)
    assert np.isfinite(record.covariance).all() and record.confidence == pytest.approx(record.result.fitness)



def test_a_refused_exhaustive_pose_says_so(registrar, scene):
    record = register(registrar, scene, EXHAUSTIVE, exhaustive_iterations=LITERATURE_RANSAC_ITERATIONS,
                      min_fitness=1.0, agreed_min_fitness=1.0, confirmed_max_inlier_rms=0.0)  # no pose passes
    assert record.status == REJECTED and record.timings_ms["exhaustive"] > 0
    refused = f"; the {EXHAUSTIVE_SOURCE} fallback's pose is refused too: "
    assert refused in record.reason
    assert record.reason.index("; the fpfh_sc2 fallback's pose is refused too: ") < record.reason.index(refused)


def test_the_exhaustive_budget_is_checked():
    assert PipelineConfig().exhaustive_iterations == 0
    with pytest.raises(ValueError, match="exhaustive_iterations"):
        PipelineConfig(exhaustive_iterations=-1)


def test_regtr_exhaustive_is_pair_mode_with_the_baselines_budget(registrar):
    from regtr_core.evaluation.baselines import make_pair_method
    from regtr_core.evaluation.baselines.fpfh_ransac import FpfhRansac

    method = make_pair_method("regtr_exhaustive", registrar=registrar)
    assert method.name == "regtr_exhaustive" and method.pair_mode
    assert method.pipeline == {"exhaustive_iterations": LITERATURE_RANSAC_ITERATIONS}
    assert LITERATURE_RANSAC_ITERATIONS == FpfhRansac().max_iteration == 4_000_000
