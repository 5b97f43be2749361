"""regtr_core.inference.pipeline with a real Registrar (ModelNet conformance weights): validation, subsampling,
acceptance rule, record contents, odometry chaining and message conversion."""
import time

import numpy as np
import pytest

from regtr_core.inference.acceptance import RULE_OFF
from regtr_core.errors import RegistrationInputError
from regtr_core.inference.pipeline import Pipeline
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import ACCEPTED, INITIAL, INVALID, REJECTED, Cloud
from regtr_core.inference.subsample import subsample
from regtr_ros.messages import cloud_from_msg

SEC = 1_000_000_000
OPEN = PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0)
# the network on every scan (the local-map default is tested in test_local_map_odometry.py)
S2S = dict(odometry_method="scan_to_scan")


@pytest.fixture(scope="module")
def registrar(conformance_weights):
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(2)
    return Registrar.from_checkpoint(conformance_weights("modelnet"), config="modelnet")


@pytest.fixture(scope="module")
def clouds(shared_dir):
    z = np.load(shared_dir / "conformance" / "expected" / "modelnet_pair0_seed1234.npz")
    return z["src_xyz"][::2].copy(), z["tgt_xyz"][::2].copy()


def test_prepare_filters_and_subsamples():
    rng = np.random.default_rng(0)
    pipe = Pipeline(None, PipelineConfig(max_points=100))
    xyz = rng.normal(size=(300, 3)).astype(np.float32)
    xyz[:10] = np.nan
    xyz[10, 1] = np.inf
    out = pipe.prepare(Cloud(xyz, 0, "f"))
    assert out.shape == (100, 3) and np.isfinite(out).all()
    assert (out[:, None] == xyz[None]).all(-1).any(1).all()  # rows of the input
    again = Pipeline(None, PipelineConfig(max_points=100)).prepare(Cloud(xyz, 0, "f"))
    np.testing.assert_array_equal(out, again)  # seeded
    for bad in (np.zeros((0, 3), np.float32), np.full((50, 3), np.nan, np.float32), np.zeros((5, 3), np.float32),
                np.zeros((50, 2), np.float32), np.zeros((50, 3), np.int32)):
        with pytest.raises(RegistrationInputError):
            pipe.prepare(Cloud(bad, 0, "f"))


def test_voxel_subsample_spreads_points():
    rng = np.random.default_rng(1)
    dense = rng.normal(0, 0.01, (5000, 3))            # a dense blob ...
    sparse = rng.uniform(-1, 1, (200, 3))             # ... and a sparse shell
    xyz = np.concatenate([dense, sparse]).astype(np.float32)
    out = subsample(xyz, 300, "voxel", rng)
    assert 0 < out.shape[0] <= 300
    # the voxel grid keeps far more of the sparse part than a uniform draw (~11 points) would
    assert np.count_nonzero(np.abs(out).max(1) > 0.1) > 100
    assert subsample(xyz, 0, "voxel", rng) is xyz


def test_voxel_subsample_keeps_close_to_max_points_on_surfaces():
    """A long thin street-like slab (mostly a surface): the grid must not collapse to a few cells."""
    rng = np.random.default_rng(2)
    xyz = np.column_stack([np.linspace(-90, 100, 25000), rng.uniform(-8, 30, 25000),
                           rng.uniform(-2, 3, 25000)]).astype(np.float32)
    for limit in (20000, 5000, 300):
        out = subsample(xyz, limit, "voxel", rng)
        assert 0.9 * limit <= out.shape[0] <= limit, (limit, out.shape[0])
        rows = np.searchsorted(xyz[:, 0], out[:, 0])  # x is sorted and distinct: rows of the input
        np.testing.assert_array_equal(xyz[rows], out)
        assert (np.diff(rows) > 0).all()  # original order kept
    dup = np.repeat(xyz[:10], 100, axis=0)  # 1000 rows, 10 distinct points
    assert subsample(dup, 50, "voxel", rng).shape[0] == 10
    flat = np.zeros((100, 3), np.float32)  # zero extent
    assert subsample(flat, 50, "voxel", rng).shape[0] == 1


def test_config_validation():
    for kwargs in ({"max_points": -1}, {"subsample": "grid"}, {"min_confidence": 2.0}, {"min_points": 0},
                   {"odometry_fallback": "x"}, {"keyframe_min_rotation_deg": -1.0}):
        with pytest.raises(ValueError):
            PipelineConfig(**kwargs)


