"""Hard keypoint matches from the cross-encoder's features: one seed of the ICP polish (Registrar._seed_poses).

REGTR regresses, for every keypoint, its position in the other cloud. Its last transformer layer's features are
also trained to be discriminative (the InfoNCE loss, spec §10), so matching them gives a second, independent
set of correspondences: between real keypoints of both clouds, never an average of several. At low overlap a
regressed position can fall between surfaces, where a hard match cannot.
"""
from __future__ import annotations

import torch

__all__ = ["mutual_nearest"]


def mutual_nearest(src_feat: torch.Tensor, tgt_feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Keypoint pairs whose features are each other's most similar (cosine similarity).

    src_feat (N, d) source keypoint features, tgt_feat (M, d) target keypoint features (rows in keypoint order).
    Returns (K,) int64 source rows and (K,) int64 target rows, K <= min(N, M); both empty when a cloud has no
    keypoint.
    """
    if src_feat.ndim != 2 or tgt_feat.ndim != 2 or src_feat.shape[1] != tgt_feat.shape[1]:
        raise ValueError(f"features must be (N, d) and (M, d), got {tuple(src_feat.shape)} and {tuple(tgt_feat.shape)}")
    empty = torch.zeros(0, dtype=torch.int64, device=src_feat.device)
    if not len(src_feat) or not len(tgt_feat):
        return empty, empty
    similarity = torch.nn.functional.normalize(src_feat, dim=-1) @ torch.nn.functional.normalize(tgt_feat, dim=-1).T
    best_target = similarity.argmax(1)  # (N,)
    best_source = similarity.argmax(0)  # (M,)
    src_rows = torch.nonzero(best_source[best_target] == torch.arange(len(src_feat), device=src_feat.device))[:, 0]
    return src_rows, best_target[src_rows]
