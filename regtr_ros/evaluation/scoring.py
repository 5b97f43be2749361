"""Per-pair / per-frame tables and summaries from run outcomes (metrics in regtr_core.evaluation.metrics).

Pair mode: a pair without a pose (invalid input) counts as a failure in every recall; RRE / RTE
statistics are over pairs with a pose. Odometry: scans without a pose are left out of the
trajectories (their number is reported); ATE is the RMSE after SE(3) Umeyama alignment, RPE is
frame-to-frame, drift follows the KITTI devkit (or the available length for short sequences).
"""
from __future__ import annotations

from collections import Counter
from typing import Any, Optional, Sequence

import numpy as np

from regtr_core.evaluation import metrics
from regtr_ros.evaluation.run import PairOutcome, ScanOutcome

DEFAULT_THRESHOLDS: tuple[tuple[float, float], ...] = ((15.0, 0.3), (5.0, 0.1))


def parse_thresholds(text: str) -> list[tuple[float, float]]:
    """``"15:0.3,5:0.1"`` -> [(15.0, 0.3), (5.0, 0.1)] (RRE degrees : RTE metres)."""
    out = []
    for item in (t for t in text.split(",") if t.strip()):
        try:
            rre, rte = (float(v) for v in item.split(":"))
        except ValueError as exc:
            raise ValueError(f"recall threshold {item!r} is not RRE_DEG:RTE_M") from exc
        if rre <= 0 or rte <= 0:
            raise ValueError(f"recall thresholds must be positive, got {item!r}")
        out.append((rre, rte))
    if not out:
        raise ValueError("no recall thresholds given")
    return out


def _stats(values: np.ndarray, prefix: str) -> dict[str, float]:
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if not values.size:
        return {f"{prefix}_mean": float("nan"), f"{prefix}_median": float("nan"), f"{prefix}_p95": float("nan")}
    return {f"{prefix}_mean": float(values.mean()), f"{prefix}_median": float(np.median(values)),
            f"{prefix}_p95": float(np.percentile(values, 95))}


def recall_key(rre: float, rte: float) -> str:
    """Summary key of one recall threshold."""
    return f"recall_rre{rre:g}_rte{rte:g}"