def test_register_pair_records(registrar, clouds):
    src, tgt = clouds
    pipe = Pipeline(registrar, OPEN)
    received = time.monotonic_ns()
    rec = pipe.register_pair(Cloud(src, 5 * SEC, "a", received), Cloud(tgt, 5 * SEC + 7, "b", received))
    assert rec.status == ACCEPTED and rec.accepted and rec.reason == ""
    assert (rec.source_stamp_ns, rec.source_frame, rec.target_stamp_ns, rec.target_frame) == (5 * SEC, "a", 5 * SEC + 7, "b")
    np.testing.assert_allclose(rec.pose, registrar.register(src, tgt).pose, atol=1e-6)
    assert rec.covariance.shape == (6, 6) and np.all(np.linalg.eigvalsh(rec.covariance) > 0)
    assert 0.0 <= rec.confidence <= 1.0 and rec.detail.score == rec.confidence
    assert {"prepare", "register", "confidence", "total", "registrar/backbone"} <= set(rec.timings_ms)
    assert rec.latency_ms >= rec.timings_ms["total"] > 0
    assert (rec.num_source_points, rec.num_target_points) == (len(src), len(tgt))

    strict = Pipeline(registrar, PipelineConfig(min_confidence=1.0))
    rej = strict.register_pair(Cloud(src, 0, "a"), Cloud(tgt, 0, "b"))
    assert rej.status == REJECTED and not rej.accepted and "min_confidence" in rej.reason
    assert rej.result is not None and rej.pose is not None
    by_inliers = Pipeline(registrar, PipelineConfig(min_confidence=0.0, min_inlier_keypoints=10 ** 6))
    assert "min_inlier_keypoints" in by_inliers.register_pair(Cloud(src, 0, "a"), Cloud(tgt, 0, "b")).reason


def test_invalid_inputs_give_records(registrar, clouds):
    src, _ = clouds
    pipe = Pipeline(registrar, OPEN)
    for bad in (np.zeros((0, 3), np.float32), np.full((40, 3), np.nan, np.float32), np.ones((40, 3), np.float32)):
        rec = pipe.register_pair(Cloud(src, 0, "a"), Cloud(bad, 0, "b"))
        assert rec.status == INVALID and rec.reason.startswith("invalid input") and rec.result is None
        assert rec.pose is None and "total" in rec.timings_ms


def test_odometry_steps(registrar, clouds):
    src, tgt = clouds
    pipe = Pipeline(registrar, PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0, odometry_fallback="hold",
                                              **S2S))
    first = pipe.odometry_step(Cloud(src, 1 * SEC, "lidar"))
    assert first.status == INITIAL and np.allclose(first.odometry.pose, np.eye(4))
    second = pipe.odometry_step(Cloud(tgt, 2 * SEC, "lidar"))
    assert second.status == ACCEPTED and second.target_stamp_ns == 1 * SEC
    np.testing.assert_allclose(second.odometry.pose, registrar.register(tgt, src).pose, atol=1e-6)
    stale = pipe.odometry_step(Cloud(src, 2 * SEC, "lidar"))
    assert stale.status == INVALID and "not after" in stale.reason and stale.odometry is None
    empty = pipe.odometry_step(Cloud(np.zeros((0, 3), np.float32), 3 * SEC, "lidar"))
    assert empty.status == INVALID
    pipe.config = PipelineConfig(min_confidence=1.0, **S2S)
    held = pipe.odometry_step(Cloud(src, 4 * SEC, "lidar"))
    assert held.status == REJECTED and held.odometry.status == "held"
    np.testing.assert_allclose(held.odometry.pose, second.odometry.pose)
    assert np.all(np.diag(held.odometry.covariance) > np.diag(second.odometry.covariance))  # inflated
    pipe.reset()
    assert pipe.odometry_step(Cloud(src, 5 * SEC, "lidar")).status == INITIAL


def test_odometry_prior_makes_acceptance_geometric(registrar, clouds):
    """From the third scan on the constant-velocity prediction is refined next to the network's pose
    and the confidence is the ICP inlier fraction; ``odometry_prior=none`` keeps the network's rule."""
    src, tgt = clouds
    for prior in ("constant_velocity", "none"):
        pipe = Pipeline(registrar, PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0, refine="on",
                                                  odometry_prior=prior, **RULE_OFF, **S2S))
        records = [pipe.odometry_step(Cloud(xyz, (k + 1) * SEC, "lidar")) for k, xyz in enumerate((src, tgt, src))]
        assert [r.status for r in records] == [INITIAL, ACCEPTED, ACCEPTED]
        second, third = records[1:]
        assert second.confidence == second.detail.score  # no velocity yet: no prior
        if prior == "none":
            assert third.confidence == third.detail.score and third.result.pose_source == "network"
        else:
            assert third.confidence == pytest.approx(third.result.fitness)
    with pytest.raises(ValueError, match="odometry_prior"):
        PipelineConfig(odometry_prior="psychic")


