"""Registration and odometry metrics (numpy + scipy only).

Conventions: a pose is a (4, 4) float64 rigid transform mapping source -> target (``x_t = R x_s + t``);
batched functions accept (..., 4, 4) stacks. A trajectory is an (N, 4, 4) stack of sensor -> world
poses. Angles are returned in degrees, distances in the input unit (metres).

Contents:
* pair errors: :func:`relative_rotation_error` (RRE), :func:`relative_translation_error` (RTE),
  :func:`isotropic_errors` and :func:`dcp_errors` (ModelNet, spec §12), :func:`modified_chamfer`,
  :func:`registration_recall`, :func:`correspondence_errors`;
* 3DMatch / 3DLoMatch (Predator protocol, spec §12): :func:`read_gt_log`, :func:`read_gt_info`,
  :func:`write_est_log`, :func:`transformation_error_3dmatch`, :func:`evaluate_3dmatch_scene`,
  :func:`protocol_pair_mask`;
* odometry: :func:`umeyama_alignment`, :func:`absolute_trajectory_error`,
  :func:`relative_pose_error`, :func:`kitti_drift`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

KITTI_SEGMENT_LENGTHS_M: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
THREEDMATCH_RMSE_THRESHOLD_M = 0.2


class MetricInputError(ValueError):
    """Inputs to a metric have inconsistent shapes, are not finite, or a benchmark file is malformed."""


def as_poses(poses: np.ndarray, name: str) -> np.ndarray:
    """Validate a (..., 4, 4) finite pose stack and return it as float64."""
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise MetricInputError(f"{name} must have shape (..., 4, 4), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MetricInputError(f"{name} contains NaN or inf")
    return arr


def invert_poses(poses: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4) -> (..., 4, 4) using R^T, -R^T t."""
    poses = as_poses(poses, "poses")
    rot_t = np.swapaxes(poses[..., :3, :3], -1, -2)
    out = np.zeros_like(poses)
    out[..., :3, :3] = rot_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rot_t, poses[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rotation_angle_deg(rotations: np.ndarray) -> np.ndarray:
    """Geodesic angle of rotation matrices (..., 3, 3) in degrees: acos(clip((tr R - 1) / 2, -1, 1))."""
    rotations = np.asarray(rotations, dtype=np.float64)
    trace = np.trace(rotations, axis1=-2, axis2=-1)
    return np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))


def relative_rotation_error(pose_gt: np.ndarray, pose_est: np.ndarray) -> np.ndarray:
    """RRE in degrees: angle of R_gt^T R_est; poses (..., 4, 4) -> (...)."""
    pose_gt, pose_est = as_poses(pose_gt, "pose_gt"), as_poses(pose_est, "pose_est")
    delta = np.swapaxes(pose_gt[..., :3, :3], -1, -2) @ pose_est[..., :3, :3]
    return rotation_angle_deg(delta)


def relative_translation_error(pose_gt: np.ndarray, pose_est: np.ndarray) -> np.ndarray:
    """RTE = ||t_gt - t_est|| (input unit); poses (..., 4, 4) -> (...)."""
    pose_gt, pose_est = as_poses(pose_gt, "pose_gt"), as_poses(pose_est, "pose_est")
    return np.linalg.norm(pose_gt[..., :3, 3] - pose_est[..., :3, 3], axis=-1)


