"""Weighted Kabsch / Procrustes over both correspondence directions (spec §9), and its robust
(iteratively reweighted) variant that seeds the registrar's ICP polish."""
from __future__ import annotations

from typing import Optional, Sequence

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
    return weighted_kabsch(*stack_directions(src_kp, src_kp_warped, src_weight, tgt_kp, tgt_kp_warped, tgt_weight))


def stack_directions(src_kp: torch.Tensor, src_kp_warped: torch.Tensor, src_weight: torch.Tensor,
                     tgt_kp: torch.Tensor, tgt_kp_warped: torch.Tensor,
                     tgt_weight: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Both directions as one correspondence set (arguments as :func:`pose_from_correspondences`):
    ``a`` (..., N_s + N_t, 3) source frame, ``b`` (..., N_s + N_t, 3) target frame, ``w`` (..., N_s + N_t)."""
    return (torch.cat([src_kp, tgt_kp_warped], -2), torch.cat([src_kp_warped, tgt_kp], -2),
            torch.cat([src_weight, tgt_weight], -1))


def robust_kabsch(a: torch.Tensor, b: torch.Tensor, weights: torch.Tensor, scales: Sequence[float]) -> torch.Tensor:
    """Weighted Kabsch re-solved with Geman-McClure weights ``w_n (s^2 / (s^2 + r_n^2))^2`` for each scale
    ``s`` in turn (``r_n`` = residual of correspondence n under the previous pose; same units as a, b).

    a, b (..., N, 3), weights (..., N) as :func:`weighted_kabsch` (leading dimensions: independent fits,
    solved together). Correspondences the overlap-weighted fit cannot explain lose their weight, so a
    consistent majority wins over scattered wrong predictions. A fit whose weights all vanish keeps its
    previous pose. Returns (..., 3, 4) ``[R | t]``.
    """
    pose = weighted_kabsch(a, b, weights)
    for scale in scales:
        moved = a @ pose[..., :3].transpose(-1, -2) + pose[..., None, :, 3]
        residual2 = ((moved - b) ** 2).sum(-1)
        robust = weights * (scale ** 2 / (scale ** 2 + residual2)) ** 2
        alive = robust.sum(-1) >= 1e-6
        if not bool(alive.any()):
            break
        pose = torch.where(alive[..., None, None], weighted_kabsch(a, b, robust), pose)
    return pose
