"""Confidence score and 6x6 pose covariance of a REGTR result, from its weighted correspondences.

REGTR predicts, for every keypoint of both clouds, its position in the other cloud and an overlap
probability; the pose is the weighted Kabsch fit of both correspondence directions (spec §9).
This module measures how well that pose explains the correspondences the network itself trusts.
All formulas are written out in docs/COVARIANCE.md.

Frames: ``A`` = "from" points in the **source** frame, ``B`` = "to" points in the **target** frame,
``pose`` maps source -> target (``x_t = R x_s + t``); residuals and covariance are in the target frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from regtr_core.errors import RegistrationInputError

#: A keypoint counts as "confident" when its predicted overlap is at least this ...
CONFIDENT_OVERLAP = 0.5
#: ... and its residual is at most ``INLIER_SCALE * residual_scale``.
INLIER_SCALE = 1.0


@dataclass(frozen=True)
class Correspondences:
    """Both correspondence directions of one result, stacked like the Kabsch fit (spec §9).

    from_points: (M, 3) float64, source frame: [src_keypoints ; tgt_corr].
    to_points:   (M, 3) float64, target frame: [src_corr ; tgt_keypoints].
    weights:     (M,) float64 in [0, 1]: predicted overlap of the keypoint of each row.
    num_source:  rows [0, num_source) are source->target, the rest target->source.
    """

    from_points: np.ndarray
    to_points: np.ndarray
    weights: np.ndarray
    num_source: int


@dataclass(frozen=True)
class Confidence:
    """Quality of one registration.

    score: in [0, 1], ``agreement * certainty`` (docs/COVARIANCE.md §2).
    agreement: overlap-weighted mean of ``exp(-r^2 / (2 tau^2))``.
    certainty: overlap-weighted mean overlap ``sum(w^2) / sum(w)``.
    inlier_keypoints: keypoints with overlap >= 0.5 and residual <= tau.
    residual_scale: tau, input units (median keypoint spacing unless given).
    residuals: (M,) float64 residual norms, target frame, rows as in :class:`Correspondences`.
    covariance: (6, 6) float64, order (x, y, z, rot_x, rot_y, rot_z), target frame; ``inf`` on the
        diagonal when the fit is under-determined.
    sigma: unit-weight residual standard deviation per axis, input units.
    """

    score: float
    agreement: float
    certainty: float
    inlier_keypoints: int
    residual_scale: float
    residuals: np.ndarray
    covariance: np.ndarray
    sigma: float


def stack_correspondences(src_keypoints: np.ndarray, src_corr: np.ndarray, src_overlap: np.ndarray,
                          tgt_keypoints: np.ndarray, tgt_corr: np.ndarray,
                          tgt_overlap: np.ndarray) -> Correspondences:
    """Stack both directions: src_keypoints (Ns,3) source frame, src_corr (Ns,3) target frame,
    src_overlap (Ns,) or (Ns,1); tgt_keypoints (Nt,3) target frame, tgt_corr (Nt,3) source frame,
    tgt_overlap (Nt,). Overlaps are probabilities (clipped to [0, 1])."""
    parts = [np.asarray(a, dtype=np.float64) for a in
             (src_keypoints, src_corr, tgt_keypoints, tgt_corr)]
    for name, arr in zip(("src_keypoints", "src_corr", "tgt_keypoints", "tgt_corr"), parts):
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise RegistrationInputError(f"{name} must have shape (N, 3), got {arr.shape}")
    sk, sc, tk, tc = parts
    so = np.asarray(src_overlap, dtype=np.float64).reshape(-1)
    to = np.asarray(tgt_overlap, dtype=np.float64).reshape(-1)
    if sk.shape != sc.shape or so.shape[0] != sk.shape[0] or tk.shape != tc.shape or to.shape[0] != tk.shape[0]:
        raise RegistrationInputError("keypoints, correspondences and overlaps disagree in length")
    weights = np.clip(np.nan_to_num(np.concatenate([so, to]), nan=0.0), 0.0, 1.0)
    return Correspondences(np.concatenate([sk, tc]), np.concatenate([sc, tk]), weights, sk.shape[0])


def keypoint_spacing(points: np.ndarray) -> float:
    """Median nearest-neighbour distance of (N, 3) points (input units); 0.0 with fewer than 2."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[0] < 2:
        return 0.0
    dist, _ = cKDTree(pts).query(pts, k=2)
    return float(np.median(dist[:, 1]))


