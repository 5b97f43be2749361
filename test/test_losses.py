"""REGTR losses (spec §10) on hand-computed cases."""
import math

import pytest
import torch

from regtr_core.inference.config import RegTRConfig
from regtr_core.inference.model import RegTR, symmetric_w
from regtr_core.training.losses import (InfoNCELoss, LossWeights, correspondence_loss, info_nce_loss, overlap_loss,
                                        overlap_pyramid, regtr_loss)


def _pose(t=(0.0, 0.0, 0.0)) -> torch.Tensor:
    p = torch.eye(4)
    p[:3, 3] = torch.tensor(t)
    return p


def test_overlap_pyramid_means_valid_pool_entries_only():
    level0 = torch.tensor([1.0, 0.0, 1.0, 1.0])
    shadow = 4
    pools = [torch.tensor([[0, 1], [2, shadow], [shadow, shadow]])]
    levels = overlap_pyramid(level0, pools)
    assert len(levels) == 2
    torch.testing.assert_close(levels[1], torch.tensor([0.5, 1.0, 0.0]))


def test_overlap_pyramid_two_levels():
    level0 = torch.tensor([1.0, 1.0, 0.0, 0.0, 1.0])
    pools = [torch.tensor([[0, 1, 5], [2, 3, 4]]), torch.tensor([[0, 1]])]
    levels = overlap_pyramid(level0, pools)
    torch.testing.assert_close(levels[1], torch.tensor([1.0, 1.0 / 3.0]))
    torch.testing.assert_close(levels[2], torch.tensor([2.0 / 3.0]))


def test_overlap_bce():
    assert float(overlap_loss(torch.tensor([0.0]), torch.tensor([1.0]))) == pytest.approx(math.log(2.0))
    expected = (math.log1p(math.exp(-2.0)) + math.log1p(math.exp(-1.0))) / 2
    got = overlap_loss(torch.tensor([[2.0], [-1.0]]), torch.tensor([1.0, 0.0]))
    assert float(got) == pytest.approx(expected, rel=1e-6)


def test_correspondence_l1_weighted_by_overlap_both_directions():
    pose = _pose((1.0, 0.0, 0.0))[None]
    src_kp = [torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [3.0, 3.0, 3.0]])]
    # errors: 0, 0.5 (x only), 10 (ignored: overlap 0)
    src_pred = [torch.tensor([[1.0, 0.0, 0.0], [2.5, 1.0, 1.0], [0.0, 0.0, 0.0]])]
    tgt_kp = [torch.tensor([[1.0, 0.0, 0.0]])]
    tgt_pred = [torch.tensor([[0.0, 0.2, -0.1]])]  # T^-1 (1,0,0) = 0 -> L1 error 0.3
    got = correspondence_loss(src_kp, src_pred, tgt_kp, tgt_pred, [torch.tensor([1.0, 1.0, 0.0])],
                              [torch.tensor([1.0])], pose)
    assert float(got) == pytest.approx(0.25 + 0.3, rel=1e-6)


def test_correspondence_no_overlap_is_zero_not_nan():
    pose = _pose()[None]
    kp = [torch.zeros(2, 3)]
    got = correspondence_loss(kp, [torch.ones(2, 3)], kp, [torch.ones(2, 3)], [torch.zeros(2)], [torch.zeros(2)], pose)
    assert float(got) == 0.0


def test_symmetric_w_counts_diagonal_twice():
    w = torch.tensor([[1.0, 2.0], [3.0, 4.0]])
    torch.testing.assert_close(symmetric_w(w), torch.tensor([[2.0, 2.0], [2.0, 8.0]]))


def test_model_holds_the_same_symmetrisation():
    cfg = RegTRConfig.from_dict(dict(first_subsampling_dl=0.03, conv_radius=2.75, num_layers=2,
                                     neighborhood_limits=[20, 20], first_feats_dim=16, d_embed=12, nhead=2,
                                     d_feedforward=16, num_encoder_layers=1))
    model = RegTR(cfg)
    torch.testing.assert_close(model.feature_criterion(), symmetric_w(model.feature_criterion.W))


