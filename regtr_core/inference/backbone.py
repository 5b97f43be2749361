"""KPConv encoder (spec §4): ``simple``, ``resnetb`` and ``resnetb_strided`` blocks with per-cloud
instance normalisation and LeakyReLU(0.1), stacked by :class:`KPFEncoder`.

All blocks take ``(x, pyramid, offsets)`` (``offsets`` a per-forward ``OffsetCache``) where ``pyramid`` follows the ``Pyramid`` contract of
``regtr_core.inference.preprocess`` (``points``, ``neighbors``, ``pools``, ``lengths`` per level).
"""
from __future__ import annotations

from typing import Any, Optional

import torch
import torch.nn.functional as F
from torch import nn

from regtr_core.inference.config import RegTRConfig
from regtr_core.inference.kpconv import KPConv, OffsetCache

_SLOPE = 0.1
_EPS = 1e-5
# Fold instance norm into the preceding GEMM when every cloud has at least this many rows per
# input channel (below that the (C_in, C_in) statistics cost more than the passes they save).
_FOLD_ROWS_PER_CHANNEL = 16
# Floats per (chunk, W, C) max-pool gather (4 MB, L2-sized).
_POOL_CHUNK_ELEMS = 1 << 20


def instance_norm(x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """Normalise (n, C) stacked features per cloud segment and channel (no affine, biased var).

    ``lengths`` (S,) int64 gives the rows of each cloud; this is the authors' "batch norm" with
    ``use_batch_norm: True`` (InstanceNorm1d, eps 1e-5, statistics in train and eval mode).
    Without autograd the rows of ``x`` (a fresh intermediate) are normalised in place.
    """
    segments = torch.split(x, [int(v) for v in lengths], 0)
    if torch.is_grad_enabled() and x.requires_grad:
        # batch_norm without running statistics on one cloud's rows == instance norm of that cloud
        return torch.cat([F.batch_norm(p, None, None, training=True, eps=_EPS) for p in segments], 0)
    for seg in segments:  # two-pass: centre, then the mean square of the centred rows
        seg.sub_(seg.mean(0))
        seg.mul_(torch.mul(seg, seg).mean(0).add_(_EPS).rsqrt_())
    return x


def normalized_linear(x: torch.Tensor, weight: torch.Tensor, lengths: torch.Tensor,
                      out: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Instance norm of ``x @ weight.T`` (inference only), added to ``out`` when given.

    x (n, C_in), weight (C_out, C_in), out (n, C_out) or None, ``lengths`` the cloud segments.  The
    norm is folded into the GEMM: per segment the mean of ``x W`` is ``mean(x) W`` and its variance
    ``diag(W^T Cov(x) W)``, so ``IN(x W) = (x - mean(x)) (W / std)``, one GEMM of the centred rows
    (which also give the (C_in, C_in) covariance) with scaled weights; the small products with W
    run in float64.  That saves the passes over the wider output only when the
    segments are long compared with C_in (fine levels); otherwise the plain GEMM + norm is used.
    """
    seg_rows = [int(v) for v in lengths]
    if min(seg_rows) < _FOLD_ROWS_PER_CHANNEL * x.shape[1]:
        y = instance_norm(x @ weight.T, lengths)
        return y if out is None else out.add_(y)
    dst_all = x.new_empty((x.shape[0], weight.shape[0])) if out is None else out
    w64 = weight.T.double()
    start = 0
    for rows in seg_rows:
        seg, dst = x[start:start + rows], dst_all[start:start + rows]
        start += rows
        centred = seg - seg.mean(0)
        cov = (centred.T @ centred).double() / rows
        rstd = (((cov @ w64) * w64).sum(0).clamp_(min=0.0) + _EPS).rsqrt_()
        w_scaled = (w64 * rstd).to(x.dtype)
        if out is None:
            torch.mm(centred, w_scaled, out=dst)
        else:
            dst.addmm_(centred, w_scaled)
    return dst_all


class UnaryBlock(nn.Module):
    """Linear (no bias) -> per-cloud instance norm -> LeakyReLU (omitted when ``relu=False``)."""

    def __init__(self, in_dim: int, out_dim: int, relu: bool = True) -> None:
        super().__init__()
        self.mlp = nn.Linear(in_dim, out_dim, bias=False)
        self.relu = relu

    def forward(self, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """x (n, in_dim) -> (n, out_dim), normalised over the segments ``lengths``."""
        x = instance_norm(self.mlp(x), lengths)
        return F.leaky_relu(x, _SLOPE, inplace=True) if self.relu else x

    def add_normalized(self, x: torch.Tensor, lengths: torch.Tensor,
                       out: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Inference form of a ``relu=False`` block (:func:`normalized_linear`), added to ``out``
        (n, out_dim) when given."""
        return normalized_linear(x, self.mlp.weight, lengths, out)


class SimpleBlock(nn.Module):
    """KPConv(C_in -> out_dim/2) at level ``level`` -> instance norm -> LeakyReLU."""

    def __init__(self, in_dim: int, out_dim: int, level: int, config: RegTRConfig) -> None:
        super().__init__()
        self.level = level
        self.KPConv = KPConv(in_dim, out_dim // 2, config.conv_radius_at(level), config.kp_extent_at(level))

    def forward(self, x: torch.Tensor, pyramid: Any, offsets: OffsetCache) -> torch.Tensor:
        """x (n_l, C_in) level-l features -> (n_l, out_dim/2)."""
        pts, nbrs = pyramid.points[self.level], pyramid.neighbors[self.level]
        x = self.KPConv(pts, pts, nbrs, x, offsets.get(pts, pts, nbrs))
        return F.leaky_relu(instance_norm(x, pyramid.lengths[self.level]), _SLOPE, inplace=True)


class ResnetBottleneckBlock(nn.Module):
    """Bottleneck residual block; ``strided`` convolves level l onto level l+1 through ``pools[l]``.

    unary1 (C_in -> D/4) -> KPConv (D/4 -> D/4) -> IN -> LReLU -> unary2 (D/4 -> D, no ReLU);
    shortcut = features (max-pooled over ``pools[l]`` when strided), through a no-ReLU unary when
    C_in != D; output LReLU(x + shortcut).
    """

    def __init__(self, in_dim: int, out_dim: int, level: int, config: RegTRConfig, strided: bool) -> None:
        super().__init__()
        self.level, self.strided = level, strided
        mid = out_dim // 4
        self.unary1 = UnaryBlock(in_dim, mid) if in_dim != mid else None
        self.KPConv = KPConv(mid, mid, config.conv_radius_at(level), config.kp_extent_at(level))
        self.unary2 = UnaryBlock(mid, out_dim, relu=False)
        self.unary_shortcut = UnaryBlock(in_dim, out_dim, relu=False) if in_dim != out_dim else None

    def forward(self, x: torch.Tensor, pyramid: Any, offsets: OffsetCache) -> torch.Tensor:
        """x (n_l, C_in) level-l features -> (n_l, D), or (n_{l+1}, D) when strided."""
        l = self.level
        in_len = pyramid.lengths[l]
        out_l = l + 1 if self.strided else l
        out_len = pyramid.lengths[out_l]
        nbrs = pyramid.pools[l] if self.strided else pyramid.neighbors[l]
        h = self.unary1(x, in_len) if self.unary1 is not None else x
        q_pts, s_pts = pyramid.points[out_l], pyramid.points[l]
        h = self.KPConv(q_pts, s_pts, nbrs, h, offsets.get(q_pts, s_pts, nbrs))
        h = F.leaky_relu(instance_norm(h, out_len), _SLOPE, inplace=True)
        shortcut = max_pool(x, nbrs) if self.strided else x
        if torch.is_grad_enabled() and (h.requires_grad or shortcut.requires_grad):
            h = self.unary2(h, out_len)
            if self.unary_shortcut is not None:
                shortcut = self.unary_shortcut(shortcut, out_len)
            return F.leaky_relu(h + shortcut, _SLOPE, inplace=True)
        # inference: both normalised projections accumulate into one output buffer
        out = self.unary2.add_normalized(h, out_len)
        if self.unary_shortcut is not None:
            self.unary_shortcut.add_normalized(shortcut, out_len, out)
        else:
            out.add_(shortcut)
        return F.leaky_relu(out, _SLOPE, inplace=True)


def max_pool(x: torch.Tensor, pool_inds: torch.Tensor) -> torch.Tensor:
    """Max of x (N, C) over each row of pool_inds (n, W); shadow index N reads a zero row.

    Rows are processed in cache-sized chunks so the (chunk, W, C) gather never hits main memory.
    """
    n, width = pool_inds.shape
    c = x.shape[1]
    x_pad = torch.cat([x, x.new_zeros((1, c))], 0)
    chunk = max(1, _POOL_CHUNK_ELEMS // (width * c))
    out = [x_pad.index_select(0, pool_inds[s:s + chunk].reshape(-1)).view(-1, width, c).amax(1)
           for s in range(0, n, chunk)]
    return torch.cat(out, 0) if out else x.new_zeros((0, c))


class KPFEncoder(nn.Module):
    """Stack of encoder blocks following ``config.architecture`` (spec §4.3).

    Channel rule: ``out_dim`` starts at ``first_feats_dim``; a ``simple`` block outputs out_dim/2,
    the others out_dim; after a strided block the level increases and out_dim doubles.
    ``out_channels`` is the width of the last block (coarsest level).
    """

    def __init__(self, config: RegTRConfig) -> None:
        super().__init__()
        blocks: list[nn.Module] = []
        in_dim, out_dim, level = config.in_feats_dim, config.first_feats_dim, 0
        for name in config.architecture:
            if name == "simple":
                blocks.append(SimpleBlock(in_dim, out_dim, level, config))
                in_dim = out_dim // 2
            else:
                strided = name == "resnetb_strided"
                blocks.append(ResnetBottleneckBlock(in_dim, out_dim, level, config, strided))
                in_dim = out_dim
                if strided:
                    level += 1
                    out_dim *= 2
        self.encoder_blocks = nn.ModuleList(blocks)
        self.out_channels = in_dim

    def forward(self, x: torch.Tensor, pyramid: Any) -> torch.Tensor:
        """x (n_0, in_feats_dim) level-0 features -> (n_L, out_channels) coarsest-level features."""
        offsets = OffsetCache()  # neighbour geometry shared by the convs of a level
        for block in self.encoder_blocks:
            x = block(x, pyramid, offsets)
        return x
