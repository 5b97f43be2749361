"""Conformance level 1 ("network only", conformance README §5): the reference's own pyramid and
neighbour tables (``<case>_kpconv_meta.npz``) are injected, the synthetic seed-1234 weights are
loaded strictly, and every output is compared with ``<case>.npz`` within the README tolerances."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from regtr_core.inference.checkpoint import load_checkpoint
from regtr_core.inference.preprocess import Pyramid

CASES = {"3dmatch": "3dmatch_pair0_seed1234", "modelnet": "modelnet_pair0_seed1234"}
HEAD_ROWS = 128

# README §5 tolerances (absolute, after keypoint matching)
TOL = {"kp": 1e-5, "feats_enc": 5e-3, "feats_proj": 3e-3, "feats_cond": 3e-4, "kp_warped": 5e-5,
       "overlap": 2e-5, "rot_deg": 5e-3, "trans": 5e-5, "head_rel": 1e-4}


def pyramid_from_meta(path: Path) -> Pyramid:
    """Pyramid from a ``<case>_kpconv_meta.npz`` (reference tables, global int32 indices)."""
    meta = np.load(path)
    levels = meta["stack_lengths"].shape[0]

    def table(key: str) -> torch.Tensor:
        return torch.from_numpy(meta[key].astype(np.int64))

    return Pyramid(points=[torch.from_numpy(meta[f"points_l{l}"]) for l in range(levels)],
                   neighbors=[table(f"neighbors_l{l}") for l in range(levels)],
                   pools=[table(f"pools_l{l}") for l in range(levels - 1)],
                   lengths=[torch.from_numpy(meta["stack_lengths"][l].astype(np.int64)) for l in range(levels)])


def rotation_angle_deg(r1: np.ndarray, r2: np.ndarray) -> float:
    """Angle of r1^T r2 in degrees, from ||r1 - r2||_F = 2 sqrt(2) sin(angle / 2) (well conditioned
    for tiny angles, unlike arccos of the trace)."""
    frob = np.linalg.norm(r1.astype(np.float64) - r2.astype(np.float64))
    return float(np.degrees(2.0 * np.arcsin(min(1.0, frob / (2.0 * np.sqrt(2.0))))))


@pytest.fixture(scope="module", params=sorted(CASES))
def run(request, shared_dir, conformance_weights):
    name = request.param
    expected_dir = shared_dir / "conformance" / "expected"
    model = load_checkpoint(conformance_weights(name), config=name).model
    pyramid = pyramid_from_meta(expected_dir / f"{CASES[name]}_kpconv_meta.npz")
    heads: dict[int, torch.Tensor] = {}
    hooks = [model.kpf_encoder.encoder_blocks[i].register_forward_hook(
        lambda _m, _inp, out, i=i: heads.__setitem__(i, out)) for i in (0, 1)]
    torch.set_num_threads(2)
    with torch.inference_mode():
        out = model(pyramid, batch_size=1)
    for h in hooks:
        h.remove()
    n_src0 = int(pyramid.lengths[0][0])
    return name, out, heads, n_src0, np.load(expected_dir / f"{CASES[name]}.npz")


def _matched(out: dict, exp, side: str) -> np.ndarray:
    """Index into the expected arrays for each of our keypoints (nearest expected keypoint)."""
    ours = out[f"{side}_kp"][0].numpy()
    ref = exp[f"{side}_kp"]
    assert ours.shape == ref.shape, f"{side} keypoint count {ours.shape[0]} != {ref.shape[0]}"
    dist, idx = cKDTree(ref).query(ours)
    assert dist.max() <= TOL["kp"], f"{side} keypoints differ by {dist.max():.3g} m"
    assert len(np.unique(idx)) == len(idx), f"{side} keypoint matching is not one-to-one"
    return idx


@pytest.mark.parametrize("side", ["src", "tgt"])
def test_per_keypoint_outputs(run, side):
    _, out, _, _, exp = run
    idx = _matched(out, exp, side)
    checks = {
        "feats_enc": out[f"{side}_feat_enc"][0],
        "feats_proj": out[f"{side}_feat_un"][0],
        "feats_cond": out[f"{side}_feat"][0][-1],
        "kp_warped": out[f"{side}_kp_warped"][0][-1],
        "overlap": torch.sigmoid(out[f"{side}_overlap"][0][-1, :, 0]),
    }
    for key, ours in checks.items():
        diff = np.abs(ours.numpy() - exp[f"{side}_{key}"][idx]).max()
        assert diff <= TOL[key], f"{side}_{key}: max abs diff {diff:.3g} > {TOL[key]}"


def test_pose_all_layers(run):
    _, out, _, _, exp = run
    pose = out["pose"][:, 0].numpy()  # (P, 3, 4)
    assert pose.shape == exp["pose_all_layers"].shape
    for layer, (ours, ref) in enumerate(zip(pose, exp["pose_all_layers"])):
        rot = rotation_angle_deg(ours[:, :3], ref[:, :3])
        trans = np.abs(ours[:, 3] - ref[:, 3]).max()
        assert rot <= TOL["rot_deg"] and trans <= TOL["trans"], f"layer {layer}: {rot:.3g} deg, {trans:.3g} m"
    assert np.allclose(pose[-1], exp["pose"], atol=1e-4)


@pytest.mark.parametrize("block", [0, 1])
def test_level0_block_heads(run, block):
    _, _, heads, n_src0, exp = run
    feats = heads[block].numpy()
    for side, start in (("src", 0), ("tgt", n_src0)):
        ref = exp[f"{side}_l0_block{block}_head"]
        ours = feats[start:start + HEAD_ROWS]
        rel = np.abs(ours - ref).max() / np.abs(ref).max()
        assert rel <= TOL["head_rel"], f"{side} block {block}: relative diff {rel:.3g}"


@pytest.mark.parametrize("direct", [True, False])
def test_batched_forward_equals_single(direct):
    """B = 2 with padding masks gives each item exactly what B = 1 gives (spec §5)."""
    from regtr_core.inference.config import RegTRConfig
    from regtr_core.inference.model import RegTR
    from regtr_core.inference.preprocess import build_pyramid

    cfg = RegTRConfig.from_dict(dict(first_subsampling_dl=0.05, conv_radius=2.5, num_layers=2,
                                     neighborhood_limits=[12, 12], first_feats_dim=16, d_embed=24, nhead=2,
                                     d_feedforward=32, num_encoder_layers=2, direct_regress_coor=direct))
    torch.manual_seed(0)
    model = RegTR(cfg).eval()
    rng = np.random.default_rng(0)
    clouds = [rng.uniform(0, s, size=(n, 3)).astype(np.float32) for n, s in ((500, 1.0), (300, 0.8),
                                                                          (450, 1.0), (350, 0.9))]
    src, tgt = clouds[:2], clouds[2:]

    def run(srcs, tgts):
        pts = torch.from_numpy(np.concatenate(srcs + tgts))
        pyr = build_pyramid(pts, [len(c) for c in srcs + tgts], **cfg.pyramid_kwargs())
        with torch.inference_mode():
            return model(pyr, batch_size=len(srcs))

    both = run(src, tgt)
    for b in range(2):
        one = run([src[b]], [tgt[b]])
        for key in ("src_kp", "tgt_kp", "src_kp_warped", "tgt_kp_warped", "src_overlap", "tgt_overlap",
                    "src_feat", "tgt_feat", "src_feat_un", "src_feat_enc"):
            assert torch.allclose(both[key][b], one[key][0], atol=1e-5), key
        # float32 Kabsch over an untrained model's near-uniform overlap weights turns the 1e-7
        # differences of batched GEMMs into up to ~2e-5 on the pose
        assert torch.allclose(both["pose"][:, b], one["pose"][:, 0], atol=1e-4)


def test_backward_pass_reaches_all_trainable_weights():
    """Training needs gradients through every block (in-place inference tricks must not break it)."""
    from regtr_core.inference.config import RegTRConfig
    from regtr_core.inference.model import RegTR
    from regtr_core.inference.preprocess import build_pyramid

    cfg = RegTRConfig.from_dict(dict(first_subsampling_dl=0.05, conv_radius=2.5, num_layers=2,
                                     neighborhood_limits=[12, 12], first_feats_dim=16, d_embed=24, nhead=2,
                                     d_feedforward=32, num_encoder_layers=2))
    torch.manual_seed(0)
    model = RegTR(cfg).train()
    pts = torch.from_numpy(np.random.default_rng(1).uniform(0, 1, size=(700, 3)).astype(np.float32))
    out = model(build_pyramid(pts, [400, 300], **cfg.pyramid_kwargs()), batch_size=1)
    loss = out["src_kp_warped"][0][-1].abs().mean() + out["tgt_overlap"][0][-1].mean() + out["pose"].sum()
    loss.backward()
    for name, p in model.named_parameters():
        if name.startswith("feature_criterion"):
            continue
        if name.endswith("kernel_points"):
            assert p.grad is None, name
        else:
            assert p.grad is not None and torch.isfinite(p.grad).all(), name