def _nce_case():
    w = 0.5 * torch.eye(2)  # W_sym = I
    src_feat = [torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])]
    tgt_feat = [torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])]
    src_kp = [torch.tensor([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [10.0, 10.0, 10.0]])]
    tgt_kp = [torch.tensor([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.3, 0.0, 0.0]])]
    return w, src_feat, tgt_feat, src_kp, tgt_kp


def test_info_nce_hand_computed():
    w, sf, tf, sk, tk = _nce_case()
    # anchor 0: positive tgt0 (logit 1), tgt2 within r_n -> masked, tgt1 logit 0
    # anchor 1: positive tgt1 (logit 1), tgt0 logit 0, tgt2 logit 1 (4.7 away: kept)
    # anchor 2: nearest target farther than r_p -> unused
    loss0 = math.log(1.0 + math.exp(-1.0))
    loss1 = math.log(math.exp(-1.0) + 2.0)
    got = info_nce_loss(w, sf, tf, sk, tk, _pose()[None], r_p=0.2, r_n=0.4)
    assert float(got) == pytest.approx((loss0 + loss1) / 2, rel=1e-6)


def test_info_nce_uses_the_pose_and_batch_mean():
    w, sf, tf, sk, tk = _nce_case()
    shifted = [tk[0] + torch.tensor([0.0, 0.0, 2.0])]
    single = info_nce_loss(w, sf, tf, sk, tk, _pose()[None], 0.2, 0.4)
    moved = info_nce_loss(w, sf, tf, sk, shifted, _pose((0.0, 0.0, 2.0))[None], 0.2, 0.4)
    torch.testing.assert_close(single, moved)
    batch = info_nce_loss(w, sf * 2, tf * 2, sk * 2, tk + shifted,
                          torch.stack([_pose(), _pose((0.0, 0.0, 2.0))]), 0.2, 0.4)
    torch.testing.assert_close(batch, single)


def test_info_nce_without_anchors_is_zero_with_gradient():
    w = torch.zeros(2, 2, requires_grad=True)
    got = info_nce_loss(w, [torch.ones(1, 2)], [torch.ones(1, 2)], [torch.zeros(1, 3)],
                        [torch.full((1, 3), 9.0)], _pose()[None], 0.2, 0.4)
    got.backward()
    assert float(got) == 0.0 and w.grad is not None


def test_info_nce_module_gradient_reaches_w():
    mod = InfoNCELoss(2, r_p=0.2, r_n=0.4)
    _, sf, tf, sk, tk = _nce_case()
    mod(sf, tf, sk, tk, _pose()[None]).backward()
    assert mod.W.grad is not None and torch.count_nonzero(mod.W.grad) > 0
    assert torch.count_nonzero(torch.tril(mod.W.grad, -1)) == 0  # only the upper triangle is used


def test_regtr_loss_supervises_last_layer_with_weights():
    w, sf, tf, sk, tk = _nce_case()
    pose = _pose()[None]
    junk = torch.full((3, 3), 100.0)
    outputs = {
        "src_kp": sk, "tgt_kp": tk,
        "src_kp_warped": [torch.stack([junk, sk[0]])], "tgt_kp_warped": [torch.stack([junk, tk[0]])],
        "src_overlap": [torch.stack([torch.full((3, 1), 50.0), torch.zeros(3, 1)])],
        "tgt_overlap": [torch.stack([torch.full((3, 1), 50.0), torch.zeros(3, 1)])],
        "src_feat": [torch.stack([torch.zeros(3, 2), sf[0]])], "tgt_feat": [torch.stack([torch.zeros(3, 2), tf[0]])],
        "src_feat_un": sf, "tgt_feat_un": tf,
    }
    gt = torch.tensor([1.0, 1.0, 0.0, 1.0, 1.0, 0.0])
    losses = regtr_loss(outputs, gt, torch.tensor([3, 3]), pose, w, LossWeights(r_p=0.2, r_n=0.4))
    assert float(losses["overlap"]) == pytest.approx(math.log(2.0))
    assert float(losses["correspondence"]) == pytest.approx(0.0)
    nce = info_nce_loss(w, sf, tf, sk, tk, pose, 0.2, 0.4)
    assert float(losses["feature"]) == pytest.approx(float(nce))
    assert float(losses["total"]) == pytest.approx(math.log(2.0) + 0.1 * float(nce), rel=1e-6)
    assert float(losses["feature_un"]) == 0.0
