"""Output heads (spec §8): per keypoint, its predicted position in the other cloud's frame and an
overlap logit.  Both heads are applied with the same weights to the source and target streams.

Inputs are sequence-first stacks ``(L, N, B, d)`` (L transformer layers); outputs ``(L, N, B, 3)``
coordinates and ``(L, N, B, 1)`` overlap logits.
"""
from __future__ import annotations

import math
from typing import Optional

import torch
from torch import nn


class CoordinateRegressor(nn.Module):
    """``direct_regress_coor: True``: ``coor_mlp`` = Linear-ReLU-Linear-ReLU-Linear(d -> 3) and
    ``conf_logits_decoder`` = Linear(d -> 1); no position embedding is used."""

    def __init__(self, d_embed: int) -> None:
        super().__init__()
        self.coor_mlp = nn.Sequential(nn.Linear(d_embed, d_embed), nn.ReLU(), nn.Linear(d_embed, d_embed),
                                      nn.ReLU(), nn.Linear(d_embed, 3))
        self.conf_logits_decoder = nn.Linear(d_embed, 1)

    def forward(self, feat: torch.Tensor, other_xyz: torch.Tensor, feat_pos: torch.Tensor,
                other_feat: torch.Tensor, other_pos: torch.Tensor,
                other_mask: Optional[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """feat (L, N, B, d) -> coordinates (L, N, B, 3) in the other frame, logits (L, N, B, 1).

        The remaining arguments are part of the common head signature and unused here.
        """
        return self.coor_mlp(feat), self.conf_logits_decoder(feat)


class AttentionDecoder(nn.Module):
    """``direct_regress_coor: False`` (paper eq. 5): single-head attention from each keypoint onto
    the other cloud; the predicted position is the attention-weighted mean of the other cloud's
    keypoint **coordinates**.  ``q = q_proj(f + pe) / sqrt(d)``, ``k = k_proj(f_other + pe_other)``;
    overlap logits come from ``f`` without position embedding.  ``q_norm`` exists in the official
    state dict but is not used by the forward pass.
    """

    def __init__(self, d_embed: int, use_pos_emb: bool = True) -> None:
        super().__init__()
        self.use_pos_emb = use_pos_emb
        self.q_norm = nn.LayerNorm(d_embed)
        self.q_proj = nn.Linear(d_embed, d_embed)
        self.k_proj = nn.Linear(d_embed, d_embed)
        self.conf_logits_decoder = nn.Linear(d_embed, 1)

    def forward(self, feat: torch.Tensor, other_xyz: torch.Tensor, feat_pos: torch.Tensor,
                other_feat: torch.Tensor, other_pos: torch.Tensor,
                other_mask: Optional[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """feat (L, N, B, d), other_xyz (M, B, 3), feat_pos (N, B, d), other_feat (L, M, B, d),
        other_pos (M, B, d), other_mask (B, M) True = padding.  Returns (L, N, B, 3), (L, N, B, 1)."""
        q_in = feat + feat_pos if self.use_pos_emb else feat
        k_in = other_feat + other_pos if self.use_pos_emb else other_feat
        q = self.q_proj(q_in) / math.sqrt(q_in.shape[-1])
        k = self.k_proj(k_in)
        logits = torch.einsum("lnbd,lmbd->lbnm", q, k)
        if other_mask is not None:
            logits = logits.masked_fill(other_mask[None, :, None, :], float("-inf"))
        attn = torch.softmax(logits, -1)
        coords = torch.einsum("lbnm,mbc->lnbc", attn, other_xyz)
        return coords, self.conf_logits_decoder(feat)
