"""Pre-LN transformer cross-encoder (spec §7): per layer self-attention, cross-attention and FFN,
with the same weights applied to the source and the target stream.

Sequences are sequence-first ``(N, B, d)``; key-padding masks are ``(B, N)`` bool, True = padding.
The position embedding is added to the (normalised) queries, keys *and* values.  Parameters
live in ``nn.MultiheadAttention`` / ``nn.Linear`` / ``nn.LayerNorm`` modules (official state-dict
names); the forward pass runs the row-wise operations (projections, norms, FFN) once on the
concatenated ``[src; tgt]`` rows, which is exact since both streams share the weights.
"""
from __future__ import annotations

import copy
from typing import Optional

import torch
import torch.nn.functional as F
from torch import nn


def _heads(x: torch.Tensor, nhead: int) -> torch.Tensor:
    """(N, B, d) -> contiguous (B, H, N, d/H) (the CPU flash kernel is much faster on it)."""
    n, b, d = x.shape
    return x.reshape(n, b, nhead, d // nhead).permute(1, 2, 0, 3).contiguous()


def _attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, key_mask: Optional[torch.Tensor],
               nhead: int, dropout: float) -> torch.Tensor:
    """Scaled dot-product attention, sequence-first projected inputs (N, B, d), (M, B, d) -> (N, B, d).

    ``key_mask`` (B, M) True = padded key (excluded).
    """
    mask = None if key_mask is None else ~key_mask[:, None, None, :]
    out = F.scaled_dot_product_attention(_heads(q, nhead), _heads(k, nhead), _heads(v, nhead),
                                         attn_mask=mask, dropout_p=dropout)  # (B, H, N, d/H)
    return out.permute(2, 0, 1, 3).reshape(q.shape)


class CrossEncoderLayer(nn.Module):
    """One pre-norm layer; ``forward`` updates both streams (cross-attention is simultaneous)."""

    def __init__(self, d_model: int, nhead: int, d_feedforward: int, dropout: float = 0.0,
                 activation: str = "relu") -> None:
        super().__init__()
        self.nhead = nhead
        self.self_attn = nn.MultiheadAttention(d_model, nhead, dropout=dropout)
        self.multihead_attn = nn.MultiheadAttention(d_model, nhead, dropout=dropout)
        self.linear1 = nn.Linear(d_model, d_feedforward)
        self.linear2 = nn.Linear(d_feedforward, d_model)
        self.norm1 = nn.LayerNorm(d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.norm3 = nn.LayerNorm(d_model)
        self.dropout = nn.Dropout(dropout)
        self.activation = F.relu if activation == "relu" else F.gelu

    def _qkv(self, mha: nn.MultiheadAttention, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Packed q, k, v projections (q pre-scaled by 1/sqrt(head_dim) inside SDPA)."""
        return F.linear(x, mha.in_proj_weight, mha.in_proj_bias).chunk(3, dim=-1)

    def _attend(self, mha: nn.MultiheadAttention, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor,
                key_mask: Optional[torch.Tensor]) -> torch.Tensor:
        """Heads of one stream (before ``out_proj``, which runs once on both streams)."""
        return _attention(q, k, v, key_mask, self.nhead, mha.dropout if self.training else 0.0)

    def _project(self, mha: nn.MultiheadAttention, heads: torch.Tensor) -> torch.Tensor:
        return self.dropout(F.linear(heads, mha.out_proj.weight, mha.out_proj.bias))

    def forward(self, x: torch.Tensor, n_src: int, src_mask: Optional[torch.Tensor],
                tgt_mask: Optional[torch.Tensor], pos: torch.Tensor) -> torch.Tensor:
        """x (N_s + N_t, B, d) rows [src; tgt], pos likewise, masks (B, N) or None -> updated x."""
        # self-attention: each stream attends to itself
        q, k, v = self._qkv(self.self_attn, self.norm1(x) + pos)
        sa = torch.cat([self._attend(self.self_attn, q[:n_src], k[:n_src], v[:n_src], src_mask),
                        self._attend(self.self_attn, q[n_src:], k[n_src:], v[n_src:], tgt_mask)])
        x = x + self._project(self.self_attn, sa)
        # cross-attention: both updates use the streams as they were before either update
        q, k, v = self._qkv(self.multihead_attn, self.norm2(x) + pos)
        ca = torch.cat([self._attend(self.multihead_attn, q[:n_src], k[n_src:], v[n_src:], tgt_mask),
                        self._attend(self.multihead_attn, q[n_src:], k[:n_src], v[:n_src], src_mask)])
        x = x + self._project(self.multihead_attn, ca)
        ffn = self.linear2(self.dropout(self.activation(self.linear1(self.norm3(x)))))
        return x + self.dropout(ffn)


class CrossEncoder(nn.Module):
    """``num_layers`` :class:`CrossEncoderLayer` plus the final LayerNorm ``norm``.

    Returns the final-normalised output of every layer, (L, N_s, B, d) and (L, N_t, B, d); the
    un-normalised stream feeds the next layer.
    """

    def __init__(self, layer: CrossEncoderLayer, num_layers: int, d_model: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList([copy.deepcopy(layer) for _ in range(num_layers)])
        self.norm = nn.LayerNorm(d_model)

    def forward(self, src: torch.Tensor, tgt: torch.Tensor, src_mask: Optional[torch.Tensor],
                tgt_mask: Optional[torch.Tensor], src_pos: torch.Tensor,
                tgt_pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Streams (N, B, d), masks (B, N) or None, pos like the streams -> stacks (L, N, B, d)."""
        n_src = src.shape[0]
        x = torch.cat([src, tgt])
        pos = torch.cat([src_pos, tgt_pos])
        outputs = []
        for layer in self.layers:
            x = layer(x, n_src, src_mask, tgt_mask, pos)
            outputs.append(self.norm(x))
        out = torch.stack(outputs)
        return out[:, :n_src], out[:, n_src:]