def isotropic_errors(pose_gt: np.ndarray, pose_est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ModelNet isotropic errors (spec §12): ΔT = T_gt^-1 T_est; (angle(R_Δ) deg, ||t_Δ||)."""
    delta = invert_poses(pose_gt) @ as_poses(pose_est, "pose_est")
    return rotation_angle_deg(delta[..., :3, :3]), np.linalg.norm(delta[..., :3, 3], axis=-1)


def dcp_errors(pose_gt: np.ndarray, pose_est: np.ndarray) -> dict[str, np.ndarray]:
    """DCP-style per-pair errors (spec §12) for (M, 4, 4) stacks.

    Euler angles are scipy's extrinsic 'xyz' in degrees. Returns per-pair arrays (M,): ``r_mse``,
    ``r_mae`` (mean over the 3 angles of squared / absolute differences), ``t_mse``, ``t_mae``.
    """
    pose_gt = as_poses(pose_gt, "pose_gt").reshape(-1, 4, 4)
    pose_est = as_poses(pose_est, "pose_est").reshape(-1, 4, 4)
    eul_gt = Rotation.from_matrix(pose_gt[:, :3, :3]).as_euler("xyz", degrees=True)
    eul_est = Rotation.from_matrix(pose_est[:, :3, :3]).as_euler("xyz", degrees=True)
    d_r = eul_gt - eul_est
    d_t = pose_gt[:, :3, 3] - pose_est[:, :3, 3]
    return {
        "r_mse": np.mean(d_r**2, axis=1),
        "r_mae": np.mean(np.abs(d_r), axis=1),
        "t_mse": np.mean(d_t**2, axis=1),
        "t_mae": np.mean(np.abs(d_t), axis=1),
    }


def yaw_pose(yaw_deg: float) -> np.ndarray:
    """(4, 4) float64 rotation by ``yaw_deg`` about the z axis (no translation)."""
    return axis_rotation_pose(2, yaw_deg)


def axis_rotation_pose(axis: int, degrees: float) -> np.ndarray:
    """(4, 4) float64 rotation by ``degrees`` about coordinate axis ``axis`` (0, 1, 2) through the origin."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, j = [k for k in range(3) if k != axis]  # the plane it turns, in right-handed order for x and z
    if axis == 1:
        i, j = j, i  # about y the plane is (z, x)
    pose = np.eye(4)
    pose[[i, i, j, j], [i, j, i, j]] = [c, -s, s, c]
    return pose


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) pose to (N, 3) points -> (N, 3) float64."""
    pose = as_poses(pose, "pose")
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise MetricInputError(f"points must have shape (N, 3), got {pts.shape}")
    return pts @ pose[:3, :3].T + pose[:3, 3]


def _mean_sq_nn(query: np.ndarray, reference: np.ndarray) -> float:
    dist, _ = cKDTree(reference).query(query, k=1)
    return float(np.mean(dist**2))


def modified_chamfer(points_src: np.ndarray, points_ref: np.ndarray, raw_points: np.ndarray,
                     pose_gt: np.ndarray, pose_est: np.ndarray) -> float:
    """ModelNet modified Chamfer distance (spec §12), squared distances.

    points_src (N, 3) source frame, points_ref (M, 3) reference frame, raw_points (K, 3) the clean
    cloud before cropping/transform (reference frame). ``X = T_est(points_src)``,
    ``src_clean = (T_est ∘ T_gt^-1)(raw)``; ``CD = mean_i min_j ||X_i - raw_j||^2 +
    mean_i min_j ||points_ref_i - src_clean_j||^2``.
    """
    src_warped = transform_points(pose_est, points_src)
    src_clean = transform_points(as_poses(pose_est, "pose_est") @ invert_poses(pose_gt), raw_points)
    ref = np.asarray(points_ref, dtype=np.float64)
    return _mean_sq_nn(src_warped, np.asarray(raw_points, dtype=np.float64)) + _mean_sq_nn(ref, src_clean)


def registration_recall(rre_deg: np.ndarray, rte: np.ndarray, rre_threshold_deg: float,
                        rte_threshold: float) -> float:
    """Fraction of pairs with RRE < rre_threshold_deg and RTE < rte_threshold (0 for no pairs)."""
    rre_deg, rte = np.asarray(rre_deg, dtype=np.float64), np.asarray(rte, dtype=np.float64)
    if rre_deg.shape != rte.shape:
        raise MetricInputError(f"rre and rte shapes differ: {rre_deg.shape} vs {rte.shape}")
    if rre_deg.size == 0:
        return 0.0
    return float(np.mean((rre_deg < rre_threshold_deg) & (rte < rte_threshold)))


def correspondence_errors(keypoints: np.ndarray, predicted: np.ndarray, pose_gt: np.ndarray) -> np.ndarray:
    """Per-keypoint error ||predicted_i - T_gt(keypoints_i)||: keypoints (N, 3) in their own frame,
    predicted (N, 3) their predicted positions in the other cloud's frame -> (N,)."""
    pred = np.asarray(predicted, dtype=np.float64)
    if pred.shape != np.shape(keypoints):
        raise MetricInputError(f"keypoints {np.shape(keypoints)} and predictions {pred.shape} differ in shape")
    return np.linalg.norm(pred - transform_points(pose_gt, keypoints), axis=1)


