"""Classical global registration: FPFH features, RANSAC (or second-order spatial compatibility) over their
nearest-neighbour matches, point-to-plane ICP.

One implementation behind both the ``fpfh_ransac`` baseline (:mod:`regtr_core.evaluation.baselines.fpfh_ransac`, the
literature's settings) and the pair pipeline's classical fallback (:mod:`regtr_core.inference.classical_fallback`).
Every radius is a multiple of the voxel v: normals 2 v (30 neighbours), FPFH 5 v (100 neighbours), RANSAC on 3
feature matches with inlier distance 1.5 v and the edge-length checker 0.9, then ICP at 1.5 v (Open3D).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np

from regtr_core.inference.profiles import MAX_RGBD_EXTENT_M, robust_extent

INDOOR_VOXEL_M = 0.05   # 3DMatch (FPFH + RANSAC rows of the 3DMatch / 3DLoMatch literature)
OUTDOOR_VOXEL_M = 0.3   # KITTI
NORMAL_RADIUS_VOXELS, NORMAL_NEIGHBOURS = 2.0, 30
FEATURE_RADIUS_VOXELS, FEATURE_NEIGHBOURS = 5.0, 100
INLIER_DISTANCE_VOXELS = 1.5
EDGE_LENGTH_SIMILARITY = 0.9
#: the compatibility estimator: correspondences per draw at most (drawn at random beyond; its cost grows with their
#: cube), the draws whose fits are pooled, and the length difference up to which two correspondences are compatible,
#: in voxels (chosen on the validation scene, docs/ACCEPTANCE.md "When the rule refuses")
MAX_COMPATIBILITY_MATCHES, COMPATIBILITY_DRAWS, COMPATIBILITY_VOXELS = 2000, 4, 2.0
#: the literature's RANSAC budget for FPFH matches (the fpfh_ransac baseline's, and pair mode's opt-in exhaustive step)
LITERATURE_RANSAC_ITERATIONS = 4_000_000
#: fewer kept points than this on either side: the correspondence filter is not applied (RANSAC needs matches)
MIN_FILTERED_POINTS = 100

#: a correspondence filter: (K, 3) float64 downsampled points of one cloud (its frame) -> (K,) bool, the points whose
#: features may be matched
PointFilter = Callable[[np.ndarray], np.ndarray]


def standard_voxel_size(xyz: np.ndarray) -> float:
    """The literature's voxel for a cloud (N, 3) in metres: ``INDOOR_VOXEL_M`` for indoor scenes and objects,
    ``OUTDOOR_VOXEL_M`` for outdoor scans, told apart by the robust extent as the bundled model profiles are
    (``profiles.MAX_RGBD_EXTENT_M``)."""
    return INDOOR_VOXEL_M if robust_extent(xyz) <= MAX_RGBD_EXTENT_M else OUTDOOR_VOXEL_M


@dataclass(frozen=True)
class RansacSettings:
    """RANSAC budget and the steps around it: at most ``max_iteration`` hypotheses, stopping once ``confidence``
    is reached; ``mutual_filter``: keep only mutual feature matches; ``icp``: point-to-plane ICP from the RANSAC
    pose; ``seed``: Open3D's random seed (results are reproducible)."""

    max_iteration: int = LITERATURE_RANSAC_ITERATIONS
    confidence: float = 0.999
    mutual_filter: bool = False
    icp: bool = True
    seed: int = 0


def downsample_with_normals(xyz: np.ndarray, voxel: float, normal_radius: float,
                            max_nn: int = NORMAL_NEIGHBOURS) -> "o3d.geometry.PointCloud":  # noqa: F821
    """(N, 3) float64 -> voxel-downsampled Open3D cloud with normals estimated in ``normal_radius``."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(xyz, dtype=np.float64)))
    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius, max_nn=max_nn))
    return down


@dataclass(frozen=True)
class FeatureCloud:
    """One cloud ready for FPFH matching: ``points`` its voxel-downsampled Open3D cloud with normals (its own frame),
    ``features`` their FPFH features (33 x K), ``voxel`` the voxel v they were computed at (input units)."""

    points: Any
    features: Any
    voxel: float


def fpfh_features(xyz: np.ndarray, voxel: float) -> FeatureCloud:
    """(N, 3) finite points -> their :class:`FeatureCloud` at voxel ``voxel``: normals 2 v, FPFH 5 v."""
    import open3d as o3d

    down = downsample_with_normals(xyz, voxel, NORMAL_RADIUS_VOXELS * voxel)
    features = o3d.pipelines.registration.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(
        radius=FEATURE_RADIUS_VOXELS * voxel, max_nn=FEATURE_NEIGHBOURS))
    return FeatureCloud(down, features, voxel)


def _matchable(cloud: FeatureCloud, keep: Optional[PointFilter]) -> tuple:
    """The points and features of ``cloud`` that ``keep`` selects (all without a filter, or when it selects fewer
    than ``MIN_FILTERED_POINTS``)."""
    if keep is None:
        return cloud.points, cloud.features
    rows = np.flatnonzero(keep(np.asarray(cloud.points.points)))
    if len(rows) < MIN_FILTERED_POINTS:
        return cloud.points, cloud.features
    import open3d as o3d

    kept = o3d.pipelines.registration.Feature()
    kept.data = np.asarray(cloud.features.data)[:, rows]
    return cloud.points.select_by_index(rows), kept


def ransac_pose(src: FeatureCloud, tgt: FeatureCloud, settings: RansacSettings = RansacSettings(),
                src_keep: Optional[PointFilter] = None, tgt_keep: Optional[PointFilter] = None) -> np.ndarray:
    """(4, 4) float64 pose source -> target of RANSAC over the FPFH matches of ``src`` / ``tgt`` (+ ICP), at the
    target's voxel. ``src_keep`` / ``tgt_keep``: optional :data:`PointFilter` of the downsampled points whose features
    take part in the matching (ICP uses the whole clouds)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    (src_match, src_features), (tgt_match, tgt_features) = _matchable(src, src_keep), _matchable(tgt, tgt_keep)
    inlier = INLIER_DISTANCE_VOXELS * tgt.voxel
    o3d.utility.random.seed(settings.seed)
    result = reg.registration_ransac_based_on_feature_matching(
        src_match, tgt_match, src_features, tgt_features, settings.mutual_filter, inlier,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(EDGE_LENGTH_SIMILARITY),
         reg.CorrespondenceCheckerBasedOnDistance(inlier)],
        reg.RANSACConvergenceCriteria(settings.max_iteration, settings.confidence))
    pose = np.array(result.transformation, dtype=np.float64)
    return icp_polish(src, tgt, pose) if settings.icp else pose


