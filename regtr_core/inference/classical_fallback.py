"""The pair pipeline's classical fallback: a global registration from FPFH matches for pairs whose network pose
the acceptance rule refuses (:meth:`regtr_core.inference.pair_registration.PairRegistration.register_pair`).

It uses the literature's feature settings (:mod:`regtr_core.inference.feature_ransac`: 5 cm voxel indoors, 0.3 m
outdoors) and matches only the points the network predicts to lie in the overlap (``min_overlap``), which is where
low-overlap pairs keep their few correct matches. The pose comes from the matches by second-order spatial
compatibility (``fpfh_sc2``, the default; :mod:`regtr_core.inference.compatibility`) or by RANSAC with a smaller
budget than the ``fpfh_ransac`` baseline's 4 000 000 hypotheses (``fpfh_ransac``). Its pose is polished and judged by the same rule as the network's
(``Registrar.polish_pose``); the choice of budget and overlap threshold is in docs/ACCEPTANCE.md.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
from scipy.spatial import cKDTree

from regtr_core.inference.feature_ransac import (FeatureCloud, PointFilter, RansacSettings,
                                                 compatibility_feature_pose, fpfh_features, ransac_pose,
                                                 standard_voxel_size)

FPFH_SC2, FPFH_RANSAC, NONE = "fpfh_sc2", "fpfh_ransac", "none"
#: the classical fallbacks (also the ``pose_source`` of the poses they produce)
CLASSICAL_FALLBACKS = (FPFH_SC2, FPFH_RANSAC)
PAIR_FALLBACKS = (*CLASSICAL_FALLBACKS, NONE)


def overlap_filter(keypoints: np.ndarray, overlap: np.ndarray, min_overlap: float) -> PointFilter:
    """A :data:`~regtr_core.inference.feature_ransac.PointFilter` keeping the points whose nearest network keypoint
    has a predicted overlap of at least ``min_overlap``; keypoints (K, 3) in the cloud's frame, overlap (K,) in
    [0, 1]."""
    tree = cKDTree(np.asarray(keypoints, dtype=np.float64))
    confident = np.asarray(overlap, dtype=np.float64) >= min_overlap

    def keep(points: np.ndarray) -> np.ndarray:
        return confident[tree.query(points)[1]]

    return keep


#: a cloud's network keypoints (K, 3) in its frame and their predicted overlap (K,), which guide the matching
KeypointOverlap = tuple[np.ndarray, np.ndarray]


def keypoint_overlap(result: Any, side: str) -> KeypointOverlap:
    """The ``side`` ("src" / "tgt") keypoints and predicted overlap of a network ``RegistrationResult``."""
    return getattr(result, f"{side}_keypoints"), getattr(result, f"{side}_overlap")


@dataclass(frozen=True)
class ClassicalFallback:
    """FPFH matching + a global estimator + ICP, matching only the points of each cloud whose nearest network
    keypoint has a predicted overlap of at least ``min_overlap`` (0 = every point). ``name``: the estimator,
    :data:`FPFH_SC2` (second-order spatial compatibility) or :data:`FPFH_RANSAC` (RANSAC with at most
    ``max_iteration`` hypotheses)."""

    max_iteration: int = 200_000
    min_overlap: float = 0.3
    name: str = FPFH_SC2

    def features(self, src_xyz: np.ndarray, tgt_xyz: np.ndarray) -> tuple[FeatureCloud, FeatureCloud]:
        """Both clouds' FPFH features at the target's standard voxel (5 cm indoors, 0.3 m outdoors); src_xyz (N, 3) /
        tgt_xyz (M, 3) finite, each in its own frame. Computed once per pair, for both directions."""
        voxel = standard_voxel_size(tgt_xyz)
        return fpfh_features(src_xyz, voxel), fpfh_features(tgt_xyz, voxel)

    def pose(self, src: FeatureCloud, tgt: FeatureCloud, src_guide: Optional[KeypointOverlap] = None,
             tgt_guide: Optional[KeypointOverlap] = None) -> np.ndarray:
        """(4, 4) float64 pose source -> target from the clouds' :meth:`features`; ``src_guide`` / ``tgt_guide``:
        each cloud's network keypoints and their predicted overlap (:func:`keypoint_overlap`), which restrict the
        matching (None = that cloud unguided)."""
        keep = [None if guide is None or self.min_overlap <= 0 else overlap_filter(*guide, self.min_overlap)
                for guide in (src_guide, tgt_guide)]
        if self.name == FPFH_RANSAC:
            return ransac_pose(src, tgt, RansacSettings(self.max_iteration), *keep)
        return compatibility_feature_pose(src, tgt, *keep)
