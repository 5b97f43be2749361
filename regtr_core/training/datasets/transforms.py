"""Pair-level numpy helpers shared by the dataset formats: GT overlap, rigid maths, augmentation.

A *pair sample* is a dict with ``src_xyz`` (N, 3) float32 source frame, ``tgt_xyz`` (M, 3) float32
target frame, ``pose`` (4, 4) float64 src->tgt (``x_t = R x_s + t``), ``src_overlap`` (N,) bool,
``tgt_overlap`` (M,) bool and ``name`` (str). Formats may add keys (e.g. ModelNet's ``raw``).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

Sample = dict[str, Any]


def apply_pose(pose: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """(N, 3) points mapped by a (4, 4) rigid ``pose``; keeps the dtype of ``xyz``."""
    return (xyz @ pose[:3, :3].T + pose[:3, 3]).astype(xyz.dtype, copy=False)


def invert_pose(pose: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform (float64)."""
    out = np.eye(4)
    out[:3, :3] = pose[:3, :3].T
    out[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
    return out


def make_pose(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(4, 4) float64 pose from a (3, 3) rotation and a (3,) translation."""
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = np.reshape(trans, 3)
    return out


def overlap_masks(src: np.ndarray, tgt: np.ndarray, pose: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """GT overlap: a point overlaps if the other cloud, GT-aligned, has a point within ``radius``.

    ``src`` (N, 3) source frame, ``tgt`` (M, 3) target frame, ``pose`` src->tgt. Returns (N,), (M,) bool.
    """
    warped = apply_pose(pose, src.astype(np.float64))
    d_src, _ = cKDTree(tgt).query(warped, k=1, distance_upper_bound=radius)
    d_tgt, _ = cKDTree(warped).query(tgt, k=1, distance_upper_bound=radius)
    return np.isfinite(d_src), np.isfinite(d_tgt)


def with_overlap(sample: Sample, radius: float) -> Sample:
    """``sample`` with ``src_overlap`` / ``tgt_overlap`` recomputed at ``radius``."""
    src_o, tgt_o = overlap_masks(sample["src_xyz"], sample["tgt_xyz"], sample["pose"], radius)
    return {**sample, "src_overlap": src_o, "tgt_overlap": tgt_o}


def random_small_rotation(rng: np.random.Generator, sigma_rad: float) -> np.ndarray:
    """exp(θ·u), u uniform on S², θ ~ N(0, sigma_rad²); returns (3, 3) float64."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(axis * rng.normal() * sigma_rad).as_matrix()


def perturb_rigid(sample: Sample, rng: np.random.Generator, rot_sigma: float, trans_sigma: float,
                  yaw_only: bool = False) -> Sample:
    """Paper augmentation step 1: rigidly perturb src (p=½) or tgt about its centroid; pose updated.

    Rotation exp(θ·u) with θ ~ N(0, rot_sigma²) rad (u = z axis when ``yaw_only``), translation
    N(0, trans_sigma²) per axis.
    """
    if yaw_only:
        rot = Rotation.from_rotvec([0.0, 0.0, rng.normal() * rot_sigma]).as_matrix()
    else:
        rot = random_small_rotation(rng, rot_sigma)
    trans = rng.normal(size=3) * trans_sigma
    key = "src_xyz" if rng.random() < 0.5 else "tgt_xyz"
    xyz = sample[key]
    centroid = xyz.mean(axis=0, dtype=np.float64)
    perturb = make_pose(rot, centroid + trans - rot @ centroid)
    out = {**sample, key: apply_pose(perturb, xyz)}
    if key == "src_xyz":
        out["pose"] = sample["pose"] @ invert_pose(perturb)
    else:
        out["pose"] = perturb @ sample["pose"]
    return out


def jitter(sample: Sample, rng: np.random.Generator, sigma: float, clip: float | None = None) -> Sample:
    """Add N(0, sigma²) noise per coordinate to both clouds (clipped to ±clip when given)."""
    out = dict(sample)
    for key in ("src_xyz", "tgt_xyz"):
        noise = rng.normal(scale=sigma, size=sample[key].shape)
        if clip is not None:
            noise = np.clip(noise, -clip, clip)
        out[key] = (sample[key] + noise).astype(np.float32)
    return out


def shuffle_truncate(sample: Sample, rng: np.random.Generator, max_points: int | None) -> Sample:
    """Shuffle each cloud (and its overlap mask); keep at most ``max_points`` random points."""
    out = dict(sample)
    for side in ("src", "tgt"):
        order = rng.permutation(sample[f"{side}_xyz"].shape[0])
        if max_points is not None:
            order = order[:max_points]
        out[f"{side}_xyz"] = sample[f"{side}_xyz"][order]
        out[f"{side}_overlap"] = sample[f"{side}_overlap"][order]
    return out


def rescale(sample: Sample, factor: float) -> Sample:
    """Both clouds and the pose's translation multiplied by ``factor`` (> 0); overlap masks kept (a uniform
    scale keeps which points overlap)."""
    out = {**sample, "pose": sample["pose"].copy()}
    for key in ("src_xyz", "tgt_xyz"):
        out[key] = (sample[key] * np.float32(factor)).astype(sample[key].dtype, copy=False)
    out["pose"][:3, 3] *= factor
    return out


def swap(sample: Sample) -> Sample:
    """Exchange source and target (pose inverted, overlap masks swapped)."""
    return {
        **sample,
        "src_xyz": sample["tgt_xyz"],
        "tgt_xyz": sample["src_xyz"],
        "src_overlap": sample["tgt_overlap"],
        "tgt_overlap": sample["src_overlap"],
        "pose": invert_pose(sample["pose"]),
    }


def paper_augment(sample: Sample, rng: np.random.Generator, *, rot_sigma: float = 0.1 * np.pi / np.sqrt(3),
                  trans_sigma: float = 0.1 / np.sqrt(3), noise: float = 0.005, max_points: int | None = 30000,
                  yaw_only: bool = False) -> Sample:
    """3DMatch training augmentation (spec §11) in order: perturb, jitter, shuffle/truncate, swap (p=½)."""
    out = perturb_rigid(sample, rng, rot_sigma, trans_sigma, yaw_only=yaw_only)
    out = jitter(out, rng, noise)
    out = shuffle_truncate(out, rng, max_points)
    return swap(out) if rng.random() < 0.5 else out
