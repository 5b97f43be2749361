"""The REGTR network (spec §1) with the official state-dict layout.

``RegTR.forward(pyramid, batch_size)`` runs the steps below, which the ``Registrar`` also calls one
by one (to time them): :meth:`RegTR.encode` (KPConv backbone) -> :meth:`RegTR.cross_encode`
(projection, sine position embedding, padding, transformer) -> :meth:`RegTR.decode` (output head)
-> :meth:`RegTR.estimate_pose` (weighted Kabsch, every layer).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from regtr_core.inference.backbone import KPFEncoder
from regtr_core.inference.config import RegTRConfig
from regtr_core.inference.decoder import AttentionDecoder, CoordinateRegressor
from regtr_core.inference.kabsch import pose_from_correspondences
from regtr_core.inference.position_embedding import PositionEmbeddingCoordsSine
from regtr_core.inference.transformer import CrossEncoder, CrossEncoderLayer


def symmetric_w(w: torch.Tensor) -> torch.Tensor:
    """``U + Uᵀ`` for U = upper triangle of the (D, D) parameter incl. the diagonal (diagonal counted twice)."""
    upper = torch.triu(w)
    return upper + upper.T


@dataclass
class CoarseState:
    """Padded, sequence-first coarsest-level tensors of a batch (B items, P transformer layers).

    ``*_xyz`` (N_max, B, 3) keypoints in their own frame; ``*_mask`` (B, N_max) True = padding;
    ``*_pos`` (N_max, B, d) position embeddings; ``*_feat_un`` (N_max, B, d) projected encoder
    features; ``*_feat`` (P, N_max, B, d) normalised transformer outputs; ``*_lengths`` (B,) ints;
    ``*_enc`` list of (N_b, C_enc) encoder features per item.
    """

    src_xyz: torch.Tensor
    tgt_xyz: torch.Tensor
    src_mask: torch.Tensor
    tgt_mask: torch.Tensor
    src_pos: torch.Tensor
    tgt_pos: torch.Tensor
    src_feat_un: torch.Tensor
    tgt_feat_un: torch.Tensor
    src_feat: torch.Tensor
    tgt_feat: torch.Tensor
    src_lengths: list[int]
    tgt_lengths: list[int]
    src_enc: list[torch.Tensor]
    tgt_enc: list[torch.Tensor]


def _pad(parts: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """List of (N_b, C) -> zero-padded (N_max, B, C) and mask (B, N_max) True at padding."""
    padded = nn.utils.rnn.pad_sequence(parts)  # (N_max, B, C)
    lengths = torch.tensor([p.shape[0] for p in parts], device=padded.device)
    mask = torch.arange(padded.shape[0], device=padded.device)[None, :] >= lengths[:, None]
    return padded, mask


def _unpad(x: torch.Tensor, lengths: list[int], seq_dim: int, batch_dim: int) -> list[torch.Tensor]:
    """Split a padded tensor into per-item tensors with the batch dimension removed."""
    return [x.select(batch_dim, b).narrow(seq_dim - (seq_dim > batch_dim), 0, n) for b, n in enumerate(lengths)]


class RegTR(nn.Module):
    """REGTR: KPConv encoder + transformer cross-encoder + correspondence head + weighted Kabsch.

    Submodules (== official state-dict prefixes): ``kpf_encoder``, ``feat_proj``,
    ``transformer_encoder``, ``correspondence_decoder``, ``feature_criterion.W`` and
    ``feature_criterion_un.W`` (:class:`InfoNCEWeight`, InfoNCE loss parameters, unused at inference).

    ``forward(pyramid, batch_size)`` takes a ``regtr_core.inference.preprocess.Pyramid`` of 2*batch_size
    clouds stacked ``[src_0..src_{B-1}, tgt_0..tgt_{B-1}]`` and returns a dict.  Lists hold one
    tensor per batch item b (no padding); P = ``num_encoder_layers`` (6), N_s / N_t = coarsest-level
    points of item b, d = ``d_embed``, C_enc = encoder width (1024 for the presets):

    - ``src_kp`` / ``tgt_kp``: list of (N_s, 3) / (N_t, 3), coarsest-level points, own frame.
    - ``src_kp_warped``: list of (P, N_s, 3), predicted positions of src_kp in the **target** frame.
    - ``tgt_kp_warped``: list of (P, N_t, 3), predicted positions of tgt_kp in the **source** frame.
    - ``src_overlap`` / ``tgt_overlap``: list of (P, N, 1) overlap **logits** (sigmoid -> probability).
    - ``src_feat`` / ``tgt_feat``: list of (P, N, d), final-LayerNorm output of every transformer layer
      (the InfoNCE loss uses layer -1).
    - ``src_feat_un`` / ``tgt_feat_un``: list of (N, d), ``feat_proj`` output (transformer input).
    - ``src_feat_enc`` / ``tgt_feat_enc``: list of (N, C_enc), KPConv encoder output.
    - ``pose``: (P, B, 3, 4) src -> tgt pose of every layer (``x_t = R x_s + t``); final = ``pose[-1]``.

    Layer index -1 is the one the official losses supervise (``*_loss_on: [5]``).
    """

    def __init__(self, config: RegTRConfig) -> None:
        super().__init__()
        self.config = config
        self.kpf_encoder = KPFEncoder(config)
        self.feat_proj = nn.Linear(self.kpf_encoder.out_channels, config.d_embed, bias=True)
        self.pos_embed = PositionEmbeddingCoordsSine(config.d_embed, config.pos_emb_scaling)
        layer = CrossEncoderLayer(config.d_embed, config.nhead, config.d_feedforward, config.dropout,
                                  config.transformer_act)
        self.transformer_encoder = CrossEncoder(layer, config.num_encoder_layers, config.d_embed)
        if config.direct_regress_coor:
            self.correspondence_decoder: nn.Module = CoordinateRegressor(config.d_embed)
        else:
            self.correspondence_decoder = AttentionDecoder(config.d_embed, config.corr_decoder_has_pos_emb)
        self.feature_criterion = InfoNCEWeight(config.d_embed)
        self.feature_criterion_un = InfoNCEWeight(config.d_embed)

    # ------------------------------------------------------------------ pipeline steps
    def encode(self, pyramid: Any) -> torch.Tensor:
        """KPConv backbone: constant input features -> (n_L, C_enc) coarsest features, stacked
        [src_0..src_{B-1}, tgt_0..tgt_{B-1}] like ``pyramid.points[-1]``."""
        pts0 = pyramid.points[0]
        ones = pts0.new_ones((pts0.shape[0], self.config.in_feats_dim))
        return self.kpf_encoder(ones, pyramid)

    def cross_encode(self, enc: torch.Tensor, pyramid: Any, batch_size: int) -> CoarseState:
        """Projection, position embedding, padding and the transformer cross-encoder."""
        lengths = [int(v) for v in pyramid.lengths[-1]]
        if len(lengths) != 2 * batch_size:
            raise ValueError(f"pyramid holds {len(lengths)} clouds, expected 2*batch_size={2 * batch_size}")
        feat_un = self.feat_proj(enc)
        xyz = torch.split(pyramid.points[-1], lengths)
        enc_parts = torch.split(enc, lengths)
        un_parts = torch.split(feat_un, lengths)
        src_xyz, src_mask = _pad(list(xyz[:batch_size]))
        tgt_xyz, tgt_mask = _pad(list(xyz[batch_size:]))
        src_un, _ = _pad(list(un_parts[:batch_size]))
        tgt_un, _ = _pad(list(un_parts[batch_size:]))
        src_pos = self.pos_embed(src_xyz).masked_fill(src_mask.T[..., None], 0.0)
        tgt_pos = self.pos_embed(tgt_xyz).masked_fill(tgt_mask.T[..., None], 0.0)
        src_m = src_mask if src_mask.any() else None
        tgt_m = tgt_mask if tgt_mask.any() else None
        src_feat, tgt_feat = self.transformer_encoder(src_un, tgt_un, src_m, tgt_m, src_pos, tgt_pos)
        return CoarseState(src_xyz, tgt_xyz, src_mask, tgt_mask, src_pos, tgt_pos, src_un, tgt_un, src_feat,
                           tgt_feat, lengths[:batch_size], lengths[batch_size:], list(enc_parts[:batch_size]),
                           list(enc_parts[batch_size:]))

    def decode(self, st: CoarseState, last_only: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor,
                                                                       torch.Tensor]:
        """Output head on every layer (P = num_encoder_layers) or, with ``last_only``, on the last
        one (P = 1): src/tgt coordinates (P, N, B, 3) in the other frame, overlap logits (P, N, B, 1)."""
        dec = self.correspondence_decoder
        src_feat, tgt_feat = (st.src_feat[-1:], st.tgt_feat[-1:]) if last_only else (st.src_feat, st.tgt_feat)
        src_coor, src_logit = dec(src_feat, st.tgt_xyz, st.src_pos, tgt_feat, st.tgt_pos, st.tgt_mask)
        tgt_coor, tgt_logit = dec(tgt_feat, st.src_xyz, st.tgt_pos, src_feat, st.src_pos, st.src_mask)
        return src_coor, src_logit, tgt_coor, tgt_logit

    @staticmethod
    def estimate_pose(st: CoarseState, src_coor: torch.Tensor, src_logit: torch.Tensor, tgt_coor: torch.Tensor,
                      tgt_logit: torch.Tensor) -> torch.Tensor:
        """Weighted Kabsch per decoded layer and item over both directions -> (P, B, 3, 4) src -> tgt."""
        src_w = torch.sigmoid(src_logit[..., 0]).masked_fill(st.src_mask.T, 0.0).permute(0, 2, 1)  # (P,B,N_s)
        tgt_w = torch.sigmoid(tgt_logit[..., 0]).masked_fill(st.tgt_mask.T, 0.0).permute(0, 2, 1)
        n_layers = src_coor.shape[0]
        src_kp = st.src_xyz.transpose(0, 1).expand(n_layers, -1, -1, -1)  # (P, B, N_s, 3)
        tgt_kp = st.tgt_xyz.transpose(0, 1).expand(n_layers, -1, -1, -1)
        return pose_from_correspondences(src_kp, src_coor.transpose(1, 2), src_w,
                                         tgt_kp, tgt_coor.transpose(1, 2), tgt_w)

    # ------------------------------------------------------------------ full forward
    def forward(self, pyramid: Any, batch_size: int) -> dict[str, Any]:
        """Full network on a ``Pyramid`` of 2*batch_size clouds; see the class docstring for keys."""
        enc = self.encode(pyramid)
        st = self.cross_encode(enc, pyramid, batch_size)
        src_coor, src_logit, tgt_coor, tgt_logit = self.decode(st)
        pose = self.estimate_pose(st, src_coor, src_logit, tgt_coor, tgt_logit)
        sl, tl = st.src_lengths, st.tgt_lengths
        return {
            "src_kp": _unpad(st.src_xyz, sl, 0, 1),
            "tgt_kp": _unpad(st.tgt_xyz, tl, 0, 1),
            "src_kp_warped": _unpad(src_coor, sl, 1, 2),
            "tgt_kp_warped": _unpad(tgt_coor, tl, 1, 2),
            "src_overlap": _unpad(src_logit, sl, 1, 2),
            "tgt_overlap": _unpad(tgt_logit, tl, 1, 2),
            "src_feat": _unpad(st.src_feat, sl, 1, 2),
            "tgt_feat": _unpad(st.tgt_feat, tl, 1, 2),
            "src_feat_un": _unpad(st.src_feat_un, sl, 0, 1),
            "tgt_feat_un": _unpad(st.tgt_feat_un, tl, 0, 1),
            "src_feat_enc": st.src_enc,
            "tgt_feat_enc": st.tgt_enc,
            "pose": pose,
        }


class InfoNCEWeight(nn.Module):
    """Holder of the (d, d) bilinear matrix ``W`` of the InfoNCE feature loss, init N(0, 0.1^2) (spec §10)."""

    def __init__(self, d_embed: int) -> None:
        super().__init__()
        self.W = nn.Parameter(torch.randn(d_embed, d_embed) * 0.1)

    def forward(self) -> torch.Tensor:
        """Symmetric matrix ``U + U^T`` from the upper triangle U of W (:func:`symmetric_w`)."""
        return symmetric_w(self.W)
