"""Weighted Kabsch / Procrustes over both correspondence directions (spec §9)."""
from __future__ import annotations

from typing import Optional

import torch


def weighted_kabsch(a: torch.Tensor, b: torch.Tensor, weights: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Rigid transform minimising ``sum_n w_n ||R a_n + t - b_n||^2``.

    a, b: (..., N, 3) corresponding points ("from" frame, "to" frame); weights (..., N) in [0, 1]
    (None = uniform), normalised by ``max(sum w, 1e-6)``.  Returns (..., 3, 4) ``[R | t]`` with
    ``det R = +1`` (reflection fixed by flipping the last column of V).
    """
    if weights is None:
        weights = a.new_ones(a.shape[:-1])
    w = weights / weights.sum(-1, keepdim=True).clamp(min=1e-6)
    a_mean = (w[..., None] * a).sum(-2)  # (..., 3)
    b_mean = (w[..., None] * b).sum(-2)
    a_c = a - a_mean[..., None, :]
    b_c = (b - b_mean[..., None, :]) * w[..., None]
    h = a_c.transpose(-1, -2) @ b_c  # (..., 3, 3)
    u, _, vh = torch.linalg.svd(h)
    v = vh.transpose(-1, -2)
    ut = u.transpose(-1, -2)
    r = v @ ut
    flip = torch.ones(r.shape[:-2] + (3,), dtype=r.dtype, device=r.device)
    flip[..., 2] = torch.where(torch.det(r) > 0, 1.0, -1.0)
    r = (v * flip[..., None, :]) @ ut
    t = b_mean - (r @ a_mean[..., None])[..., 0]
    return torch.cat([r, t[..., None]], -1)


def pose_from_correspondences(src_kp: torch.Tensor, src_kp_warped: torch.Tensor, src_weight: torch.Tensor,
                              tgt_kp: torch.Tensor, tgt_kp_warped: torch.Tensor,
                              tgt_weight: torch.Tensor) -> torch.Tensor:
    """Pose src -> tgt from both directions of predicted correspondences.

    src_kp (..., N_s, 3) source frame, src_kp_warped (..., N_s, 3) target frame, tgt_kp (..., N_t, 3)
    target frame, tgt_kp_warped (..., N_t, 3) source frame, weights (..., N) overlap probabilities
    (zero for padding).  Returns (..., 3, 4) mapping source into target (``x_t = R x_s + t``).
    """
    a = torch.cat([src_kp, tgt_kp_warped], -2)
    b = torch.cat([src_kp_warped, tgt_kp], -2)
    w = torch.cat([src_weight, tgt_weight], -1)
    return weighted_kabsch(a, b, w)
