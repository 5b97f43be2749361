"""3D sine position embedding (spec §6) against the formula, evaluated independently in float64."""
import math

import numpy as np
import torch

from regtr_core.inference.position_embedding import PositionEmbeddingCoordsSine


def _formula(xyz: np.ndarray, d_model: int) -> np.ndarray:
    n = d_model // 3 // 2 * 2
    out = np.zeros(xyz.shape[:-1] + (d_model,))
    for a in range(3):
        for j in range(n // 2):
            u = 2 * math.pi * xyz[..., a] / 10000 ** (2 * j / n)
            out[..., n * a + 2 * j] = np.sin(u)
            out[..., n * a + 2 * j + 1] = np.cos(u)
    return out


def test_matches_formula_256():
    xyz = np.random.default_rng(0).uniform(-3, 3, size=(2, 50, 3)).astype(np.float32)
    pe = PositionEmbeddingCoordsSine(256)(torch.from_numpy(xyz))
    assert pe.shape == (2, 50, 256) and pe.dtype == torch.float32
    assert np.abs(pe.numpy() - _formula(xyz.astype(np.float64), 256)).max() < 5e-5
    assert (pe[..., 252:] == 0).all()


def test_other_widths_and_origin():
    xyz = np.random.default_rng(1).uniform(-1, 1, size=(7, 3)).astype(np.float32)
    for d in (48, 64, 96):
        pe = PositionEmbeddingCoordsSine(d)(torch.from_numpy(xyz)).numpy()
        assert np.abs(pe - _formula(xyz.astype(np.float64), d)).max() < 5e-5
    zero = PositionEmbeddingCoordsSine(256)(torch.zeros(1, 3))[0]
    assert torch.equal(zero[0:84:2], torch.zeros(42)) and torch.equal(zero[1:84:2], torch.ones(42))


def test_first_frequency_is_two_pi():
    pe = PositionEmbeddingCoordsSine(256)(torch.tensor([[0.25, 0.0, 0.0]]))[0]
    assert math.isclose(float(pe[0]), 1.0, abs_tol=1e-6)  # sin(2*pi*0.25)
    assert math.isclose(float(pe[1]), 0.0, abs_tol=1e-6)
