"""REGTR training losses (spec §10): GT overlap pyramid, overlap BCE, correspondence L1, InfoNCE.

Conventions: clouds are stacked ``[src_0 .. src_{B-1}, tgt_0 .. tgt_{B-1}]`` like the ``Pyramid``;
poses are (B, 4, 4) float32 rigid transforms mapping source-frame points to the target frame
(``x_t = R x_s + t``). Only the final transformer layer is supervised (``*_loss_on: [5]``), so the
per-layer stacks of the model output are indexed with ``[-1]`` by :func:`regtr_loss`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from regtr_core.inference.model import symmetric_w

__all__ = [
    "LossWeights",
    "InfoNCELoss",
    "transform_points",
    "overlap_pyramid",
    "overlap_loss",
    "correspondence_loss",
    "info_nce_loss",
    "regtr_loss",
]


@dataclass(frozen=True)
class LossWeights:
    """Weights of the total loss (spec §10 defaults) and the InfoNCE radii in input units."""

    overlap: float = 1.0
    correspondence: float = 1.0
    feature: float = 0.1
    feature_un: float = 0.0
    r_p: float = 0.2
    r_n: float = 0.4


def transform_points(pose: torch.Tensor, xyz: torch.Tensor) -> torch.Tensor:
    """Apply a (4, 4) or (3, 4) rigid ``pose`` to (N, 3) points; returns (N, 3) in the pose's target frame."""
    return xyz @ pose[:3, :3].T + pose[:3, 3]


def _inverse(pose: torch.Tensor) -> torch.Tensor:
    """Inverse of a (4, 4) or (3, 4) rigid transform, returned as (4, 4)."""
    rot_t = pose[:3, :3].T
    out = torch.eye(4, dtype=pose.dtype, device=pose.device)
    out[:3, :3] = rot_t
    out[:3, 3] = -rot_t @ pose[:3, 3]
    return out


def overlap_pyramid(level0: torch.Tensor, pools: Sequence[torch.Tensor]) -> list[torch.Tensor]:
    """GT overlap at every pyramid level.

    ``level0``: (n_0,) float {0, 1} per input point (stacked order). ``pools[l]``: (n_{l+1}, W) int64
    rows of level l, shadow index = n_l. Level l+1 = unweighted mean of the valid (non-shadow) entries
    of its pool row, clamped to [0, 1]; a row with no valid entry gets 0. Returns one (n_l,) float32
    tensor per level (``len(pools) + 1`` levels).
    """
    levels = [level0.to(torch.float32)]
    for pool in pools:
        prev = levels[-1]
        padded = torch.cat([prev, prev.new_zeros(1)])
        valid = (pool < prev.shape[0]).to(prev.dtype)
        total = padded[pool].sum(dim=1)
        count = valid.sum(dim=1)
        levels.append(torch.clamp(total / count.clamp(min=1.0), 0.0, 1.0))
    return levels


def overlap_loss(logits: torch.Tensor, gt_overlap: torch.Tensor) -> torch.Tensor:
    """Mean BCE-with-logits between (n,) or (n, 1) logits and (n,) GT overlap in [0, 1]."""
    return F.binary_cross_entropy_with_logits(logits.reshape(-1), gt_overlap.reshape(-1).to(logits.dtype))


def correspondence_loss(
    src_kp: Sequence[torch.Tensor],
    src_pred: Sequence[torch.Tensor],
    tgt_kp: Sequence[torch.Tensor],
    tgt_pred: Sequence[torch.Tensor],
    src_overlap: Sequence[torch.Tensor],
    tgt_overlap: Sequence[torch.Tensor],
    poses: torch.Tensor,
) -> torch.Tensor:
    """Overlap-weighted L1 correspondence loss summed over both directions.

    Per batch item b: ``src_kp[b]`` (N_s, 3) source frame, ``src_pred[b]`` (N_s, 3) predicted positions in
    the target frame, ``tgt_kp[b]`` (N_t, 3) target frame, ``tgt_pred[b]`` (N_t, 3) predictions in the
    source frame, overlaps (N_s,) / (N_t,) in [0, 1], ``poses`` (B, 4, 4) src->tgt.
    ``L_src = Σ o_i |ŷ_i − T(x_i)|₁ / max(Σ o_i, 1e-6)`` over all source points of the batch; likewise tgt
    with ``T⁻¹``; returns ``L_src + L_tgt`` (scalar).
    """
    src_err = torch.cat([(transform_points(p, kp) - pred).abs().sum(-1) for p, kp, pred in zip(poses, src_kp, src_pred)])
    tgt_err = torch.cat(
        [(transform_points(_inverse(p), kp) - pred).abs().sum(-1) for p, kp, pred in zip(poses, tgt_kp, tgt_pred)]
    )
    o_src = torch.cat(list(src_overlap)).to(src_err.dtype)
    o_tgt = torch.cat(list(tgt_overlap)).to(tgt_err.dtype)
    l_src = (o_src * src_err).sum() / o_src.sum().clamp(min=1e-6)
    l_tgt = (o_tgt * tgt_err).sum() / o_tgt.sum().clamp(min=1e-6)
    return l_src + l_tgt


