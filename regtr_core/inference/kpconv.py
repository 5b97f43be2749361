"""Rigid KPConv operator: 'center' 15-point kernel, linear influence, sum aggregation (spec §3).

For query ``q_i`` with neighbour rows ``n_i`` (width W, shadow index = number of supports):
``h_ijk = max(0, 1 - ||(s_{n_ij} - q_i) - k_k|| / sigma)``, ``F_ik = sum_j h_ijk x_{n_ij}``,
``out_i = sum_k F_ik W_k / max(1, #{j : sum(x_{n_ij}) > 0})``.  No bias.
"""
from __future__ import annotations

import math
from typing import Optional

import torch
from torch import nn

# Unit-radius 15-point 'center' disposition (spec §3; row 0 is the centre).
KERNEL_15_CENTER = torch.tensor([
    [0.0, 0.0, 0.0],
    [0.36145941026597067, 0.48239212397030184, -0.27125260188676675],
    [-0.48163767397727025, -0.22902570148057874, 0.3905206150186844],
    [0.4372927010555656, -0.49427528002130244, 0.03741766626651985],
    [-0.5198507833083387, -0.2979149446938551, -0.279168209843934],
    [-0.12344802259344391, -0.6311186121210636, 0.15291476004445942],
    [-0.6096160563430828, 0.24541086682383462, -0.07123770770511689],
    [-0.1689108743398532, 0.635534777653165, -0.06707186148862122],
    [0.6399171252503684, 0.04467887639897198, 0.1595112613255694],
    [-0.17213346075329766, 0.20048248013725176, -0.5981755025792743],
    [0.2818393803824886, 0.44664145088924706, 0.39750599834002404],
    [0.010631422808218766, -0.45118795265919565, -0.48296001481067796],
    [0.17213346082322145, -0.20048248011358744, 0.598175502567091],
    [0.4512246987754341, -0.06093370553907477, -0.47918305004457534],
    [-0.278901328009585, 0.3097981007681546, 0.5130031447903965],
], dtype=torch.float64)

_SHADOW_COORD = 1e6
# Floats per (chunk, W, max(K, C_in)) intermediate (4 MB; measured faster here than 1 MB chunks).
_CHUNK_ELEMS = 1 << 20
# Rows per (rows, K * C_in) x (K * C_in, C_out) projection GEMM (amortises reading the weights).
_PROJ_ROWS = 2048


def neighbour_offsets(q_pts: torch.Tensor, s_pts: torch.Tensor, neighb_inds: torch.Tensor) -> torch.Tensor:
    """Augmented neighbour offsets ``[y, |y|^2, 1]`` with ``y = s_{n_ij} - q_i``: (n * W, 5).

    Shadow entries (index N) use a support at (1e6, 1e6, 1e6), so they get zero influence.
    Depends only on geometry, so every KPConv using the same table can share it.
    """
    s_pad = torch.cat([s_pts, s_pts.new_full((1, 3), _SHADOW_COORD)], 0)
    n, width = neighb_inds.shape
    out = s_pts.new_empty((n * width, 5))
    rel = out[:, :3]
    torch.sub(s_pad.index_select(0, neighb_inds.reshape(-1)).view(n, width, 3), q_pts[:, None, :],
              out=rel.view(n, width, 3))
    sq = out[:, 3]
    torch.mul(rel[:, 0], rel[:, 0], out=sq)  # (dx*dx + dy*dy) + dz*dz
    sq.addcmul_(rel[:, 1], rel[:, 1]).addcmul_(rel[:, 2], rel[:, 2])
    out[:, 4] = 1.0
    return out


class OffsetCache:
    """Per-forward store of :func:`neighbour_offsets`, keyed by the neighbour-table tensor."""

    def __init__(self) -> None:
        self._store: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}

    def get(self, q_pts: torch.Tensor, s_pts: torch.Tensor, neighb_inds: torch.Tensor) -> torch.Tensor:
        """Offsets of ``neighb_inds`` (computed on first use)."""
        key = id(neighb_inds)
        if key not in self._store:
            with torch.no_grad():
                self._store[key] = (neighb_inds, neighbour_offsets(q_pts, s_pts, neighb_inds))
        return self._store[key][1]