def score_pairs(outcomes: Sequence[PairOutcome], gt_poses: Optional[np.ndarray],
                thresholds: Sequence[tuple[float, float]] = DEFAULT_THRESHOLDS,
                infos: Optional[np.ndarray] = None) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Rows (one per pair) and the summary. gt_poses (P, 4, 4) source -> target or None; infos
    (P, 6, 6) gt.info matrices for the 3DMatch criterion (e <= 0.2^2) or None."""
    n = len(outcomes)
    has_pose = np.array([o.pose is not None for o in outcomes], dtype=bool)
    poses = np.stack([o.pose if o.pose is not None else np.eye(4) for o in outcomes]) if n else np.zeros((0, 4, 4))
    rre = np.full(n, np.nan)
    rte = np.full(n, np.nan)
    crit = np.full(n, np.nan)
    if gt_poses is not None and n:
        rre[has_pose] = metrics.relative_rotation_error(gt_poses[has_pose], poses[has_pose])
        rte[has_pose] = metrics.relative_translation_error(gt_poses[has_pose], poses[has_pose])
        if infos is not None:
            delta = metrics.invert_poses(gt_poses[has_pose]) @ poses[has_pose]
            crit[has_pose] = metrics.transformation_error_3dmatch(delta, infos[has_pose])
    rows = []
    for k, o in enumerate(outcomes):
        errs = o.corr_errors
        row = {"source_stamp_ns": o.source_stamp_ns, "target_stamp_ns": o.target_stamp_ns, "status": o.status,
               "accepted": o.accepted, "pose_source": o.pose_source, "confidence": o.confidence, "latency_ms": o.latency_ms, "time_ms": o.time_ms,
               "rre_deg": rre[k], "rte_m": rte[k],
               "corr_rmse_m": float(np.sqrt(np.mean(errs**2))) if errs.size else float("nan"),
               "overlap_keypoints": int(errs.size)}
        if infos is not None:
            row["rmse_3dmatch_m2"] = crit[k]
            row["success_3dmatch"] = bool(crit[k] <= metrics.THREEDMATCH_RMSE_THRESHOLD_M**2)
        rows.append(row)
    summary: dict[str, Any] = {
        "pairs": n, "with_pose": int(has_pose.sum()), "accepted": int(sum(o.accepted for o in outcomes)),
        "accepted_by_source": dict(sorted(Counter(o.pose_source for o in outcomes if o.accepted and o.pose_source)
                                          .items())),
        "has_ground_truth": gt_poses is not None,
        **_stats(np.array([o.latency_ms for o in outcomes]), "latency_ms"),
        **_stats(np.array([o.time_ms for o in outcomes]), "time_ms"),
        **_stats(np.array([o.confidence for o in outcomes]), "confidence"),
    }
    if gt_poses is not None:
        ok = np.nan_to_num(rre, nan=np.inf), np.nan_to_num(rte, nan=np.inf)
        summary["recall_thresholds"] = [[a, b] for a, b in thresholds]
        summary["recall"] = {recall_key(a, b): metrics.registration_recall(ok[0], ok[1], a, b) for a, b in thresholds}
        acc = np.array([o.accepted for o in outcomes], dtype=bool)
        summary["recall_of_accepted"] = {
            recall_key(a, b): metrics.registration_recall(ok[0][acc], ok[1][acc], a, b) if acc.any() else float("nan")
            for a, b in thresholds}
        summary.update(_stats(rre, "rre_deg"))
        summary.update(_stats(rte, "rte_m"))
        all_corr = np.concatenate([o.corr_errors for o in outcomes]) if n else np.zeros(0)
        summary["overlap_keypoints"] = int(all_corr.size)
        summary.update(_stats(all_corr, "corr_error_m"))
        if infos is not None:
            summary["recall_3dmatch"] = float(np.mean(np.nan_to_num(crit, nan=np.inf)
                                                      <= metrics.THREEDMATCH_RMSE_THRESHOLD_M**2))
    return rows, summary


def score_odometry(outcomes: Sequence[ScanOutcome], gt_traj: Optional[np.ndarray]
                   ) -> tuple[list[dict[str, Any]], dict[str, Any], np.ndarray]:
    """Rows (one per scan), summary and the estimated trajectory (K, 4, 4) of the scans with a pose.

    gt_traj: (K, 4, 4) ground truth at those K scans (relative to the first) or None.
    """
    valid = [o for o in outcomes if o.pose is not None]
    est = np.stack([o.pose for o in valid]) if valid else np.zeros((0, 4, 4))
    k = len(valid)
    ate_err = np.full(k, np.nan)
    rpe_t = np.full(k, np.nan)
    rpe_r = np.full(k, np.nan)
    summary: dict[str, Any] = {
        "scans": len(outcomes), "with_pose": k, "accepted": int(sum(o.accepted for o in outcomes)),
        "statuses": {s: sum(o.status == s for o in outcomes) for s in sorted({o.status for o in outcomes})},
        "has_ground_truth": gt_traj is not None,
        **_stats(np.array([o.latency_ms for o in outcomes]), "latency_ms"),
        **_stats(np.array([o.time_ms for o in outcomes]), "time_ms"),
    }
    if gt_traj is not None and k >= 2:
        ate, ate_err, align = metrics.absolute_trajectory_error(gt_traj, est)
        rpe_t[1:], rpe_r[1:] = metrics.relative_pose_error(gt_traj, est)
        summary.update({"ate_rmse_m": ate, **_stats(rpe_t, "rpe_trans_m"), **_stats(rpe_r, "rpe_rot_deg"),
                        "path_length_m": float(np.sum(np.linalg.norm(np.diff(gt_traj[:, :3, 3], axis=0), axis=1))),
                        "alignment": align})
        try:
            drift = metrics.kitti_drift(gt_traj, est)
            summary["drift"] = {"label": drift.label, "standard": drift.standard,
                                "translational_percent": drift.translational_percent,
                                "rotational_deg_per_100m": drift.rotational_deg_per_100m,
                                "segment_lengths_m": drift.segment_lengths_m, "segments": drift.num_segments}
        except metrics.MetricInputError as exc:
            summary["drift"] = {"label": f"not computed: {exc}"}
    rows = []
    index = {id(o): i for i, o in enumerate(valid)}
    for o in outcomes:
        i = index.get(id(o))
        rows.append({"stamp_ns": o.stamp_ns, "status": o.status, "accepted": o.accepted, "confidence": o.confidence,
                     "latency_ms": o.latency_ms, "time_ms": o.time_ms,
                     "ate_error_m": ate_err[i] if i is not None else float("nan"),
                     "rpe_trans_m": rpe_t[i] if i is not None else float("nan"),
                     "rpe_rot_deg": rpe_r[i] if i is not None else float("nan")})
    return rows, summary, est