def skew(v: np.ndarray) -> np.ndarray:
    """(M, 3) vectors -> (M, 3, 3) cross-product matrices ``[v]x`` with ``[v]x u = v x u``."""
    z = np.zeros(v.shape[0])
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], -1),
                     np.stack([v[:, 2], z, -v[:, 0]], -1),
                     np.stack([-v[:, 1], v[:, 0], z], -1)], axis=1)


def pose_covariance(corr: Correspondences, pose: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Weighted least-squares covariance of ``pose`` (4x4 source->target).

    Perturbation ``R' = exp([dtheta]x) R``, ``t' = t + dt``: residual
    ``e_n = b_n - (R a_n + t)`` has Jacobian ``J_n = [I3, -[R a_n]x]`` w.r.t. ``(dt, dtheta)``.
    ``sigma^2 = sum w_n |e_n|^2 / (3 sum w_n - 6)``, ``cov = sigma^2 (sum w_n J_n^T J_n)^-1``.
    Returns (covariance (6,6), sigma, residual norms (M,)).
    """
    rot, trans = pose[:3, :3], pose[:3, 3]
    rotated = corr.from_points @ rot.T
    err = corr.to_points - (rotated + trans)
    res2 = np.einsum("ij,ij->i", err, err)
    w = corr.weights
    dof = 3.0 * w.sum() - 6.0
    jac = np.concatenate([np.broadcast_to(np.eye(3), (w.shape[0], 3, 3)), -skew(rotated)], axis=2)
    info = np.einsum("n,nki,nkj->ij", w, jac, jac)
    if dof <= 0.0 or np.linalg.cond(info) > 1e12:
        return np.diag(np.full(6, np.inf)), float("inf"), np.sqrt(res2)
    sigma2 = float(w @ res2) / dof
    cov = sigma2 * np.linalg.inv(info)
    return 0.5 * (cov + cov.T), float(np.sqrt(sigma2)), np.sqrt(res2)


def compute_confidence(corr: Correspondences, pose: np.ndarray,
                       residual_scale: float | None = None) -> Confidence:
    """Confidence of ``pose`` (4x4 float, source->target) given the correspondences.

    residual_scale: tau in input units; default = median nearest-neighbour spacing of the source
    keypoints and target keypoints (the coarsest KPConv grid, so it follows the input scale).
    """
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise RegistrationInputError(f"pose must be a finite 4x4 matrix, got shape {pose.shape}")
    if corr.weights.shape[0] == 0:
        raise RegistrationInputError("no correspondences")
    if residual_scale is None:
        n = corr.num_source
        residual_scale = max(keypoint_spacing(corr.from_points[:n]), keypoint_spacing(corr.to_points[n:]))
    tau = float(residual_scale)
    cov, sigma, res = pose_covariance(corr, pose)
    w = corr.weights
    wsum = float(w.sum())
    if tau <= 0.0 or wsum <= 0.0:
        return Confidence(0.0, 0.0, 0.0, 0, tau, res, cov, sigma)
    agreement = float(w @ np.exp(-0.5 * (res / tau) ** 2)) / wsum
    certainty = float(w @ w) / wsum
    inliers = int(np.count_nonzero((w >= CONFIDENT_OVERLAP) & (res <= INLIER_SCALE * tau)))
    return Confidence(agreement * certainty, agreement, certainty, inliers, tau, res, cov, sigma)
