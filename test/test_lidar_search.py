"""Pair mode on real LiDAR sweeps far apart and at any yaw (docs/ACCEPTANCE.md, "Outdoor pairs: the search"): with
the defaults, ``PairRegistration.register_pair`` turns the source to four headings, searches around each network
pose along the target's axes and diagonals and accepts the winner by the rule, including its margin over poses found
elsewhere.
Real Ouster keyframes of Riverside02 (lidar_keyframes, no model was trained on them; one test takes a Livox HKU_MB
pair), pairs 10-30 m apart with a uniform random yaw of the source, labels checked by ICP
(regtr_core.evaluation.lidar_pairs)."""
from __future__ import annotations

import numpy as np
import pytest

from regtr_core.evaluation import metrics

pytestmark = pytest.mark.timeout(600)  # ends by itself (~1 min); backstop
RIVERSIDE = "new_Riverside02_bag_281"


@pytest.fixture(scope="module")
def riverside_pairs(shared_dir):
    from regtr_core.evaluation.lidar_pairs import build_pairs
    from regtr_core.evaluation.lidar_sequences import load_lidar_sequence

    folder = shared_dir / "data" / "lidar_keyframes"
    if not (folder / f"{RIVERSIDE}.npz").is_file():
        pytest.skip("../shared/data/lidar_keyframes is not available")
    sequence = load_lidar_sequence(folder, RIVERSIDE)
    pairs = build_pairs(sequence, 10.0, 30.0, limit=8, random_yaw=True, show_progress=False).verified
    assert len(pairs) >= 3 and max(abs(p.yaw_deg) for p in pairs) > 100.0  # far apart, turned far
    return sequence, pairs


def _register(registrar, config, src, tgt):
    from regtr_core.inference.pair_registration import PairRegistration
    from regtr_core.inference.records import Cloud

    return PairRegistration(registrar, config).register_pair(Cloud(src, 0, "lidar"), Cloud(tgt, 0, "lidar"))


def test_pair_mode_registers_far_apart_turned_sweeps(riverside_pairs):
    from regtr_core import Registrar
    from regtr_core.inference.pair_registration import SEARCH_SOURCE
    from regtr_core.inference.pipeline_config import PipelineConfig

    sequence, pairs = riverside_pairs
    registrar = Registrar.default()  # profile auto: the lidar model for these sweeps
    for pair in pairs:
        src, tgt = pair.clouds(sequence)
        record = _register(registrar, PipelineConfig(), src, tgt)
        assert record.accepted and record.pose_source == SEARCH_SOURCE, (pair, record.reason)
        assert metrics.relative_rotation_error(pair.pose_gt, record.pose) < 5.0, pair
        assert metrics.relative_translation_error(pair.pose_gt, record.pose) < 2.0, pair
        assert np.isfinite(record.result.rival_margin) and "search" in record.timings_ms
        # without the search the network alone gets none of these right: it does not turn them
        alone = _register(registrar, PipelineConfig(search_headings=1), src, tgt)
        assert metrics.relative_rotation_error(pair.pose_gt, alone.pose) > 5.0 or (
            metrics.relative_translation_error(pair.pose_gt, alone.pose) > 2.0), pair


def test_the_search_refuses_a_sweep_of_another_place(shared_dir, riverside_pairs):
    from msg_tools.real_sweeps import kitti360_sweeps
    from regtr_core import Registrar
    from regtr_core.inference.pipeline_config import PipelineConfig

    if not (shared_dir / "data" / "kitti360_sweeps").is_dir():
        pytest.skip("../shared/data/kitti360_sweeps is not available")
    sequence, pairs = riverside_pairs
    record = _register(Registrar.default(), PipelineConfig(), kitti360_sweeps(shared_dir, 1)[0],
                       sequence.scans[pairs[0].tgt])
    assert record.status == "rejected" and record.reason, record.pose_source


def test_a_near_tie_along_the_street_is_decided_by_the_finer_free_space(riverside_pairs):
    """Riverside02 keyframes 8 -> 15 (24 m apart, turned by 96 deg): the search ends at the right pose and at one
    22 m along the street that nearly ties with it (their fits of all points differ by about 0.001, their fits off the
    ground by about 0.04), within the near-tie band. The near-tie choice (regtr_core.inference.near_ties) returns
    the right one, and the rule still refuses it: its margin over the other is below the band, and the band is
    below min_rival_margin."""
    from regtr_core import Registrar
    from regtr_core.evaluation.lidar_pairs import checked_pair
    from regtr_core.inference.pair_registration import NEAR_TIE_BAND
    from regtr_core.inference.pipeline_config import PipelineConfig

    sequence, _ = riverside_pairs
    pair = checked_pair(sequence, 8, 15, random_yaw=True, seed=0)
    assert pair.verdict.verified and abs(pair.yaw_deg) > 90.0
    record = _register(Registrar.default(), PipelineConfig(), *pair.clouds(sequence))
    assert metrics.relative_rotation_error(pair.pose_gt, record.pose) < 5.0
    assert metrics.relative_translation_error(pair.pose_gt, record.pose) < 2.0
    assert record.status == "rejected" and "rival margin" in record.reason, record.reason
    assert abs(record.result.rival_margin) < NEAR_TIE_BAND < record.result.acceptance["min_rival_margin"]


