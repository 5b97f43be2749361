"""``regtr-compare``: REGTR and baselines side by side on exactly the same clouds.

    regtr-compare INPUT --methods regtr,fpfh_ransac,icp,gicp,kiss_icp [regtr-eval options] --out DIR

INPUT is a bag (same mode / topic / ground-truth options as ``regtr-eval``) or a benchmark dataset
(``--dataset 3dmatch`` with ``--benchmark``, or ``--dataset modelnet`` with ``--partial``; ``auto``
recognises a bag folder/file, a 3DMatch root and a ModelNet .npz / .h5 folder). Writes one table
(``comparison.md`` / ``comparison.json``: success rate, RRE, RTE, median time per pair / frame, plus
ATE / drift in odometry mode), ``comparison_bars.png``, ``comparison_cdf.png`` (and
``comparison_trajectory.png`` in odometry mode), and each method's full results in ``DIR/<method>/``.
KISS-ICP is an odometry method (skipped in pair mode); pair methods run scan-to-scan in odometry mode.
Baseline parameters: docs/BASELINES.md.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from regtr_core.allocator import reuse_freed_memory
from regtr_core.evaluation.baselines import METHODS, ODOMETRY_METHODS, make_odometry_method, make_pair_method, method_list
from regtr_core.evaluation import protocols as benchmark
from regtr_ros.evaluation import options, plots, report
from regtr_ros.evaluation.run import BaselineRunner, RegtrRunner, run_pairs, run_scans
from regtr_ros.evaluation.scoring import recall_key, score_odometry, score_pairs

DATASETS = ("auto", "bag", "3dmatch", "modelnet")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="regtr-compare", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    options.add_input_arguments(parser)
    parser.add_argument("--methods", default="regtr,fpfh_ransac,icp,gicp,kiss_icp",
                        help=f"comma-separated, from {', '.join(METHODS)}")
    parser.add_argument("--dataset", choices=DATASETS, default="auto", help="what INPUT is")
    parser.add_argument("--benchmark", choices=benchmark.BENCHMARKS, default="3DMatch")
    parser.add_argument("--skip-missing", action="store_true", help="3dmatch: leave out pairs without fragments")
    parser.add_argument("--partial", type=float, choices=benchmark.MODELNET_PARTIALS, default=0.7)
    parser.add_argument("--categories", default="half2", help="modelnet categories (half2, half1, all, a,b)")
    return parser


def parse_methods(text: str) -> list[str]:
    """Validated, de-duplicated method names."""
    return list(dict.fromkeys(method_list(text, METHODS)))


def detect_dataset(path: Path) -> str:
    """'bag', '3dmatch' or 'modelnet' for ``--dataset auto``."""
    if path.is_file() and path.suffix == ".npz":
        return "modelnet"
    if path.is_dir() and any(path.glob("ply_data_*.h5")):
        return "modelnet"
    if (path.is_dir() and (path / "metadata.yaml").is_file()) or path.suffix in (".mcap", ".db3", ".bag"):
        return "bag"
    if path.is_dir() and any(path.glob("**/gt.log")):
        return "3dmatch"
    raise ValueError(f"cannot tell what {path} is (bag, 3DMatch root, ModelNet data); pass --dataset")


def make_runner(name: str, args: argparse.Namespace, registrar: Any) -> Any:
    """The runner of one method for bag inputs."""
    config = options.pipeline_config(args)
    if name == "regtr":
        return RegtrRunner(registrar, config)
    pair = None if name in ODOMETRY_METHODS else make_pair_method(name, voxel_size=options.baseline_voxel(args))
    odom = make_odometry_method(name, voxel_size=options.baseline_voxel(args)) if args.mode == "odometry" else None
    return BaselineRunner(name, config, pair=pair, odometry=odom)


def compare_bag(args: argparse.Namespace, methods: list[str]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run every method on the bag; returns (table rows, data for the plots)."""
    show = not args.no_progress
    registrar = options.load_registrar(args) if "regtr" in methods else None
    rows, cdf_a, cdf_b, trajectories, gt_traj = [], {}, {}, {}, None
    first_threshold = options.thresholds(args)[0]
    if args.mode == "pair":
        inputs = options.load_pairs(args)
    else:
        scans, total = options.scan_source(args)
    for name in methods:
        if args.mode == "pair" and name in ODOMETRY_METHODS:
            rows.append({"method": name, "note": "odometry-only method, skipped in pair mode"})
            continue
        runner = make_runner(name, args, registrar)
        out = args.out / name
        if args.mode == "pair":
            outcomes = run_pairs(runner, inputs.pairs, inputs.gt_poses, show)
            per_pair, summary = score_pairs(outcomes, inputs.gt_poses, options.thresholds(args), inputs.infos)
            summary.update({"bag": str(args.bag), "mode": "pair", "method": name})
            report.write_pair_results(out, name, per_pair, summary, outcomes, keypoints=name == "regtr")
            rows.append({"method": name, "success_rate": summary.get("recall", {}).get(recall_key(*first_threshold)),
                         "rre_deg_median": summary.get("rre_deg_median"), "rte_m_median": summary.get("rte_m_median"),
                         "time_ms_median": summary["time_ms_median"], "accepted": summary["accepted"],
                         "pairs": summary["pairs"]})
            cdf_a[name], cdf_b[name] = [r["rre_deg"] for r in per_pair], [r["rte_m"] for r in per_pair]
        else:
            outcomes = run_scans(runner, scans(), total, show)
            valid = np.array([o.pose is not None for o in outcomes], dtype=bool)
            gt = options.odometry_ground_truth(args, outcomes[0].frame_id if outcomes else "",
                                               np.array([o.stamp_ns for o in outcomes]), valid)
            per_frame, summary, est = score_odometry(outcomes, gt)
            summary.update({"bag": str(args.bag), "mode": "odometry", "method": name})
            report.write_odometry_results(out, name, per_frame, summary, outcomes, est, gt)
            rpe_r = np.array([r["rpe_rot_deg"] for r in per_frame[1:]], dtype=np.float64)
            rpe_t = np.array([r["rpe_trans_m"] for r in per_frame[1:]], dtype=np.float64)
            ok = (np.nan_to_num(rpe_r, nan=np.inf) < first_threshold[0]) & (np.nan_to_num(rpe_t, nan=np.inf)
                                                                            < first_threshold[1])
            drift = summary.get("drift", {})
            rows.append({"method": name, "success_rate": float(ok.mean()) if gt is not None and ok.size else None,
                         "rre_deg_median": summary.get("rpe_rot_deg_median"),
                         "rte_m_median": summary.get("rpe_trans_m_median"), "ate_m": summary.get("ate_rmse_m"),
                         "drift_percent": drift.get("translational_percent"),
                         "drift_deg_per_100m": drift.get("rotational_deg_per_100m"),
                         "time_ms_median": summary["time_ms_median"], "scans": summary["scans"]})
            cdf_a[name], cdf_b[name] = rpe_r, rpe_t
            trajectories[name] = (summary["alignment"] @ est) if "alignment" in summary else est
            gt_traj = gt if gt is not None else gt_traj
    labels = (("RRE [deg]", "RTE [m]") if args.mode == "pair"
              else ("RPE rotation [deg/frame]", "RPE translation [m/frame]"))
    return rows, {"cdf": [(labels[0], cdf_a), (labels[1], cdf_b)], "trajectories": trajectories, "gt": gt_traj}


