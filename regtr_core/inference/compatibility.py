"""A rigid pose from putative correspondences by second-order spatial compatibility, instead of RANSAC.

Two correspondences (a_i, b_i), (a_j, b_j) are compatible when a rigid motion can explain both: their lengths
agree, ``| |a_i - a_j| - |b_i - b_j| | < distance``. Right correspondences are all compatible with each other, wrong
ones only by chance, so the number of correspondences compatible with both i and j (the second-order compatibility,
``C * (C @ C)``) is large only within the right set, even when it is a few percent of the matches. The pose is the
best of a few hundred small consensus fits, each grown from a seed correspondence with its most compatible
partners and weighted by their local compatibility, scored by how well it explains all correspondences.

This is the idea of second-order spatial compatibility from the point-cloud registration literature (SC2-PCR, Chen
et al., CVPR 2022), written here from its description; the numbers (seeds, consensus sizes) are this module's.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import torch

from regtr_core.inference.kabsch import weighted_kabsch

#: seed correspondences tried, at most (the highest local scores, spread out by non-maximum suppression)
SEED_COUNT = 300
#: the seeds' non-maximum suppression radius, in compatibility distances (source points)
SEED_RADIUS = 1.0
#: partners of a seed in its consensus fit: the most compatible ones
CONSENSUS_SIZE = 30
#: power iterations of the leading-eigenvector scores (they converge within ~10 on these matrices)
POWER_ITERATIONS = 20
#: refits of the best pose on the correspondences it explains
REFITS = 3
#: candidate poses scored at a time (bounds the (chunk, N, 3) residuals' memory)
SCORE_CHUNK = 100


def compatibility(a: torch.Tensor, b: torch.Tensor, distance: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, N) float32 0/1 first-order compatibility of correspondences a (N, 3) -> b (N, 3) (zero diagonal), and
    the (N, N) distances between the a points."""
    da = torch.cdist(a, a)
    c = ((da - torch.cdist(b, b)).abs() < distance).float()
    c.fill_diagonal_(0.0)
    return c, da


def leading_eigenvector(m: torch.Tensor, iterations: int = POWER_ITERATIONS) -> torch.Tensor:
    """(..., N) non-negative leading eigenvector of the non-negative symmetric (..., N, N) ``m`` (power iteration),
    scaled to a maximum of 1."""
    v = m.new_ones(m.shape[:-1])
    for _ in range(iterations):
        v = (m @ v[..., None])[..., 0]
        v = v / v.amax(-1, keepdim=True).clamp(min=1e-12)
    return v


def _seeds(score: torch.Tensor, da: torch.Tensor, radius: float, count: int) -> torch.Tensor:
    """Indices of up to ``count`` seed correspondences: those whose ``score`` (N,) is the highest of all whose
    source points lie within ``radius`` of theirs (``da`` (N, N) their distances; non-maximum suppression), best
    first."""
    neighbour_best = torch.where(da < radius, score[None, :], score.new_zeros(())).amax(1)
    local_max = torch.nonzero(score >= neighbour_best).flatten()
    order = torch.argsort(score[local_max], descending=True)
    return local_max[order[:count]]


def _transform(pose: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """(..., N, 3) points a moved by (..., 3, 4) poses."""
    return a @ pose[..., :3].transpose(-1, -2) + pose[..., None, :, 3]


def _candidate_poses(ta: torch.Tensor, tb: torch.Tensor, distance: float) -> torch.Tensor:
    """(S, 3, 4) float32 consensus fits of correspondences ta (N, 3) -> tb (N, 3), N >= 3: one per seed, each
    from the seed and its most compatible partners, weighted by their local second-order compatibility."""
    c, da = compatibility(ta, tb, distance)
    second = c * (c @ c)
    seeds = _seeds(leading_eigenvector(second), da, SEED_RADIUS * distance, SEED_COUNT)
    size = min(CONSENSUS_SIZE, len(ta))
    rows = second[seeds].clone()
    rows[torch.arange(len(seeds)), seeds] = float("inf")
    members = torch.topk(rows, size, dim=1).indices                         # (S, k), the seed first
    local = c[members[:, :, None], members[:, None, :]]                   # (S, k, k)
    weights = leading_eigenvector(local * (local @ local))
    return weighted_kabsch(ta[members], tb[members], weights)


def _explained(poses: torch.Tensor, ta: torch.Tensor, tb: torch.Tensor, distance: float) -> torch.Tensor:
    """(S,) how well each of the (S, 3, 4) poses explains the correspondences ta (N, 3) -> tb (N, 3): each with a
    residual r below ``distance`` counts ``1 - r / distance``."""
    residual = (_transform(poses, ta[None]) - tb[None]).norm(dim=-1)      # (S, N)
    return (1.0 - residual / distance).clamp(min=0.0).sum(-1)


def compatibility_pose(a: np.ndarray, b: np.ndarray, distance: float, max_matches: Optional[int] = None,
                       draws: int = 1, seed: int = 0) -> tuple[np.ndarray, int]:
    """The pose (4, 4) float64 mapping a (N, 3) onto b (N, 3) that best explains the correspondences (each with a
    residual r below ``distance``, same units, counts ``1 - r / distance``), refitted on those it explains, and how
    many it explains. Identity and 0 with fewer than 3 correspondences.

    The candidate fits come from at most ``max_matches`` correspondences (the cost grows with the cube of their
    number; None = all): beyond that from ``draws`` random draws of that many (``seed``), whose fits are pooled and
    all scored on every correspondence, which makes the pose depend less on one draw."""
    n = len(a)
    if n < 3:
        return np.eye(4), 0
    ta, tb = torch.as_tensor(a, dtype=torch.float32), torch.as_tensor(b, dtype=torch.float32)
    if max_matches is None or n <= max_matches:
        subsets = [np.arange(n)]
    else:
        rng = np.random.default_rng(seed)
        subsets = [rng.choice(n, max_matches, replace=False) for _ in range(draws)]
    poses = torch.cat([_candidate_poses(ta[rows], tb[rows], distance) for rows in subsets])
    score = torch.cat([_explained(chunk, ta, tb, distance) for chunk in poses.split(SCORE_CHUNK)])
    pose = poses[int(torch.argmax(score))]
    inliers = (_transform(pose, ta) - tb).norm(dim=-1) < distance
    for _ in range(REFITS):
        if int(inliers.sum()) < 3:
            break
        pose = weighted_kabsch(ta[inliers], tb[inliers])
        inliers = (_transform(pose, ta) - tb).norm(dim=-1) < distance
    out = np.eye(4)
    out[:3] = pose.double().numpy()
    return out, int(inliers.sum())