def info_nce_loss(
    w: torch.Tensor,
    src_feat: Sequence[torch.Tensor],
    tgt_feat: Sequence[torch.Tensor],
    src_kp: Sequence[torch.Tensor],
    tgt_kp: Sequence[torch.Tensor],
    poses: torch.Tensor,
    r_p: float,
    r_n: float,
) -> torch.Tensor:
    """InfoNCE feature loss, source -> target only (spec §10).

    ``w`` (D, D) parameter; per item b: features (N_s, D) / (N_t, D), keypoints (N_s, 3) source frame /
    (N_t, 3) target frame, ``poses`` (B, 4, 4) src->tgt. Anchor i is used iff its warped position is
    closer than ``r_p`` to its nearest target keypoint j*; logits of other targets closer than ``r_n``
    are masked. Mean over used anchors, then over the batch items that have at least one anchor
    (items without anchors are skipped; 0 if no item has one).
    """
    w_sym = symmetric_w(w)
    per_item = []
    for f, g, xs, xt, pose in zip(src_feat, tgt_feat, src_kp, tgt_kp, poses):
        dist = torch.cdist(transform_points(pose, xs), xt)  # (N_s, N_t)
        d_pos, j_pos = dist.min(dim=1)
        used = d_pos < r_p
        if not bool(used.any()):
            continue
        logits = (f @ w_sym) @ g.T
        positive = F.one_hot(j_pos, num_classes=xt.shape[0]).bool()
        logits = logits.masked_fill((dist < r_n) & ~positive, float("-inf"))
        pos_logit = logits.gather(1, j_pos[:, None]).squeeze(1)
        loss = torch.logsumexp(logits, dim=1) - pos_logit
        per_item.append(loss[used].mean())
    if not per_item:
        return w.sum() * 0.0
    return torch.stack(per_item).mean()


class InfoNCELoss(nn.Module):
    """InfoNCE with its learnable bilinear ``W`` (D, D), initialised N(0, 0.1²) (spec §10).

    The attribute name ``W`` matches the official state-dict keys ``feature_criterion.W`` /
    ``feature_criterion_un.W`` so a model may hold instances of this module under those names.
    """

    def __init__(self, d_embed: int, r_p: float, r_n: float) -> None:
        super().__init__()
        self.W = nn.Parameter(torch.randn(d_embed, d_embed) * 0.1)
        self.r_p = float(r_p)
        self.r_n = float(r_n)

    def forward(
        self,
        src_feat: Sequence[torch.Tensor],
        tgt_feat: Sequence[torch.Tensor],
        src_kp: Sequence[torch.Tensor],
        tgt_kp: Sequence[torch.Tensor],
        poses: torch.Tensor,
    ) -> torch.Tensor:
        """See :func:`info_nce_loss`."""
        return info_nce_loss(self.W, src_feat, tgt_feat, src_kp, tgt_kp, poses, self.r_p, self.r_n)


def _split(levels_coarse: torch.Tensor, lengths: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """Split a stacked coarsest-level (n,) tensor into per-cloud src and tgt lists."""
    parts = list(torch.split(levels_coarse, [int(n) for n in lengths]))
    half = len(parts) // 2
    return parts[:half], parts[half:]


def regtr_loss(
    outputs: Mapping[str, Sequence[torch.Tensor]],
    gt_overlap_coarse: torch.Tensor,
    coarse_lengths: torch.Tensor,
    poses: torch.Tensor,
    w_feat: torch.Tensor | None,
    weights: LossWeights,
    w_feat_un: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
    """Total REGTR loss on the final layer.

    ``outputs``: per-item lists as returned by ``RegTR.forward`` (``src_kp`` (N,3), ``src_kp_warped``
    (P,N,3), ``src_overlap`` (P,N,1) logits, ``src_feat`` (P,N,D), ``src_feat_un`` (N,D), tgt likewise).
    ``gt_overlap_coarse``: (n_L,) coarsest GT overlap, stacked order; ``coarse_lengths`` (2B,).
    Returns a dict with ``overlap``, ``correspondence``, ``feature``, ``feature_un`` and ``total``.
    """
    o_src, o_tgt = _split(gt_overlap_coarse, coarse_lengths)
    logits = torch.cat([x[-1].reshape(-1) for x in outputs["src_overlap"]] + [x[-1].reshape(-1) for x in outputs["tgt_overlap"]])
    losses = {
        "overlap": overlap_loss(logits, torch.cat(o_src + o_tgt)),
        "correspondence": correspondence_loss(
            outputs["src_kp"],
            [x[-1] for x in outputs["src_kp_warped"]],
            outputs["tgt_kp"],
            [x[-1] for x in outputs["tgt_kp_warped"]],
            o_src,
            o_tgt,
            poses,
        ),
    }
    zero = logits.sum() * 0.0
    losses["feature"] = (
        info_nce_loss(
            w_feat,
            [x[-1] for x in outputs["src_feat"]],
            [x[-1] for x in outputs["tgt_feat"]],
            outputs["src_kp"],
            outputs["tgt_kp"],
            poses,
            weights.r_p,
            weights.r_n,
        )
        if w_feat is not None and weights.feature > 0
        else zero
    )
    losses["feature_un"] = (
        info_nce_loss(
            w_feat_un, outputs["src_feat_un"], outputs["tgt_feat_un"], outputs["src_kp"], outputs["tgt_kp"], poses,
            weights.r_p, weights.r_n,
        )
        if w_feat_un is not None and weights.feature_un > 0
        else zero
    )
    losses["total"] = (
        weights.overlap * losses["overlap"]
        + weights.correspondence * losses["correspondence"]
        + weights.feature * losses["feature"]
        + weights.feature_un * losses["feature_un"]
    )
    return losses
