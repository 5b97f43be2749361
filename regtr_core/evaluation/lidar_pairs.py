"""The pairs of the KITTI-style LiDAR registration protocol on one sequence with poses
(:class:`regtr_core.evaluation.lidar_sequences.LidarSequence`), with labels checked by ICP.

1. Candidates (:func:`candidate_pairs`): every pair of scans (target ``tgt`` < source ``src``) whose sensor
   positions are ``min_distance`` .. ``max_distance`` metres apart (None: no upper bound).
2. Draw (:func:`draw_pairs`): the first ``limit`` candidates of a seeded permutation, sorted; a smaller
   ``limit`` with the same seed gives a subset of a larger one.
3. Label check (:func:`check_label`): the stated label ``inv(poses[tgt]) @ poses[src]`` (source -> target) is
   the start of point-to-plane ICP, as the consecutive ``lidar_keyframes`` pairs were verified (data README):
   both scans voxel-downsampled at 0.1 m with normals of radius 1 m (30 neighbours), correspondence gate
   0.5 m, at most 100 iterations. The label is verified when ICP moves it by less than 0.10 m and 1 deg and
   at least 20 % of the downsampled source points have a target point within the 0.5 m gate at the refined
   pose (fitness). The consecutive pairs asked for a fitness of 0.3 at 0.2 m; at 10 to 30 m apart correct
   labels of Riverside02 have 0.04 to 0.3 at 0.2 m but 0.2 to 0.7 at 0.5 m, while pairs that do not overlap
   have almost none. The fitness check refuses pairs with too little overlap to verify (where ICP, finding no
   correspondences, would not move); the correction check refuses wrong odometry (a label 3 m off moves by
   about 0.2 m or more, often all the way back). The verified label is the ICP-refined pose. An error only
   along a direction the scene does not constrain (a straight corridor without cross structure) is not
   seen; such a pair is as ambiguous to the methods.
4. Random yaw (optional): the source is rotated about its sensor's z axis by a uniform random angle in
   [-180, 180) deg (seeded per pair), and its label composed with the inverse rotation.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from regtr_core.evaluation import metrics
from regtr_core.evaluation.metrics import yaw_pose
from regtr_core.evaluation.lidar_sequences import LidarSequence
from regtr_core.evaluation.protocols import BenchmarkDataError, progress

MIN_DISTANCE_M = 10.0
DEFAULT_LIMIT = 200  # pairs drawn per sequence: a few hundred at most, each checked by ICP


@dataclass(frozen=True)
class LabelCheck:
    """Settings of the ICP label check (module docstring): ``voxel_m``, ``normal_radius_m`` (30 neighbours),
    ``gate_m`` (correspondence distance, also the fitness's inlier distance), ``max_iteration``; verified when
    the correction is below ``max_correction_m`` and ``max_correction_deg`` and the fitness at least
    ``min_fitness``."""
    voxel_m: float = 0.1
    normal_radius_m: float = 1.0
    gate_m: float = 0.5
    max_iteration: int = 100
    max_correction_m: float = 0.10
    max_correction_deg: float = 1.0
    min_fitness: float = 0.2


@dataclass(frozen=True)
class LabelVerdict:
    """The label check of one pair: ``pose`` (4, 4) float64 the ICP-refined label (source -> target frame),
    ``correction_m`` / ``correction_deg`` how far ICP moved the stated label, ``fitness`` (0..1), ``verified``."""
    pose: np.ndarray
    correction_m: float
    correction_deg: float
    fitness: float
    verified: bool


@dataclass(frozen=True)
class LidarPair:
    """One drawn pair: scan indices ``tgt`` (target) and ``src`` (source), ``distance_m`` between their sensor
    positions, ``yaw_deg`` the yaw applied to the source about its z axis (0 without ``random_yaw``), the
    ``verdict`` of the label check and ``pose_gt`` (4, 4) float64: the verified label composed with the yaw,
    mapping the (rotated) source into the target's frame."""
    tgt: int
    src: int
    distance_m: float
    yaw_deg: float
    verdict: LabelVerdict
    pose_gt: np.ndarray

    def clouds(self, sequence: LidarSequence) -> tuple[np.ndarray, np.ndarray]:
        """(source (N, 3) float32, rotated by ``yaw_deg`` about its sensor's z axis; target (M, 3) float32, its
        sensor frame)."""
        src = metrics.transform_points(yaw_pose(self.yaw_deg), sequence.scans[self.src]).astype(np.float32)
        return src, sequence.scans[self.tgt]


@dataclass(frozen=True)
class PairSet:
    """The protocol's pairs of one sequence: ``pairs`` every drawn pair (verified or not, in (tgt, src)
    order), ``candidates`` how many pairs were in the distance range, and the settings they were built with."""
    sequence: str
    pairs: list[LidarPair]
    candidates: int
    min_distance_m: float
    max_distance_m: Optional[float]
    random_yaw: bool
    seed: int
    check: LabelCheck = field(default_factory=LabelCheck)

    @property
    def verified(self) -> list[LidarPair]:
        """The pairs whose label the check verified (the pairs that are registered and scored)."""
        return [p for p in self.pairs if p.verdict.verified]


def candidate_pairs(positions: np.ndarray, min_distance: float = MIN_DISTANCE_M,
                    max_distance: Optional[float] = None) -> np.ndarray:
    """(K, 2) int64 rows (tgt, src), tgt < src, of the scans whose positions (F, 3) (sequence frame) are
    ``min_distance`` <= d <= ``max_distance`` apart (no upper bound for None), sorted."""
    pos = np.asarray(positions, dtype=np.float64)
    tgt, src = np.triu_indices(len(pos), k=1)
    dist = np.linalg.norm(pos[src] - pos[tgt], axis=1)
    keep = dist >= min_distance
    if max_distance is not None:
        keep &= dist <= max_distance
    return np.stack([tgt[keep], src[keep]], axis=1).astype(np.int64)


def draw_pairs(candidates: np.ndarray, limit: Optional[int], seed: int = 0) -> np.ndarray:
    """The first ``limit`` (all for None) rows of ``candidates`` (K, 2) in a permutation seeded by ``seed``,
    sorted by (tgt, src)."""
    order = np.random.default_rng(seed).permutation(len(candidates))[:limit]
    return candidates[np.sort(order)]


def pair_yaw_deg(seed: int, tgt: int, src: int) -> float:
    """The random yaw of pair (tgt, src), uniform in [-180, 180) deg, from ``seed`` and the pair alone (so it
    does not depend on which other pairs are drawn)."""
    return float(np.random.default_rng([seed, tgt, src]).uniform(-180.0, 180.0))


def yawed_label(label: np.ndarray, yaw_deg: float) -> np.ndarray:
    """The label (4, 4) of a source rotated by ``yaw_deg`` about its z axis, from the label ``label`` (4, 4)
    of the unrotated source: ``label @ inv(Rz(yaw))``."""
    return np.asarray(label, dtype=np.float64) @ yaw_pose(-yaw_deg)


def check_label(src_xyz: np.ndarray, tgt_xyz: np.ndarray, label: np.ndarray,
                check: LabelCheck = LabelCheck()) -> LabelVerdict:
    """Point-to-plane ICP from ``label`` (4, 4, source -> target) on source (N, 3) and target (M, 3), each in its
    sensor frame, with the settings of ``check`` (module docstring)."""
    import open3d as o3d

    from regtr_core.evaluation.baselines.open3d_common import downsample_with_normals

    reg = o3d.pipelines.registration
    src, tgt = (downsample_with_normals(np.asarray(p, dtype=np.float64), check.voxel_m, check.normal_radius_m)
                for p in (src_xyz, tgt_xyz))
    start = np.asarray(label, dtype=np.float64)
    result = reg.registration_icp(src, tgt, check.gate_m, start, reg.TransformationEstimationPointToPlane(),
                                  reg.ICPConvergenceCriteria(max_iteration=check.max_iteration))
    pose = np.array(result.transformation, dtype=np.float64)
    moved_m = float(metrics.relative_translation_error(start, pose))
    moved_deg = float(metrics.relative_rotation_error(start, pose))
    fitness = float(result.fitness)  # inlier fraction of the source at gate_m, refined pose
    verified = moved_m < check.max_correction_m and moved_deg < check.max_correction_deg \
        and fitness >= check.min_fitness
    return LabelVerdict(pose, moved_m, moved_deg, fitness, verified)


def checked_pair(sequence: LidarSequence, tgt: int, src: int, random_yaw: bool, seed: int,
                 check: LabelCheck = LabelCheck()) -> LidarPair:
    """Pair (``tgt``, ``src``) of ``sequence``: its stated label ``inv(poses[tgt]) @ poses[src]`` checked by ICP
    (:func:`check_label`), the source under the pair's yaw (:func:`pair_yaw_deg`) when ``random_yaw``."""
    stated = metrics.invert_poses(sequence.poses[tgt]) @ sequence.poses[src]
    verdict = check_label(sequence.scans[src], sequence.scans[tgt], stated, check)
    yaw = pair_yaw_deg(seed, tgt, src) if random_yaw else 0.0
    distance = float(np.linalg.norm(sequence.positions()[src] - sequence.positions()[tgt]))
    return LidarPair(tgt, src, distance, yaw, verdict, yawed_label(verdict.pose, yaw))


def build_pairs(sequence: LidarSequence, min_distance: float = MIN_DISTANCE_M, max_distance: Optional[float] = None,
                limit: Optional[int] = DEFAULT_LIMIT, random_yaw: bool = False, seed: int = 0,
                check: LabelCheck = LabelCheck(), show_progress: bool = True) -> PairSet:
    """The protocol's pairs of ``sequence`` (module docstring): candidates in the distance range, the first
    ``limit`` of the ``seed``-ed draw, each label checked by ICP, with a random yaw of the source when
    ``random_yaw``. BenchmarkDataError when no pair is in the range, ``max_distance`` < ``min_distance`` or
    ``limit`` < 1."""
    if limit is not None and limit < 1:
        raise BenchmarkDataError(f"--limit must be at least 1, got {limit}")
    if max_distance is not None and max_distance < min_distance:
        raise BenchmarkDataError(f"--max-distance {max_distance} is below --min-distance {min_distance}")
    candidates = candidate_pairs(sequence.positions(), min_distance, max_distance)
    if not len(candidates):
        span = f"at least {min_distance:g}" if max_distance is None else f"{min_distance:g} to {max_distance:g}"
        raise BenchmarkDataError(f"no pair of the {len(sequence.scans)} scans of {sequence.name} is {span} m apart")
    drawn = draw_pairs(candidates, limit, seed)
    pairs = [checked_pair(sequence, tgt, src, random_yaw, seed, check)
             for tgt, src in progress(drawn.tolist(), len(drawn), f"{sequence.name} label check", show_progress)]
    return PairSet(sequence.name, pairs, len(candidates), min_distance, max_distance, random_yaw, seed, check)