def overlap_mask(points: np.ndarray, other: np.ndarray, pose_gt: np.ndarray, radius: float) -> np.ndarray:
    """Ground-truth overlap: (N,) bool, True where T_gt(points_i) has a point of ``other`` (M, 3)
    within ``radius`` (spec §11: 0.0375 m for 3DMatch)."""
    dist, _ = cKDTree(np.asarray(other, dtype=np.float64)).query(transform_points(pose_gt, points), k=1)
    return dist < radius


# ------------------------------------------------------------------------------------------ 3DMatch
@dataclass
class LogFile:
    """A 3DMatch ``gt.log`` / ``est.log`` / ``gt.info`` file.

    pairs (M, 2) int64 fragment indices (i, j) as stored; num_fragments from the header's 3rd
    column; matrices (M, 4, 4) poses mapping fragment j into fragment i's frame, or (M, 6, 6) information
    matrices for ``gt.info``.
    """
    pairs: np.ndarray
    num_fragments: int
    matrices: np.ndarray


def _read_blocks(path: Path, rows: int) -> LogFile:
    path = Path(path)
    if not path.is_file():
        raise MetricInputError(f"benchmark file not found: {path}")
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    block = rows + 1
    if len(lines) == 0 or len(lines) % block:
        raise MetricInputError(f"{path}: expected blocks of 1 header + {rows} rows, got {len(lines)} lines")
    try:
        headers = np.array([[int(v) for v in ln[:3]] for ln in lines[::block]], dtype=np.int64)
        body = np.array([[float(v) for v in ln] for i, ln in enumerate(lines) if i % block], dtype=np.float64)
    except ValueError as exc:
        raise MetricInputError(f"{path}: malformed number ({exc})") from exc
    if headers.shape[1] != 3 or body.shape[1:] != (rows,):
        raise MetricInputError(f"{path}: rows must have {rows} values and headers 3")
    return LogFile(headers[:, :2], int(headers[0, 2]), body.reshape(-1, rows, rows))


def read_gt_log(path: Path) -> LogFile:
    """Read a 3DMatch trajectory log (``gt.log`` or ``est.log``): header ``i j n`` + 4 rows of a 4x4."""
    return _read_blocks(path, 4)


def read_gt_info(path: Path) -> LogFile:
    """Read ``gt.info``: header ``i j n`` + 6 rows of a 6x6 information matrix."""
    return _read_blocks(path, 6)


def write_est_log(path: Path, pairs: np.ndarray, poses: np.ndarray, num_fragments: int) -> None:
    """Write poses (M, 4, 4) for pairs (M, 2) = (tgt_idx, src_idx) in the 3DMatch log format
    (RegTR writes ``tgt_idx src_idx -1``-style headers; we store num_fragments as the 3rd column)."""
    poses = as_poses(poses, "poses").reshape(-1, 4, 4)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if len(pairs) != len(poses):
        raise MetricInputError(f"{len(pairs)} pairs but {len(poses)} poses")
    chunks = []
    for (i, j), pose in zip(pairs, poses):
        rows = "\n".join("\t".join(f"{v: .8e}" for v in row) for row in pose)
        chunks.append(f"{i}\t{j}\t{num_fragments}\n{rows}\n")
    Path(path).write_text("".join(chunks))