class KPConv(nn.Module):
    """Kernel point convolution C_in -> C_out at one pyramid level.

    Parameters (state-dict names as the official model): ``weights`` (K, C_in, C_out) and
    ``kernel_points`` (K, 3), a frozen parameter in input units.  Kernel points are always
    loaded from a checkpoint for pretrained models (the authors' are randomly rotated/jittered);
    a fresh module uses the unit disposition times ``radius``.
    """

    def __init__(self, in_channels: int, out_channels: int, radius: float, kp_extent: float) -> None:
        super().__init__()
        k = KERNEL_15_CENTER.shape[0]
        self.in_channels, self.out_channels = in_channels, out_channels
        self.radius, self.kp_extent = float(radius), float(kp_extent)
        self.weights = nn.Parameter(torch.empty(k, in_channels, out_channels))
        self.kernel_points = nn.Parameter((KERNEL_15_CENTER * radius).float(), requires_grad=False)
        nn.init.kaiming_uniform_(self.weights, a=math.sqrt(5))

    def forward(self, q_pts: torch.Tensor, s_pts: torch.Tensor, neighb_inds: torch.Tensor,
                x: torch.Tensor, offsets: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Convolve support features onto the queries.

        q_pts (n, 3) query points, s_pts (N, 3) support points (same frame), neighb_inds (n, W)
        int64 rows of s_pts with shadow index N for missing entries, x (N, C_in) support
        features, offsets: optional precomputed ``neighbour_offsets(q_pts, s_pts, neighb_inds)``.
        Returns (n, C_out).

        Queries are processed in cache-sized chunks; per chunk the squared kernel distances
        ``|y|^2 - 2 y.k + |k|^2`` come from one (c W, 5) x (5, K) GEMM and the neighbour features
        are gathered once (``index_select``) for a batched (K, W) x (W, C_in) product.
        """
        n, k = q_pts.shape[0], self.weights.shape[0]
        c_in = x.shape[1]
        width = neighb_inds.shape[1]
        if offsets is None:
            with torch.no_grad():
                offsets = neighbour_offsets(q_pts, s_pts, neighb_inds)
        flat_inds = neighb_inds.reshape(-1)
        with torch.no_grad():  # normaliser: neighbours whose feature row sums to > 0 (shadow: no)
            counted = torch.cat([(x.sum(1) > 0).to(x.dtype), x.new_zeros(1)])
            num = counted.index_select(0, flat_inds).view(n, width).sum(1).clamp_(min=1.0)
            # Shadow entries have zero influence, so any real row can stand in for the zero row.
            gather_inds = flat_inds.clamp(max=max(x.shape[0] - 1, 0))
            kp = self.kernel_points
            # (5, K) so that offsets @ kp_aug = |y - k|^2 / sigma^2
            kp_aug = torch.cat([-2.0 * kp.T, kp.new_ones((1, k)), (kp * kp).sum(1)[None]], 0) / self.kp_extent ** 2
        w_flat = self.weights.reshape(k * c_in, self.out_channels)
        chunk = max(1, _CHUNK_ELEMS // (width * max(k, c_in)))
        block_rows = max(chunk, _PROJ_ROWS // chunk * chunk)  # projection blocks of whole chunks
        differentiable = torch.is_grad_enabled() and (x.requires_grad or self.weights.requires_grad)
        # autograd: per-block results concatenated; inference: every intermediate is written into
        # buffers allocated once per call (no per-chunk allocation, no concatenation)
        blocks: list[torch.Tensor] = []
        out = weighted = dist_buf = nbr_buf = None
        if not differentiable:
            out = x.new_empty((n, self.out_channels))
            weighted = x.new_empty((min(n, block_rows), k, c_in))
            dist_buf = x.new_empty((min(n, chunk) * width, k))
            nbr_buf = x.new_empty((min(n, chunk) * width, c_in))
        for b_start in range(0, n, block_rows):
            b_stop = min(n, b_start + block_rows)
            parts = []
            for start in range(b_start, b_stop, chunk):
                stop = min(b_stop, start + chunk)
                c = stop - start
                rows_w = slice(start * width, stop * width)
                with torch.no_grad():  # geometry only: points and frozen kernel points
                    dist = torch.mm(offsets[rows_w], kp_aug,  # (|y - k| / sigma)^2
                                    out=None if dist_buf is None else dist_buf[:c * width])
                    # max(0, 1 - |y - k| / sigma), in place
                    infl = dist.clamp_(0.0, 1.0).sqrt_().neg_().add_(1.0).view(c, width, k)
                if weighted is None:
                    nbr_x = x.index_select(0, gather_inds[rows_w]).view(c, width, c_in)
                    parts.append(torch.bmm(infl.transpose(1, 2), nbr_x))  # (c, K, C_in)
                else:
                    nbr_x = torch.index_select(x, 0, gather_inds[rows_w], out=nbr_buf[:c * width])
                    torch.bmm(infl.transpose(1, 2), nbr_x.view(c, width, c_in),
                              out=weighted[start - b_start:stop - b_start])
            rows = b_stop - b_start
            if weighted is None:  # one GEMM per block amortises reading the weights
                blocks.append(torch.cat(parts, 0).view(rows, k * c_in) @ w_flat)
            else:
                torch.mm(weighted[:rows].view(rows, k * c_in), w_flat, out=out[b_start:b_stop])
        if out is None:
            out = torch.cat(blocks, 0) if blocks else x.new_zeros((0, self.out_channels))
            return out / num[:, None]
        return out.div_(num[:, None])

    def extra_repr(self) -> str:
        return (f"{self.in_channels}->{self.out_channels}, radius={self.radius:.4g}, "
                f"extent={self.kp_extent:.4g}")