def test_the_diagonal_moves_reach_a_sweep_placed_off_both_axes(shared_dir, monkeypatch):
    """HKU_MB keyframes 159 -> 19 (Livox, 20 m apart at about 25 deg to the sensor's x axis, source turned by 103
    deg): every heading's network pose is 16 level-0 voxels short along x and y at once. The axis moves alone end
    13 m off; the diagonal moves (SEARCH_DIAGONAL_OFFSETS_VOXELS) reach the right pose, which the rule accepts."""
    from regtr_core import Registrar
    from regtr_core.evaluation.lidar_pairs import checked_pair
    from regtr_core.evaluation.lidar_sequences import load_lidar_sequence
    from regtr_core.inference import pair_registration
    from regtr_core.inference.pipeline_config import PipelineConfig

    path = shared_dir / "data" / "lidar_keyframes" / "HKU_MB_2020-09-20-13-34-51_bag.npz"
    if not path.is_file():
        pytest.skip("../shared/data/lidar_keyframes is not available")
    sequence = load_lidar_sequence(path.parent, path.stem)
    pair = checked_pair(sequence, 19, 159, random_yaw=True, seed=0)
    assert pair.verdict.verified and abs(pair.yaw_deg) > 90.0
    registrar = Registrar.default()

    def errors() -> tuple[float, float, str]:
        record = _register(registrar, PipelineConfig(), *pair.clouds(sequence))
        return (metrics.relative_rotation_error(pair.pose_gt, record.pose),
                metrics.relative_translation_error(pair.pose_gt, record.pose), record.status)

    rre, rte, status = errors()
    assert rre < 5.0 and rte < 2.0 and status == "accepted", (rre, rte, status)
    monkeypatch.setattr(pair_registration, "SEARCH_DIAGONAL_OFFSETS_VOXELS", ())
    rre, rte, _ = errors()
    assert rre > 5.0 or rte > 2.0, (rre, rte)


def test_the_search_scores_what_stands_off_the_ground(riverside_pairs, monkeypatch):
    """Riverside02 keyframes 14 -> 4 (30 m apart on a straight road, source turned by 115 deg; the second held-out
    draw, seed 1): scored by the fit of all points, the search lays the source onto the target's own sensor position,
    where the two ground discs and road sides coincide (29 m off); scored by the fit of the points off the ground
    (regtr_core.inference.off_ground), it ends at the right pose."""
    from regtr_core import Registrar
    from regtr_core.evaluation.lidar_pairs import checked_pair
    from regtr_core.inference import off_ground
    from regtr_core.inference.pipeline_config import PipelineConfig

    sequence, _ = riverside_pairs
    pair = checked_pair(sequence, 4, 14, random_yaw=True, seed=1)
    assert pair.verdict.verified and pair.distance_m > 25.0 and abs(pair.yaw_deg) > 90.0
    registrar = Registrar.default()

    def translation_error() -> float:
        record = _register(registrar, PipelineConfig(), *pair.clouds(sequence))
        assert metrics.relative_rotation_error(pair.pose_gt, record.pose) < 5.0
        return metrics.relative_translation_error(pair.pose_gt, record.pose)

    assert translation_error() < 2.0
    monkeypatch.setattr(off_ground, "MIN_POINTS", np.inf)  # no sweep has enough: every point scores
    assert translation_error() > 20.0


@pytest.mark.parametrize("holes", [False, True], ids=["flat", "flat_with_nan_rows"])
def test_the_search_refuses_degenerate_outdoor_input_with_a_reason(holes):
    """An 80 m flat ground patch against itself (no structure to fix the translation; half the source rows NaN in
    one case) goes through the search and is refused with the rule's reason, never raised."""
    from regtr_core import Registrar
    from regtr_core.inference.pair_registration import SEARCH_SOURCE
    from regtr_core.inference.pipeline_config import PipelineConfig

    rng = np.random.default_rng(0)
    ground = np.c_[rng.uniform(-40.0, 40.0, (3000, 2)), np.zeros(3000)].astype(np.float32)
    source = ground.copy()
    if holes:
        source[::2] = np.nan
    record = _register(Registrar.default(), PipelineConfig(), source, ground)
    assert record.status == "rejected" and record.pose_source == SEARCH_SOURCE
    assert "translation conditioning" in record.reason, record.reason
