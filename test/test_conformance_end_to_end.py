"""Conformance levels 2 and 3 (conformance README §5): our own preprocessing (canonical tie rule)
+ the network through the public ``Registrar`` API, on the raw demo inputs, with the synthetic
seed-1234 weights.

* level 2 (strict): vs ``<case>_canonical.npz`` - keypoints, predicted positions, overlap, pose;
* level 3 (loose):  vs ``<case>.npz`` (the reference's nanoflann tie order) - same quantities plus
  the last transformer layer's features.  ModelNet never truncates a neighbour list, so there the
  strict tolerances apply to level 3 as well.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from regtr_core.inference.registrar import Registrar

CASES = {"3dmatch": "3dmatch_pair0_seed1234", "modelnet": "modelnet_pair0_seed1234"}
STRICT = {"kp": 1e-5, "kp_warped": 5e-5, "overlap": 2e-5, "feats_cond": 3e-4, "rot_deg": 5e-3, "trans": 5e-5}
# README §5, check 3 (3DMatch): suggested bounds; feats_cond is not listed there: observed 0.023,
# bound 0.1 (feats_enc is expected to move by ~0.3).
LOOSE = {"kp": 1e-5, "kp_warped": 0.05, "overlap": 0.01, "feats_cond": 0.1, "rot_deg": 1.0, "trans": 0.01}


def rotation_angle_deg(r1: np.ndarray, r2: np.ndarray) -> float:
    frob = np.linalg.norm(np.asarray(r1, np.float64) - np.asarray(r2, np.float64))
    return float(np.degrees(2.0 * np.arcsin(min(1.0, frob / (2.0 * np.sqrt(2.0))))))


@pytest.fixture(scope="module", params=sorted(CASES))
def run(request, shared_dir, conformance_weights):
    """One registration per config through the public API; the last transformer layer's features
    are captured with a forward hook on the cross-encoder."""
    name = request.param
    expected = shared_dir / "conformance" / "expected"
    canonical = np.load(expected / f"{CASES[name]}_canonical.npz")
    reference = np.load(expected / f"{CASES[name]}.npz")
    registrar = Registrar.from_checkpoint(conformance_weights(name), config=name, device="cpu")
    captured = {}
    hook = registrar.model.transformer_encoder.register_forward_hook(
        lambda _m, _inp, out: captured.__setitem__("feats", out))
    torch.set_num_threads(2)
    try:
        result = registrar.register(canonical["src_xyz"], canonical["tgt_xyz"])
    finally:
        hook.remove()
    feats = {side: captured["feats"][i][-1, :, 0].numpy() for i, side in enumerate(("src", "tgt"))}
    return name, result, feats, canonical, reference


def compare(result, feats, expected, tol) -> None:
    for side in ("src", "tgt"):
        ours_kp = getattr(result, f"{side}_keypoints")
        ref_kp = expected[f"{side}_kp"]
        assert ours_kp.shape == ref_kp.shape, f"{side}: {len(ours_kp)} keypoints, expected {len(ref_kp)}"
        dist, idx = cKDTree(ref_kp).query(ours_kp)
        assert dist.max() <= tol["kp"], f"{side} keypoints differ by {dist.max():.3g} m"
        assert len(np.unique(idx)) == len(idx), f"{side} keypoint matching is not one-to-one"
        checks = {"kp_warped": getattr(result, f"{side}_corr"), "overlap": getattr(result, f"{side}_overlap")}
        if f"{side}_feats_cond" in expected.files:
            checks["feats_cond"] = feats[side]
        for key, ours in checks.items():
            diff = np.abs(ours - expected[f"{side}_{key}"][idx]).max()
            assert diff <= tol[key], f"{side}_{key}: max abs diff {diff:.3g} > {tol[key]}"
    pose = result.pose
    ref = expected["pose_4x4"].astype(np.float64)
    rot = rotation_angle_deg(pose[:3, :3], ref[:3, :3])
    trans = np.abs(pose[:3, 3] - ref[:3, 3]).max()
    assert rot <= tol["rot_deg"] and trans <= tol["trans"], f"pose differs by {rot:.3g} deg, {trans:.3g} m"


def test_level2_canonical_strict(run):
    _, result, feats, canonical, _ = run
    compare(result, feats, canonical, STRICT)


def test_level3_reference(run):
    name, result, feats, _, reference = run
    compare(result, feats, reference, STRICT if name == "modelnet" else LOOSE)


def test_pyramid_sizes_and_result_metadata(run):
    _, result, _, canonical, _ = run
    coarse = canonical["stack_lengths"][-1].tolist()
    assert [len(result.src_keypoints), len(result.tgt_keypoints)] == coarse
    assert result.scale == 1.0
    assert result.pose.dtype == np.float64 and result.pose.shape == (4, 4)
    assert {"preprocess", "total"} <= set(result.timings_ms)
