"""Write evaluation results to a folder: CSV, summary.json / summary.md, trajectories, PNG plots."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from msg_tools.ground_truth import Trajectory, write_kitti, write_tum
from regtr_core.evaluation.protocols import markdown_table, write_csv, write_reports
from regtr_ros.evaluation import plots
from regtr_ros.evaluation.run import PairOutcome, ScanOutcome
from regtr_ros.evaluation.scoring import recall_key


def _fmt(v: Any, spec: str = ".3f") -> str:
    return "–" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def pair_markdown(summary: dict[str, Any], title: str) -> str:
    """summary.md of a pair-mode evaluation."""
    sources = ", ".join(f"{n} {name}" for name, n in summary.get("accepted_by_source", {}).items())
    accepted = f"{summary['accepted']}" + (f": {sources}" if sources else "")
    lines = [f"# {title}\n", f"Pairs: {summary['pairs']} (with pose {summary['with_pose']}, accepted {accepted}). "
             f"Latency median {_fmt(summary['latency_ms_median'], '.1f')} ms, "
             f"p95 {_fmt(summary['latency_ms_p95'], '.1f')} ms.\n"]
    if not summary["has_ground_truth"]:
        lines.append("No ground truth given: errors and recall not computed.\n")
        return "\n".join(lines)
    rows = [(f"RRE < {a:g}°, RTE < {b:g} m", 100 * summary["recall"][recall_key(a, b)],
             100 * summary["recall_of_accepted"][recall_key(a, b)]) for a, b in summary["recall_thresholds"]]
    if "recall_3dmatch" in summary:
        rows.append(("3DMatch criterion (RMSE via gt.info < 0.2 m)", 100 * summary["recall_3dmatch"], float("nan")))
    lines.append(markdown_table(["registration recall", "% of all pairs", "% of accepted pairs"], rows, ".1f"))
    lines.append(markdown_table(
        ["", "mean", "median", "p95"],
        [("RRE [deg]", summary["rre_deg_mean"], summary["rre_deg_median"], summary["rre_deg_p95"]),
         ("RTE [m]", summary["rte_m_mean"], summary["rte_m_median"], summary["rte_m_p95"]),
         (f"correspondence error in GT overlap [m] ({summary['overlap_keypoints']} keypoints)",
          summary["corr_error_m_mean"], summary["corr_error_m_median"], summary["corr_error_m_p95"]),
         ("latency [ms]", summary["latency_ms_mean"], summary["latency_ms_median"], summary["latency_ms_p95"])],
        ".4g"))
    return "\n".join(lines)


def odometry_markdown(summary: dict[str, Any], title: str) -> str:
    """summary.md of an odometry evaluation."""
    lines = [f"# {title}\n", f"Scans: {summary['scans']} (with pose {summary['with_pose']}; statuses "
             f"{summary['statuses']}). Latency median {_fmt(summary['latency_ms_median'], '.1f')} ms.\n"]
    if "ate_rmse_m" not in summary:
        lines.append("No ground truth given (or fewer than 2 poses): trajectory errors not computed.\n")
        return "\n".join(lines)
    drift = summary.get("drift", {})
    rows = [("path length [m]", summary["path_length_m"]), ("ATE RMSE (SE(3)-aligned) [m]", summary["ate_rmse_m"]),
            ("RPE translation mean [m/frame]", summary["rpe_trans_m_mean"]),
            ("RPE rotation mean [deg/frame]", summary["rpe_rot_deg_mean"])]
    if "translational_percent" in drift:
        rows += [("drift translational [%]", drift["translational_percent"]),
                 ("drift rotational [deg/100 m]", drift["rotational_deg_per_100m"])]
    lines.append(markdown_table(["metric", "value"], rows, ".4g"))
    lines.append(f"Drift: {drift.get('label', 'not computed')}.\n")
    return "\n".join(lines)


def write_pair_results(out: Path, name: str, rows: list[dict], summary: dict[str, Any],
                       outcomes: Sequence[PairOutcome], keypoints: bool = True) -> None:
    """pairs.csv, summary.json/md, error_cdf.png, latency.png and (``keypoints``: a method with
    predicted correspondences) correspondence_errors.png in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "pairs.csv", rows)
    if summary["has_ground_truth"]:
        plots.error_cdfs(out / "error_cdf.png", [("RRE [deg]", {name: [r["rre_deg"] for r in rows]}),
                                                  ("RTE [m]", {name: [r["rte_m"] for r in rows]})])
        if keypoints:
            plots.correspondence_errors(out / "correspondence_errors.png",
                                        np.concatenate([o.corr_errors for o in outcomes]))
    plots.latency_per_frame(out / "latency.png", {name: [o.latency_ms for o in outcomes]})
    write_reports(out, summary, pair_markdown(summary, f"{name} — pair evaluation"))


def write_odometry_results(out: Path, name: str, rows: list[dict], summary: dict[str, Any],
                           outcomes: Sequence[ScanOutcome], estimate: np.ndarray,
                           ground_truth: Optional[np.ndarray]) -> None:
    """frames.csv, trajectories (TUM + KITTI), summary.json/md, trajectory.png, error_cdf.png, latency.png."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "frames.csv", rows)
    stamps = np.array([o.stamp_ns for o in outcomes if o.pose is not None], dtype=np.int64)
    if len(stamps):
        write_tum(out / "estimate_tum.txt", Trajectory(stamps, estimate))
        write_kitti(out / "estimate_kitti.txt", Trajectory(stamps, estimate))
    if ground_truth is not None:
        write_tum(out / "groundtruth_tum.txt", Trajectory(stamps, ground_truth))
        write_kitti(out / "groundtruth_kitti.txt", Trajectory(stamps, ground_truth))
    aligned = estimate
    if "alignment" in summary:
        aligned = summary["alignment"] @ estimate
    plots.trajectory_top_view(out / "trajectory.png", {f"{name} (SE(3)-aligned)" if ground_truth is not None
                                                       else name: aligned}, ground_truth)
    if ground_truth is not None:
        plots.error_cdfs(out / "error_cdf.png", [("RPE translation [m]", {name: [r["rpe_trans_m"] for r in rows[1:]]}),
                                                  ("RPE rotation [deg]", {name: [r["rpe_rot_deg"] for r in rows[1:]]}),
                                                  ("ATE error [m]", {name: [r["ate_error_m"] for r in rows]})])
    plots.latency_per_frame(out / "latency.png", {name: [o.latency_ms for o in outcomes]})
    write_reports(out, summary, odometry_markdown(summary, f"{name} — odometry evaluation"))

