"""Weighted Kabsch / Procrustes over both correspondence directions (spec §9), and the robust fits that seed the
registrar's ICP polish: iteratively reweighted (:func:`robust_kabsch`), over a RANSAC consensus set or not
(:func:`consensus_weights`)."""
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


def consensus_weights(a: torch.Tensor, b: torch.Tensor, weights: torch.Tensor, threshold: float,
                      hypotheses: int = 1000, seed: int = 0) -> torch.Tensor:
    """RANSAC over weighted correspondences: ``weights`` kept on the largest consistent group, zero elsewhere.

    a, b (N, 3) corresponding points ("from" frame, "to" frame), weights (N,) >= 0 (overlap probabilities).
    ``hypotheses`` minimal sets of 3 correspondences are drawn with probability proportional to ``weights``
    (inverse-CDF draws from a ``torch.Generator`` seeded with ``seed``, so a pair always draws the same sets; a
    set that repeats a correspondence or is collinear is skipped); the Kabsch pose of each
    (:func:`triangle_kabsch`) is scored by the weight of the correspondences it moves within ``threshold`` (same
    units as a, b). Returns (N,) the weights of the best pose's inliers (all zero when fewer than 3
    correspondences have weight, or no set spans a triangle). Fitting them (:func:`robust_kabsch`) follows the
    largest consistent group even when it holds less than half of the weight: at low overlap, the right
    correspondences can be outnumbered.
    """
    if int((weights > 0).sum()) < 3:
        return torch.zeros_like(weights)
    generator = torch.Generator(device=weights.device).manual_seed(seed)
    cumulative = torch.cumsum(weights, 0)
    draws = torch.rand((hypotheses, 3), generator=generator, dtype=weights.dtype, device=weights.device)
    picks = torch.searchsorted(cumulative, draws * cumulative[-1]).clamp(max=len(weights) - 1)  # (H, 3)
    poses, spans = triangle_kabsch(a[picks], b[picks])
    if not bool(spans.any()):
        return torch.zeros_like(weights)
    inliers = squared_residuals(poses, a, b) < threshold ** 2  # (H, N)
    support = torch.where(spans, inliers.to(weights.dtype) @ weights, -1.0)
    return weights * inliers[int(support.argmax())]


def triangle_kabsch(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`weighted_kabsch` (uniform weights) of H sets of 3 correspondences in closed form, and which sets
    span a triangle in both frames.

    a, b (H, 3, 3): the corners ("from" frame, "to" frame). Three points lie in a plane, so the best rotation
    maps the plane of ``a`` onto that of ``b`` (the rank-2 Kabsch solution does): in orthonormal frames of the
    two planes (first edge, in-plane normal to it, plane normal) the problem is a 2-D Procrustes one, solved by
    the rotation about the normal, or the half turn about the first edge followed by one, whichever fits better
    (``atan2`` of the summed in-plane products). Equal to the SVD solution up to rounding, several times faster
    than a batch of 3 x 3 SVDs. Returns (H, 3, 4) ``[R | t]`` and (H,) bool, False where either set is
    (near) collinear or repeats a corner (its pose is then meaningless)."""
    frame_a, spans_a = _triangle_frame(a)
    frame_b, spans_b = _triangle_frame(b)
    centre_a, centre_b = a.mean(-2), b.mean(-2)
    in_a = (a - centre_a[:, None]) @ frame_a  # (H, 3, 3) corner coordinates in the plane frames (z = 0)
    in_b = (b - centre_b[:, None]) @ frame_b
    ua, va, ub, vb = in_a[..., 0], in_a[..., 1], in_b[..., 0], in_b[..., 1]
    cos_turn, sin_turn = (ua * ub + va * vb).sum(-1), (ua * vb - va * ub).sum(-1)
    cos_flip, sin_flip = (ua * ub - va * vb).sum(-1), (ua * vb + va * ub).sum(-1)
    flip = torch.hypot(cos_flip, sin_flip) > torch.hypot(cos_turn, sin_turn)
    angle = torch.where(flip, torch.atan2(sin_flip, cos_flip), torch.atan2(sin_turn, cos_turn))
    cos, sin = torch.cos(angle), torch.sin(angle)
    sign = 1.0 - 2.0 * flip.to(a.dtype)  # -1: the half turn about the first edge comes first
    in_plane = a.new_zeros(a.shape[:-2] + (3, 3))
    in_plane[..., 0, 0], in_plane[..., 0, 1] = cos, -sin * sign
    in_plane[..., 1, 0], in_plane[..., 1, 1] = sin, cos * sign
    in_plane[..., 2, 2] = sign
    rotation = frame_b @ in_plane @ frame_a.transpose(-1, -2)
    translation = centre_b - (rotation @ centre_a[..., None])[..., 0]
    return torch.cat([rotation, translation[..., None]], -1), spans_a & spans_b


def _triangle_frame(corners: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(H, 3, 3) orthonormal frames (columns: first edge, in-plane normal to it, plane normal) of (H, 3, 3)
    triangle corners, and (H,) bool: the corners span a triangle (normal not below 1e-9 of the edge product)."""
    edge, other = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    normal = torch.linalg.cross(edge, other)
    edge_len, normal_len = edge.norm(dim=-1), normal.norm(dim=-1)
    spans = normal_len > 1e-9 * edge_len * other.norm(dim=-1)
    edge = edge / edge_len.clamp(min=1e-300)[:, None]
    normal = normal / normal_len.clamp(min=1e-300)[:, None]
    return torch.stack([edge, torch.linalg.cross(normal, edge), normal], -1), spans


def squared_residuals(poses: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(H, N) ``||R_h a_n + t_h - b_n||^2`` (up to rounding) of (H, 3, 4) poses over (N, 3) correspondences,
    expanded as ``|t|^2 + |a|^2 + |b|^2 + 2 (R^T t) . a - 2 t . b - 2 b^T R a`` so that one (H, 17) x (17, N)
    product replaces the (H, N, 3) moved points."""
    rot, trans = poses[:, :, :3], poses[:, :, 3]
    ones_h, ones_n = trans.new_ones(len(poses), 1), a.new_ones(len(a), 1)
    per_pose = torch.cat([2.0 * (rot.transpose(-1, -2) @ trans[..., None])[..., 0], -2.0 * trans,
                          -2.0 * rot.reshape(-1, 9), (trans ** 2).sum(-1, keepdim=True), ones_h], -1)
    per_point = torch.cat([a, b, (b[:, :, None] * a[:, None, :]).reshape(-1, 9), ones_n,
                           (a ** 2).sum(-1, keepdim=True) + (b ** 2).sum(-1, keepdim=True)], -1)
    return per_pose @ per_point.T.contiguous()
