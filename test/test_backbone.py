"""The backbone's inference fast paths against its autograd (training) paths: folded instance norm,
KPConv into preallocated buffers, whole encoder on a real pyramid."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from regtr_core.inference.backbone import KPFEncoder, instance_norm, normalized_linear
from regtr_core.inference.config import PRESETS, RegTRConfig
from regtr_core.inference.kpconv import KPConv
from regtr_core.inference.preprocess import build_pyramid


@pytest.mark.parametrize("rows", [(900, 700), (20, 31)], ids=["folded", "short-segments"])
def test_normalized_linear_equals_instance_norm_of_the_product(rows):
    gen = torch.Generator().manual_seed(0)
    x = torch.relu(torch.randn(sum(rows), 24, generator=gen)) + 3.0  # offset mean: no cancellation allowed
    weight = torch.randn(40, 24, generator=gen)
    lengths = torch.tensor(rows)
    expected = instance_norm(x @ weight.T, lengths)
    torch.testing.assert_close(normalized_linear(x, weight, lengths), expected, atol=2e-5, rtol=0)
    base = torch.randn(sum(rows), 40, generator=gen)
    torch.testing.assert_close(normalized_linear(x, weight, lengths, base.clone()), base + expected,
                               atol=2e-5, rtol=0)


def test_kpconv_inference_path_equals_autograd_path():
    gen = torch.Generator().manual_seed(1)
    pts = torch.rand(3000, 3, generator=gen)
    nbrs = torch.randint(0, 3001, (3000, 17), generator=gen)  # 3000 = shadow
    x = torch.rand(3000, 8, generator=gen)
    conv = KPConv(8, 16, radius=0.1, kp_extent=0.08)
    with torch.no_grad():
        fast = conv(pts, pts, nbrs, x)
    slow = conv(pts, pts, nbrs, x.requires_grad_())
    assert slow.requires_grad
    torch.testing.assert_close(fast, slow.detach(), atol=1e-5, rtol=1e-5)


def test_encoder_inference_equals_training_path(modelnet_cloud):
    """A narrow ModelNet-geometry encoder: folded norms at level 0, plain ones at level 1."""
    config = RegTRConfig.from_dict({**PRESETS["modelnet"], "first_feats_dim": 32})
    torch.manual_seed(0)
    encoder = KPFEncoder(config).eval()
    src = modelnet_cloud.astype(np.float32)
    stacked = torch.from_numpy(np.concatenate([src, src[::-1] + np.float32(0.01)]))
    pyramid = build_pyramid(stacked, [len(src), len(src)], **config.pyramid_kwargs())
    ones = torch.ones(stacked.shape[0], config.in_feats_dim)
    with torch.no_grad():
        fast = encoder(ones, pyramid)
    slow = encoder(ones.requires_grad_(), pyramid)
    torch.testing.assert_close(fast, slow.detach(), atol=1e-4, rtol=1e-4)
