"""The KITTI-style LiDAR registration protocol on one sequence with poses, as a library: the pairs and their
ICP-checked labels (:mod:`regtr_core.evaluation.lidar_pairs`) registered by several methods interleaved
(:func:`run_lidar_interleaved`), scored and reported (:func:`format_lidar`; files by
:func:`regtr_core.evaluation.protocols.write_reports`). ``regtr-benchmark lidar`` is its command line.

Success: RRE < 5 deg and RTE < 2 m against the verified label (the KITTI rows of the registration
literature); RR = successes / registered pairs; RRE / RTE: median and mean over the successes; time: median
(and mean) wall time per pair of the method's call.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from regtr_core.evaluation import metrics
from regtr_core.evaluation.baselines import PairMethod
from regtr_core.evaluation.lidar_pairs import PairSet
from regtr_core.evaluation.lidar_sequences import LidarSequence
from regtr_core.evaluation.protocols import (BenchmarkDataError, acceptance_line, acceptance_summary, markdown_table,
                                             progress, register_interleaved, write_csv)

KITTI_RRE_DEG, KITTI_RTE_M = 5.0, 2.0
BENCHMARK = "LiDAR (KITTI protocol)"


def label_rows(pair_set: PairSet) -> list[dict[str, Any]]:
    """One row per drawn pair: indices, distance, yaw and the label check's correction, fitness, verdict."""
    return [{"tgt": p.tgt, "src": p.src, "distance_m": p.distance_m, "yaw_deg": p.yaw_deg,
             "correction_m": p.verdict.correction_m, "correction_deg": p.verdict.correction_deg,
             "fitness": p.verdict.fitness, "verified": p.verdict.verified} for p in pair_set.pairs]


