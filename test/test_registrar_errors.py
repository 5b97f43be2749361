"""Registrar input validation, error paths, devices and the input-scale rule (tiny random model)."""
from pathlib import Path

import numpy as np
import pytest
import torch

from regtr_core import Registrar, RegistrationInputError, RegistrationResult
from regtr_core.inference import profiles
from regtr_core.inference.checkpoint import save_checkpoint
from regtr_core.inference.config import RegTRConfig
from regtr_core.inference.model import RegTR

TINY = dict(first_subsampling_dl=0.05, conv_radius=2.5, num_layers=2, neighborhood_limits=[12, 12],
            first_feats_dim=16, d_embed=24, nhead=2, d_feedforward=32, num_encoder_layers=2)


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    cfg = RegTRConfig.from_dict(TINY)
    return save_checkpoint(tmp_path_factory.mktemp("tiny") / "tiny.pth", RegTR(cfg), cfg, {"note": "test"})


@pytest.fixture(scope="module")
def reg(tiny_ckpt) -> Registrar:
    return Registrar.from_checkpoint(tiny_ckpt)


@pytest.fixture(scope="module")
def clouds():
    rng = np.random.default_rng(0)
    src = rng.uniform(0, 1, size=(800, 3)).astype(np.float32)
    tgt = (src + np.float32([0.05, 0.0, 0.02])).astype(np.float32)
    return src, tgt


def test_valid_input_gives_documented_result(reg, clouds):
    res = reg.register(*clouds)
    assert isinstance(res, RegistrationResult)
    assert res.pose.shape == (4, 4) and res.pose.dtype == np.float64
    assert np.allclose(res.pose[3], [0, 0, 0, 1]) and np.isclose(np.linalg.det(res.pose[:3, :3]), 1.0)
    n, m = len(res.src_keypoints), len(res.tgt_keypoints)
    assert res.src_keypoints.shape == res.src_corr.shape == (n, 3) and res.src_overlap.shape == (n,)
    assert res.tgt_keypoints.shape == res.tgt_corr.shape == (m, 3) and res.tgt_overlap.shape == (m,)
    assert res.src_keypoints.dtype == np.float32 and res.src_overlap.dtype == np.float32
    assert ((res.src_overlap >= 0) & (res.src_overlap <= 1)).all()
    assert {"preprocess", "backbone", "transformer", "pose", "total"} <= set(res.timings_ms)


def test_array_likes_are_accepted(reg, clouds):
    src, tgt = clouds
    ref = reg.register(src, tgt).pose
    assert np.allclose(reg.register(torch.from_numpy(src), tgt.astype(np.float64).tolist()).pose, ref, atol=1e-6)
    assert np.isfinite(reg.register((src * 100).astype(np.int32), (tgt * 100).astype(np.int64),
                                    voxel_size=5.0).pose).all()


BAD = {
    "empty": (np.zeros((0, 3)), "empty"),
    "two columns": (np.zeros((10, 2)), r"shape \(N, 3\)"),
    "1-D": (np.zeros(30), r"shape \(N, 3\)"),
    "3-D": (np.zeros((4, 10, 3)), r"shape \(N, 3\)"),
    "nan": (np.vstack([np.zeros((5, 3)), [[np.nan, 0, 0]]]), "NaN or infinite.*row 5"),
    "inf": (np.full((10, 3), np.inf), "NaN or infinite"),
    "strings": (np.array([["a", "b", "c"]] * 5), "real numbers"),
    "bool": (np.ones((5, 3), dtype=bool), "real numbers"),
    "complex": (np.ones((5, 3), dtype=complex), "real numbers"),
    "ragged": ([[0, 0, 0], [1, 2]], "not an|real numbers|shape"),
    "too few": (np.zeros((2, 3)), "at least 3"),
    "one point repeated": (np.zeros((500, 3)), "coarsest level"),
}