def rotation_to_quaternion_wxyz(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as (w, x, y, z) with w >= 0 for rotations (..., 3, 3)."""
    rotations = np.asarray(rotations, dtype=np.float64)
    xyzw = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_quat()
    xyzw = np.where(xyzw[:, 3:4] < 0, -xyzw, xyzw)
    return np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1).reshape(rotations.shape[:-2] + (4,))


def transformation_error_3dmatch(delta: np.ndarray, info: np.ndarray) -> np.ndarray:
    """3DMatch RMSE proxy e = x^T Ω x / Ω_00 with x = [t(ΔT); q_x, q_y, q_z] (q_w >= 0).

    delta (..., 4, 4) = T_gt^-1 T_est, info (..., 6, 6) -> (...) squared-metre values; success iff
    e <= 0.2^2.
    """
    delta = as_poses(delta, "delta")
    info = np.asarray(info, dtype=np.float64)
    if info.shape[-2:] != (6, 6):
        raise MetricInputError(f"info must have shape (..., 6, 6), got {info.shape}")
    x = np.concatenate([delta[..., :3, 3], rotation_to_quaternion_wxyz(delta[..., :3, :3])[..., 1:]], axis=-1)
    return np.einsum("...i,...ij,...j->...", x, info, x) / info[..., 0, 0]


def protocol_pair_mask(gt: LogFile) -> np.ndarray:
    """(M,) bool: the ``gt.log`` pairs the 3DMatch protocol scores, i.e. the ones
    :func:`evaluate_3dmatch_scene` evaluates (j - i > 1, and never the first pair stored in the file)."""
    keep = gt.pairs[:, 1] - gt.pairs[:, 0] > 1
    keep[:1] = False
    return keep


@dataclass
class SceneResult:
    """Per-scene 3DMatch evaluation. Per-pair arrays cover the evaluated GT pairs (in gt.log order)."""
    pairs: np.ndarray        # (K, 2) evaluated GT pairs (i, j), j - i > 1, first gt.log pair excluded
    error: np.ndarray        # (K,) e = x^T Ω x / Ω_00 (inf where no estimate was given)
    success: np.ndarray      # (K,) bool, e <= threshold^2
    rre_deg: np.ndarray      # (K,)
    rte: np.ndarray          # (K,)
    recall: float
    precision: float

    @property
    def median_rre_deg(self) -> float:
        """Median RRE over successful pairs (nan if none)."""
        return float(np.median(self.rre_deg[self.success])) if self.success.any() else float("nan")

    @property
    def median_rte(self) -> float:
        """Median RTE over successful pairs (nan if none)."""
        return float(np.median(self.rte[self.success])) if self.success.any() else float("nan")


def evaluate_3dmatch_scene(gt: LogFile, info: LogFile, est_pairs: np.ndarray, est_poses: np.ndarray,
                           threshold: float = THREEDMATCH_RMSE_THRESHOLD_M, missing: str = "fail") -> SceneResult:
    """Predator-protocol evaluation of one scene (spec §12).

    gt / info from :func:`read_gt_log` / :func:`read_gt_info` (same pair order). est_pairs (E, 2)
    (i, j) = (tgt_idx, src_idx), est_poses (E, 4, 4) mapping fragment j -> i. Only GT pairs with
    j - i > 1 count, and the first pair stored in gt.log is ignored entirely (the reference's mask
    stores its index 0, which reads as "absent"). GT pairs without an estimate count as failures
    (``missing="fail"``, the protocol) or are left out (``missing="skip"``, partial evaluations).
    """
    if missing not in ("fail", "skip"):
        raise MetricInputError(f"missing must be 'fail' or 'skip', got {missing!r}")
    if len(gt.pairs) != len(info.pairs) or np.any(gt.pairs != info.pairs):
        raise MetricInputError("gt.log and gt.info list different pairs")
    est_pairs = np.asarray(est_pairs, dtype=np.int64).reshape(-1, 2)
    est_poses = as_poses(est_poses, "est_poses").reshape(-1, 4, 4)
    if len(est_pairs) != len(est_poses):
        raise MetricInputError(f"{len(est_pairs)} estimate pairs but {len(est_poses)} poses")
    keep = (gt.pairs[:, 1] - gt.pairs[:, 0] > 1)
    keep[0] = False
    if np.any(est_pairs < 0):
        raise MetricInputError("estimate pair indices must be >= 0")
    n = max(gt.num_fragments, int(gt.pairs.max()) + 1, int(est_pairs.max(initial=0)) + 1)
    est_index = np.full((n, n), -1, dtype=np.int64)
    est_index[est_pairs[:, 0], est_pairs[:, 1]] = np.arange(len(est_pairs))
    if missing == "skip":
        keep &= est_index[gt.pairs[:, 0], gt.pairs[:, 1]] >= 0
    pairs = gt.pairs[keep]
    idx = est_index[pairs[:, 0], pairs[:, 1]]
    found = idx >= 0
    poses = np.tile(np.eye(4), (len(pairs), 1, 1))
    poses[found] = est_poses[idx[found]]
    gt_poses = gt.matrices[keep]
    error = np.where(found, transformation_error_3dmatch(invert_poses(gt_poses) @ poses, info.matrices[keep]), np.inf)
    success = error <= threshold**2
    n_res = int(found.sum())
    return SceneResult(
        pairs=pairs, error=error, success=success,
        rre_deg=np.where(found, relative_rotation_error(gt_poses, poses), np.inf),
        rte=np.where(found, relative_translation_error(gt_poses, poses), np.inf),
        recall=float(success.sum() / len(pairs)) if len(pairs) else float("nan"),
        precision=float(success.sum() / n_res) if n_res else 0.0,
    )


# ----------------------------------------------------------------------------------------- odometry
def _check_trajectories(traj_gt: np.ndarray, traj_est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    traj_gt, traj_est = as_poses(traj_gt, "traj_gt"), as_poses(traj_est, "traj_est")
    if traj_gt.ndim != 3 or traj_gt.shape != traj_est.shape:
        raise MetricInputError(f"trajectories must both be (N, 4, 4), got {traj_gt.shape} and {traj_est.shape}")
    if len(traj_gt) < 2:
        raise MetricInputError("trajectories need at least 2 poses")
    return traj_gt, traj_est


def umeyama_alignment(source: np.ndarray, target: np.ndarray, with_scale: bool = False) -> tuple[np.ndarray, float]:
    """Least-squares similarity (Umeyama 1991) with target ≈ s R source + t.

    source, target (N, 3) -> ((4, 4) rigid transform [R | t] (scale not folded in), s); s = 1
    unless ``with_scale``.
    """
    src, dst = np.asarray(source, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise MetricInputError(f"umeyama needs two (N>=3, 3) arrays, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rot = u @ sign @ vt
    scale = float(np.trace(np.diag(d) @ sign) / np.mean(np.sum(xs**2, axis=1))) if with_scale else 1.0
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = mu_d - scale * rot @ mu_s
    return pose, scale


def absolute_trajectory_error(traj_gt: np.ndarray, traj_est: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """ATE after SE(3) Umeyama alignment of the estimated positions onto the GT positions.

    traj_* (N, 4, 4) sensor -> world. Returns (RMSE, per-frame translation errors (N,), alignment
    (4, 4) applied to the estimate). Fewer than 3 frames: aligned by the first pose instead.
    """
    traj_gt, traj_est = _check_trajectories(traj_gt, traj_est)
    if len(traj_gt) >= 3:
        align, _ = umeyama_alignment(traj_est[:, :3, 3], traj_gt[:, :3, 3])
    else:
        align = traj_gt[0] @ invert_poses(traj_est[0])
    aligned = traj_est[:, :3, 3] @ align[:3, :3].T + align[:3, 3]
    err = np.linalg.norm(aligned - traj_gt[:, :3, 3], axis=1)
    return float(np.sqrt(np.mean(err**2))), err, align


def relative_pose_error(traj_gt: np.ndarray, traj_est: np.ndarray, delta: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """RPE per frame pair (i, i+delta): E = (G_i^-1 G_{i+d})^-1 (P_i^-1 P_{i+d}).

    Returns (translation error ||t(E)|| (N-d,), rotation error angle(R(E)) in degrees (N-d,)).
    """
    traj_gt, traj_est = _check_trajectories(traj_gt, traj_est)
    if not 1 <= delta < len(traj_gt):
        raise MetricInputError(f"delta must be in [1, {len(traj_gt) - 1}], got {delta}")
    rel_gt = invert_poses(traj_gt[:-delta]) @ traj_gt[delta:]
    rel_est = invert_poses(traj_est[:-delta]) @ traj_est[delta:]
    err = invert_poses(rel_gt) @ rel_est
    return np.linalg.norm(err[:, :3, 3], axis=1), rotation_angle_deg(err[:, :3, :3])


@dataclass
class DriftResult:
    """KITTI drift: mean translational error (%) and rotational error (deg / 100 m) over all segments."""
    translational_percent: float
    rotational_deg_per_100m: float
    segment_lengths_m: list[float]
    num_segments: int
    standard: bool           # True when the official 100..800 m segments were used
    per_length: dict[float, tuple[float, float, int]]  # length -> (t %, r deg/100 m, count)

    @property
    def label(self) -> str:
        """Human-readable description of the segments used."""
        if self.standard:
            return "KITTI drift over 100..800 m segments"
        lengths = ", ".join(f"{v:.3g}" for v in self.segment_lengths_m)
        return (f"drift over the available length (segments {lengths} m; sequence shorter than 100 m, "
                "not the KITTI standard)")


def kitti_drift(traj_gt: np.ndarray, traj_est: np.ndarray, lengths: Sequence[float] = KITTI_SEGMENT_LENGTHS_M,
                step: int = 10) -> DriftResult:
    """KITTI odometry devkit drift: for start frames every ``step`` frames and each segment length L,
    the first frame whose GT path distance exceeds start + L defines the segment; error
    E = (P_a^-1 P_b)^-1 (G_a^-1 G_b); t_err = ||t(E)|| / L, r_err = angle(E) / L.

    When no standard segment fits (path shorter than 100 m), lengths become 10 %, 20 %, ..., 80 %
    of the path length (``standard`` False). traj_* (N, 4, 4) sensor -> world.
    """
    traj_gt, traj_est = _check_trajectories(traj_gt, traj_est)
    steps = np.linalg.norm(np.diff(traj_gt[:, :3, 3], axis=0), axis=1)
    dist = np.concatenate([[0.0], np.cumsum(steps)])
    standard = True
    lengths = [float(v) for v in lengths]
    if dist[-1] <= min(lengths):
        if dist[-1] <= 0:
            raise MetricInputError("ground-truth trajectory does not move; drift is undefined")
        standard = False
        lengths = [float(dist[-1]) * k / 10.0 for k in range(1, 9)]
    starts = np.arange(0, len(dist), step)
    t_all, r_all, per_length = [], [], {}
    for length in lengths:
        ends = np.searchsorted(dist, dist[starts] + length, side="right")
        ok = ends < len(dist)
        a, b = starts[ok], ends[ok]
        if not len(a):
            continue
        err = invert_poses(invert_poses(traj_est[a]) @ traj_est[b]) @ (invert_poses(traj_gt[a]) @ traj_gt[b])
        t_err = np.linalg.norm(err[:, :3, 3], axis=1) / length
        r_err = rotation_angle_deg(err[:, :3, :3]) / length
        per_length[length] = (float(t_err.mean() * 100), float(r_err.mean() * 100), int(len(a)))
        t_all.append(t_err)
        r_all.append(r_err)
    if not t_all:
        raise MetricInputError("no drift segment fits the trajectory")
    t_cat, r_cat = np.concatenate(t_all), np.concatenate(r_all)
    return DriftResult(float(t_cat.mean() * 100), float(r_cat.mean() * 100), lengths, int(len(t_cat)),
                       standard, per_length)