def icp_polish(src: FeatureCloud, tgt: FeatureCloud, pose: np.ndarray) -> np.ndarray:
    """(4, 4) float64: ``pose`` (source -> target) polished by point-to-plane ICP of the downsampled clouds at the
    inlier distance 1.5 v of the target's voxel (Open3D)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    return np.array(reg.registration_icp(src.points, tgt.points, INLIER_DISTANCE_VOXELS * tgt.voxel, pose,
                                         reg.TransformationEstimationPointToPlane()).transformation, dtype=np.float64)


def feature_matches(src: FeatureCloud, tgt: FeatureCloud, src_keep: Optional[PointFilter] = None,
                    tgt_keep: Optional[PointFilter] = None) -> tuple[np.ndarray, np.ndarray]:
    """Putative correspondences: every matchable source point with its nearest target point in FPFH space and every
    matchable target point with its nearest source point (``src_keep`` / ``tgt_keep`` as :func:`ransac_pose`),
    without duplicates. Returns a (K, 3) source frame, b (K, 3) target frame, float64."""
    from scipy.spatial import cKDTree

    (src_match, src_features), (tgt_match, tgt_features) = _matchable(src, src_keep), _matchable(tgt, tgt_keep)
    a_points, b_points = np.asarray(src_match.points), np.asarray(tgt_match.points)
    a_features, b_features = np.asarray(src_features.data).T, np.asarray(tgt_features.data).T
    forward = cKDTree(b_features).query(a_features)[1]
    backward = cKDTree(a_features).query(b_features)[1]
    pairs = np.unique(np.concatenate([np.stack([np.arange(len(a_points)), forward], 1),
                                      np.stack([backward, np.arange(len(b_points))], 1)]), axis=0)
    return a_points[pairs[:, 0]], b_points[pairs[:, 1]]


def compatibility_feature_pose(src: FeatureCloud, tgt: FeatureCloud, src_keep: Optional[PointFilter] = None,
                               tgt_keep: Optional[PointFilter] = None) -> np.ndarray:
    """(4, 4) float64 pose source -> target from the FPFH matches (:func:`feature_matches`) by second-order spatial
    compatibility (:func:`regtr_core.inference.compatibility.compatibility_pose`, compatibility distance
    ``COMPATIBILITY_VOXELS`` v, ``COMPATIBILITY_DRAWS`` draws of at most ``MAX_COMPATIBILITY_MATCHES`` matches),
    then ICP as :func:`ransac_pose`."""
    from regtr_core.inference.compatibility import compatibility_pose

    a, b = feature_matches(src, tgt, src_keep, tgt_keep)
    pose, _ = compatibility_pose(a, b, COMPATIBILITY_VOXELS * tgt.voxel, MAX_COMPATIBILITY_MATCHES,
                                 COMPATIBILITY_DRAWS)
    return icp_polish(src, tgt, pose)


def fpfh_ransac_pose(src_xyz: np.ndarray, tgt_xyz: np.ndarray, voxel: float,
                     settings: RansacSettings = RansacSettings()) -> np.ndarray:
    """(4, 4) float64 pose source -> target of FPFH + RANSAC (+ ICP) at voxel ``voxel`` (input units); src_xyz (N, 3),
    tgt_xyz (M, 3): finite points, each in its own frame."""
    return ransac_pose(fpfh_features(src_xyz, voxel), fpfh_features(tgt_xyz, voxel), settings)