def _read_pairs_csv(path: Path, key: str) -> list[float]:
    with open(path, newline="") as f:
        return [float(r[key]) for r in csv.DictReader(f)]


def compare_benchmark(args: argparse.Namespace, methods: list[str], dataset: str
                      ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run every pair method through the benchmark protocol; returns (table rows, plot data)."""
    rows, cdf_r, cdf_t = [], {}, {}
    for name in methods:
        if name in ODOMETRY_METHODS:
            rows.append({"method": name, "note": "odometry-only method, skipped on pair benchmarks"})
            continue
        method = benchmark.build_method(name, args.checkpoint, args.config, args.device or "cpu",
                                         options.baseline_voxel(args), options.node_values(args)["profile"],
                                         sensor_frames=benchmark.in_sensor_frames(dataset))
        out = args.out / name
        out.mkdir(parents=True, exist_ok=True)
        if dataset == "3dmatch":
            layout = benchmark.locate_3dmatch(args.bag, args.benchmark)
            s = benchmark.run_3dmatch(method, layout, out, args.benchmark, args.skip_missing, args.limit,
                                      show_progress=not args.no_progress)
            benchmark.write_reports(out, s, benchmark.format_3dmatch(s))
            rows.append({"method": name, "success_rate": s["registration_recall"], "rre_deg_median": s["rre_deg"],
                         "rte_m_median": s["rte_m"], "time_ms_median": s["time_ms_median"],
                         "pairs": s["pairs_evaluated"]})
            rte_key = "rte_m"
        else:
            s = benchmark.run_modelnet(method, args.bag, args.partial, out, args.categories, args.limit,
                                       not args.no_progress)
            benchmark.write_reports(out, s, benchmark.format_modelnet(s))
            rows.append({"method": name, "success_rate": s["recall"], "rre_deg_median": s["rre_deg_mean"],
                         "rte_m_median": s["rte_mean"], "chamfer": s["chamfer_mean"],
                         "time_ms_median": s["time_ms_median"], "pairs": s["pairs_evaluated"]})
            rte_key = "rte"
        cdf_r[name] = _read_pairs_csv(out / "pairs.csv", "rre_deg")
        cdf_t[name] = _read_pairs_csv(out / "pairs.csv", rte_key)
    return rows, {"cdf": [("RRE [deg]", cdf_r), ("RTE", cdf_t)], "trajectories": {}, "gt": None}


def comparison_markdown(rows: list[dict[str, Any]], title: str, notes: str) -> str:
    """The one comparison table (method rows) as Markdown."""
    columns = [("success_rate", "success %", 100.0), ("rre_deg_median", "RRE °", 1.0), ("rte_m_median", "RTE m", 1.0),
               ("ate_m", "ATE m", 1.0), ("drift_percent", "drift %", 1.0), ("chamfer", "CD", 1.0),
               ("time_ms_median", "median time ms", 1.0)]
    present = [c for c in columns if any(r.get(c[0]) is not None for r in rows if "note" not in r)]

    def value(row: dict, key: str, scale: float) -> Any:
        v = row.get(key)
        return float("nan") if v is None else scale * float(v)

    body = [[r["method"]] + [value(r, k, sc) for k, _, sc in present] for r in rows if "note" not in r]
    skipped = "".join(f"\n- {r['method']}: {r['note']}" for r in rows if "note" in r)
    return (f"# {title}\n\n{notes}\n\n" + benchmark.markdown_table(["method"] + [h for _, h, _ in present], body, ".3g")
            + (f"\nNot run:{skipped}\n" if skipped else ""))


def write_comparison(out: Path, rows: list[dict[str, Any]], plot_data: dict[str, Any], title: str, notes: str) -> str:
    """comparison.md / .json and the figures; returns the Markdown."""
    out.mkdir(parents=True, exist_ok=True)
    ran = [r for r in rows if "note" not in r]
    names = [r["method"] for r in ran]

    def col(key: str, scale: float = 1.0) -> list[float]:
        return [float("nan") if r.get(key) is None else scale * float(r[key]) for r in ran]

    plots.method_bars(out / "comparison_bars.png", names,
                      [("success rate [%]", col("success_rate", 100)), ("median RRE [deg]", col("rre_deg_median")),
                       ("median RTE [m]", col("rte_m_median")), ("median time [ms]", col("time_ms_median"))])
    plots.error_cdfs(out / "comparison_cdf.png", plot_data["cdf"])
    if plot_data["trajectories"]:
        plots.trajectory_top_view(out / "comparison_trajectory.png", plot_data["trajectories"], plot_data["gt"])
    text = comparison_markdown(rows, title, notes)
    (out / "comparison.md").write_text(text)
    (out / "comparison.json").write_text(json.dumps(benchmark.json_ready({"title": title, "notes": notes,
                                                                          "methods": rows}), indent=2) + "\n")
    return text


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point: 0 on success, 2 with a one-line error for bad input."""
    args = build_parser().parse_args(argv)
    reuse_freed_memory()
    try:
        methods = parse_methods(args.methods)
        dataset = detect_dataset(args.bag) if args.dataset == "auto" else args.dataset
        if dataset == "bag":
            rows, plot_data = compare_bag(args, methods)
            a, b = options.thresholds(args)[0]
            notes = (f"Bag `{args.bag}`, {args.mode} mode. Success = RRE < {a:g}° and RTE < {b:g} m "
                     + ("per pair." if args.mode == "pair" else "per frame-to-frame step (RPE); RRE/RTE = median RPE."))
            title = f"Comparison on {args.bag.name} ({args.mode})"
        else:
            rows, plot_data = compare_benchmark(args, methods, dataset)
            notes = (f"{args.benchmark} protocol: success = 3DMatch criterion; RRE/RTE = mean of per-scene medians."
                     if dataset == "3dmatch" else
                     f"ModelNet partial {args.partial}: success = RRE < 10° and RTE < 0.1; RRE/RTE = means.")
            title = f"Comparison on {dataset} ({args.bag.name})"
        text = write_comparison(args.out, rows, plot_data, title, notes)
    except (ValueError, FileNotFoundError) as exc:
        print(f"regtr-compare: error: {exc}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