@pytest.mark.parametrize("case", sorted(BAD))
@pytest.mark.parametrize("side", ["src", "tgt"])
def test_bad_input_raises(reg, clouds, case, side):
    bad, match = BAD[case]
    args = [clouds[0], clouds[1]]
    args[side == "tgt"] = bad
    with pytest.raises(RegistrationInputError, match=match):
        reg.register(*args)


@pytest.mark.parametrize("voxel", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_voxel_size(reg, clouds, voxel):
    with pytest.raises(RegistrationInputError, match="voxel_size"):
        reg.register(*clouds, voxel_size=voxel)


def test_voxel_size_rescales_consistently(reg, clouds):
    src, tgt = clouds
    base = reg.register(src, tgt)
    same = reg.register(src, tgt, voxel_size=reg.config.first_subsampling_dl)
    assert same.scale == 1.0 and np.allclose(same.pose, base.pose)
    big = reg.register(src * 2, tgt * 2, voxel_size=2 * reg.config.first_subsampling_dl)
    assert big.scale == pytest.approx(0.5)
    assert np.allclose(big.pose[:3, :3], base.pose[:3, :3], atol=1e-5)
    assert np.allclose(big.pose[:3, 3], 2 * base.pose[:3, 3], atol=1e-5)
    assert np.allclose(big.src_keypoints, 2 * base.src_keypoints, atol=1e-5)
    assert np.allclose(big.tgt_corr, 2 * base.tgt_corr, atol=1e-5)


@pytest.mark.parametrize("profile", ["auto", "lidar"])
def test_default_without_bundled_weights(monkeypatch, tmp_path, profile):
    monkeypatch.setitem(profiles.PROFILES, "lidar", tmp_path / "default.pth")
    with pytest.raises(FileNotFoundError, match="bundled weights"):
        Registrar.default(profile=profile)


def test_devices(tiny_ckpt):
    assert Registrar.from_checkpoint(tiny_ckpt, device="auto").device.type == (
        "cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            Registrar.from_checkpoint(tiny_ckpt, device="cuda")


def test_auto_scale_from_metadata(tmp_path, clouds):
    cfg = RegTRConfig.from_dict(TINY)
    torch.manual_seed(1)
    meta = {"input_scaling": {"mode": "auto", "coarse_voxel": 0.1, "target_coarse_points": 100}}
    reg = Registrar.from_checkpoint(save_checkpoint(tmp_path / "auto.pth", RegTR(cfg), cfg, meta))
    src, tgt = clouds
    small = reg.register(src, tgt)
    big = reg.register(src * 10, tgt * 10)
    assert small.scale != 1.0 and big.scale == pytest.approx(small.scale / 10, rel=0.05)
    for res, factor in ((small, 1), (big, 10)):  # outputs are back in input units
        assert res.src_keypoints.min() >= -1e-4 * factor and res.src_keypoints.max() <= factor * (1 + 1e-4)
    assert reg.register(src, tgt, voxel_size=cfg.first_subsampling_dl).scale == 1.0  # explicit wins


def test_input_voxel_from_metadata_subsamples_the_network_input(tmp_path, clouds):
    cfg = RegTRConfig.from_dict(TINY)
    torch.manual_seed(1)
    meta = {"input_scaling": {"mode": "auto", "coarse_voxel": 0.1, "target_coarse_points": 100, "input_voxel": 0.05}}
    reg = Registrar.from_checkpoint(save_checkpoint(tmp_path / "voxel.pth", RegTR(cfg), cfg, meta))
    src, _ = clouds
    scale = 2.0
    level0 = reg.network_input(src, scale)
    assert level0.dtype == np.float32 and level0.shape[1] == 3
    assert len(level0) < len(src)  # one barycentre per occupied 0.05 voxel of the scaled cloud
    keys = np.floor(level0 / 0.05)
    assert len(np.unique(keys, axis=0)) == len(level0)
    assert (level0.min(0) >= (src * scale).min(0) - 1e-5).all()