def test_odometry_prior_needs_a_registrar_that_takes_a_guess(registrar, clouds):
    """A duck-typed registrar without ``initial_guess`` keeps working in odometry mode (no prior)."""
    class PlainRegistrar:
        config = registrar.config

        def register(self, src, tgt, voxel_size=None, refine=None):
            return registrar.register(src, tgt, voxel_size=voxel_size, refine=refine)

    src, tgt = clouds
    pipe = Pipeline(PlainRegistrar(), PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0, refine="on",
                                                   **RULE_OFF, **S2S))
    records = [pipe.odometry_step(Cloud(xyz, (k + 1) * SEC, "lidar")) for k, xyz in enumerate((src, tgt, src))]
    assert [r.status for r in records] == [INITIAL, ACCEPTED, ACCEPTED]
    assert records[2].confidence == records[2].detail.score


def test_bundled_model_odometry_on_the_sequence_bag(repo_root, tmp_path):
    """The bundled weights with the default local-map odometry on the held-out LiDAR sequence fixture:
    every frame step within RRE < 15 deg / RTE < 0.3 m (26 % with the network's scan-to-scan pose alone)."""
    import json

    from regtr_ros.cli import evaluate

    out = tmp_path / "ev"
    assert evaluate.main([str(repo_root / "bags" / "synthetic_sequence"), "--mode", "odometry", "--gt-tf",
                          "--limit", "10", "--out", str(out), "--no-progress"]) == 0
    rows = (out / "frames.csv").read_text().splitlines()
    header = rows[0].split(",")
    steps = [dict(zip(header, r.split(","))) for r in rows[2:]]
    good = [float(r["rpe_rot_deg"]) < 15 and float(r["rpe_trans_m"]) < 0.3 for r in steps]
    assert all(good), steps
    assert json.loads((out / "summary.json").read_text())["statuses"].get("accepted", 0) == len(steps)


def test_cloud_from_msg(clouds):
    pytest.importorskip("sensor_msgs")
    from msg_tools.errors import PointCloudFormatError
    from regtr_ros.live import cloud_msg

    src, _ = clouds
    msg = cloud_msg(src, 3 * SEC + 5, "cam")
    cloud = cloud_from_msg(msg, 16, received_ns=42)
    np.testing.assert_array_equal(cloud.xyz, src)
    assert (cloud.stamp_ns, cloud.frame_id, cloud.received_ns) == (3 * SEC + 5, "cam", 42)
    with pytest.raises(RegistrationInputError):
        cloud_from_msg(msg, len(src) + 1)
    msg.point_step = 7
    with pytest.raises(PointCloudFormatError):
        cloud_from_msg(msg, 16)


def test_refine_parameter_reaches_the_registrar(registrar, clouds):
    src, tgt = clouds
    auto = Pipeline(registrar, OPEN).register_pair(Cloud(src, 0, "s"), Cloud(tgt, 0, "t"))
    forced = Pipeline(registrar, PipelineConfig(min_confidence=0.0, min_inlier_keypoints=0, refine="on")
                      ).register_pair(Cloud(src, 0, "s"), Cloud(tgt, 0, "t"))
    assert "registrar/refine" not in auto.timings_ms and "registrar/refine" in forced.timings_ms
    with pytest.raises(ValueError, match="refine"):
        PipelineConfig(refine="maybe")


def test_sensor_frames_false_keeps_free_space_out_of_the_polish(registrar, clouds, monkeypatch):
    """``sensor_frames: false`` (clouds in a map frame) reaches the registrar: the free-space test then runs once
    per pair (the reported evidence) instead of once per ICP run and once more. The rule's own switch-off
    (``max_free_space_violation: 1.0``, as the calibration runs) leaves the polish as it is."""
    import regtr_core.inference.registrar as registrar_module

    calls = []
    real = registrar_module.FreeSpaceTest.__call__
    monkeypatch.setattr(registrar_module.FreeSpaceTest, "__call__",
                        lambda self, pose: calls.append(1) or real(self, pose))
    src, tgt = clouds
    base = dict(min_confidence=0.0, min_inlier_keypoints=0, refine="on")
    Pipeline(registrar, PipelineConfig(**base)).register_pair(Cloud(src, 0, "s"), Cloud(tgt, 0, "t"))
    in_frames, calls[:] = len(calls), []
    Pipeline(registrar, PipelineConfig(**base, max_free_space_violation=1.0)).register_pair(
        Cloud(src, 0, "s"), Cloud(tgt, 0, "t"))
    rule_off, calls[:] = len(calls), []
    Pipeline(registrar, PipelineConfig(**base, sensor_frames=False)).register_pair(
        Cloud(src, 0, "s"), Cloud(tgt, 0, "t"))
    assert in_frames >= 2 and rule_off == in_frames and len(calls) == 1