def write_labels(out: Path, pair_set: PairSet) -> None:
    """``labels.csv`` in ``out``: :func:`label_rows` of every drawn pair (refused ones included)."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "labels.csv", label_rows(pair_set))


def run_lidar_interleaved(methods: Sequence[PairMethod], sequence: LidarSequence, pair_set: PairSet,
                          outs: Sequence[Path], show_progress: bool = True) -> list[dict[str, Any]]:
    """Register every verified pair of ``pair_set`` by each of ``methods`` in turn, the first method rotating
    from pair to pair (:func:`regtr_core.evaluation.protocols.register_interleaved`), write each method's
    ``pairs.csv`` into its folder of ``outs`` and return one summary dict per method. BenchmarkDataError when
    the check verified no pair."""
    pairs = pair_set.verified
    if not pairs:
        raise BenchmarkDataError(f"the label check refused all {len(pair_set.pairs)} drawn pairs of "
                                 f"{pair_set.sequence}")
    results: list[list[tuple[np.ndarray, float, dict[str, Any]]]] = [[] for _ in methods]
    label = " + ".join(m.name for m in methods)
    for k, pair in enumerate(progress(pairs, len(pairs), f"{pair_set.sequence} {label}", show_progress)):
        for j, estimate in enumerate(register_interleaved(methods, k, *pair.clouds(sequence))):
            results[j].append(estimate)
    return [_score(method, pair_set, est, out) for method, est, out in zip(methods, results, outs)]


def _median_mean(values: np.ndarray) -> tuple[float, float]:
    """(median, mean) of ``values``; nan for none."""
    return (float(np.median(values)), float(np.mean(values))) if len(values) else (float("nan"), float("nan"))


def _score(method: PairMethod, pair_set: PairSet, estimates: list[tuple[np.ndarray, float, dict[str, Any]]],
           out: Path) -> dict[str, Any]:
    """One method's ``pairs.csv`` under ``out`` and summary dict, from its (pose, ms, outcome) per verified pair
    (with ``acceptance`` when the method gives verdicts: :func:`regtr_core.evaluation.protocols.acceptance_summary`)."""
    pairs = pair_set.verified
    gt = np.stack([p.pose_gt for p in pairs])
    est = np.stack([pose for pose, *_ in estimates])
    times = np.array([ms for _, ms, _ in estimates])
    rre, rte = metrics.relative_rotation_error(gt, est), metrics.relative_translation_error(gt, est)
    success = (rre < KITTI_RRE_DEG) & (rte < KITTI_RTE_M)
    rows = [{"sequence": pair_set.sequence, "tgt": p.tgt, "src": p.src, "distance_m": p.distance_m,
             "yaw_deg": p.yaw_deg, "rre_deg": float(r), "rte_m": float(t), "success": bool(ok), "time_ms": float(ms),
             **outcome} for p, r, t, ok, ms, (_, _, outcome) in zip(pairs, rre, rte, success, times, estimates)]
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "pairs.csv", rows)
    (rre_median, rre_mean), (rte_median, rte_mean) = _median_mean(rre[success]), _median_mean(rte[success])
    time_median, time_mean = _median_mean(times)
    check = pair_set.check
    return {
        "benchmark": BENCHMARK, "method": method.name, "sequence": pair_set.sequence,
        "min_distance_m": pair_set.min_distance_m, "max_distance_m": pair_set.max_distance_m,
        "random_yaw": pair_set.random_yaw, "seed": pair_set.seed,
        "pairs_in_range": pair_set.candidates, "pairs_drawn": len(pair_set.pairs),
        "pairs_refused": len(pair_set.pairs) - len(pairs), "pairs_evaluated": len(pairs),
        "criterion": f"RRE < {KITTI_RRE_DEG:g} deg and RTE < {KITTI_RTE_M:g} m",
        "label_check": (f"point-to-plane ICP from inv(poses[tgt]) @ poses[src], voxel {check.voxel_m:g} m, normals "
                        f"{check.normal_radius_m:g} m, gate {check.gate_m:g} m, {check.max_iteration} iterations; "
                        f"verified: correction < {check.max_correction_m:g} m and < {check.max_correction_deg:g} "
                        f"deg, fitness at the gate >= {check.min_fitness:g}; label = the ICP pose"),
        "successes": int(success.sum()), "recall": float(success.mean()),
        "rre_deg_median": rre_median, "rre_deg_mean": rre_mean, "rte_m_median": rte_median, "rte_m_mean": rte_mean,
        "time_ms_median": time_median, "time_ms_mean": time_mean,
        **({"acceptance": acceptance_summary(rows)} if rows and "status" in rows[0] else {}),
    }


def format_lidar(summary: dict[str, Any]) -> str:
    """summary.md text for one method's summary of :func:`run_lidar_interleaved`."""
    s = summary
    upper = f"{s['max_distance_m']:g}" if s["max_distance_m"] is not None else "∞"
    yaw = ", source under a uniform random yaw" if s["random_yaw"] else ""
    table = markdown_table(
        ["pairs", "ok", "RR %", "RRE ° median", "RRE ° mean", "RTE m median", "RTE m mean", "time ms median",
         "time ms mean"],
        [(s["pairs_evaluated"], s["successes"], 100 * s["recall"], s["rre_deg_median"], s["rre_deg_mean"],
          s["rte_m_median"], s["rte_m_mean"], s["time_ms_median"], s["time_ms_mean"])])
    return (f"# {s['benchmark']} — {s['method']}\n\nSequence `{s['sequence']}`: pairs {s['min_distance_m']:g} to "
            f"{upper} m apart{yaw}; {s['pairs_in_range']} in range, {s['pairs_drawn']} drawn (seed {s['seed']}), "
            f"{s['pairs_refused']} refused by the label check, {s['pairs_evaluated']} registered.\n"
            f"Label check: {s['label_check']}.\nSuccess: {s['criterion']}; RRE / RTE over the successes; "
            f"time per pair.\n\n{table}{acceptance_line(s)}")
