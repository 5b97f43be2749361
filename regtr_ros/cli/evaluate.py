"""``regtr-eval``: replay a bag through the registrar (the node's pipeline) and score it against ground truth.

    regtr-eval BAG [--mode pair|odometry] [topic options] [--gt-tf | --gt-topic T | --gt-file F]
               [--checkpoint CK | --profile auto|lidar|rgbd] --out DIR

Pair mode writes ``pairs.csv`` (stamps, RRE, RTE, correspondence RMSE inside the GT overlap,
confidence, accepted, latency), registration recall at ``--recall-thresholds`` and, with
``--gt-info``, the 3DMatch criterion. Odometry mode writes ``frames.csv``, ``estimate_tum.txt``,
``groundtruth_tum.txt``, ``estimate_kitti.txt``, ``groundtruth_kitti.txt``, ATE / RPE and KITTI drift.
Both write ``summary.json``, ``summary.md`` and PNG plots.

``--results OUTBAG`` scores what a node published instead of running the model: OUTBAG is a bag
recorded from a live node or written by ``regtr-replay`` (topic ``--result-topic``, default
``/registrar/transform`` in pair mode, ``/registrar/odometry`` in odometry mode); BAG still gives the
input clouds (pair stamps, sensor frame) and the ground truth. Latency is then OUTBAG record time -
header stamp (meaningful for live recordings only).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from regtr_core.allocator import reuse_freed_memory
from regtr_ros.evaluation import options, report
from regtr_ros.evaluation.inputs import read_results
from regtr_ros.evaluation.run import PairOutcome, RegtrRunner, ScanOutcome, run_pairs, run_scans
from regtr_core.inference.records import ACCEPTED
from regtr_ros.evaluation.scoring import score_odometry, score_pairs


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="regtr-eval", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    options.add_input_arguments(parser)
    parser.add_argument("--results", type=Path, help="bag of a node's outputs to score instead of running the model")
    parser.add_argument("--result-topic", help="output topic in --results (default /registrar/transform or "
                                               "/registrar/odometry)")
    parser.add_argument("--overlap-radius", type=float,
                        help="GT-overlap radius for the correspondence errors (default 1.5 x the model's voxel)")
    return parser


def result_topic(args: argparse.Namespace) -> str:
    """--result-topic or the node's default output topic of the mode."""
    return args.result_topic or ("/registrar/transform" if args.mode == "pair" else "/registrar/odometry")


def recorded_pairs(args: argparse.Namespace, pairs: list) -> list[PairOutcome]:
    """Outcomes of recorded results, matched to the bag's pairs by source stamp (latency = record time -
    header stamp); pairs without a published result count as not accepted."""
    by_stamp = {r.stamp_ns: r for r in read_results(args.results, result_topic(args))}
    out = []
    for src, tgt in pairs:
        r = by_stamp.get(src.stamp_ns)
        latency = (r.record_ns - r.stamp_ns) * 1e-6 if r else float("nan")
        out.append(PairOutcome(src.stamp_ns, tgt.stamp_ns, ACCEPTED if r else "missing", r.pose if r else None,
                               float("nan"), r is not None, latency, float("nan")))
    return out


def recorded_scans(args: argparse.Namespace) -> list[ScanOutcome]:
    """Odometry outcomes of a recorded ~/odometry topic (pose = T_odom_base)."""
    results = read_results(args.results, result_topic(args))
    return [ScanOutcome(r.stamp_ns, r.child_frame_id, ACCEPTED, r.pose, float("nan"), True,
                        (r.record_ns - r.stamp_ns) * 1e-6, float("nan")) for r in results]


def evaluate(args: argparse.Namespace) -> str:
    """Run / score and write the reports; returns the summary.md text."""
    config = options.pipeline_config(args)
    show = not args.no_progress
    name = "recorded" if args.results else "regtr"
    if args.mode == "pair":
        inputs = options.load_pairs(args)
        if args.results:
            outcomes = recorded_pairs(args, inputs.pairs)
        else:
            runner = RegtrRunner(options.load_registrar(args), config, args.overlap_radius)
            outcomes = run_pairs(runner, inputs.pairs, inputs.gt_poses, show)
        rows, summary = score_pairs(outcomes, inputs.gt_poses, options.thresholds(args), inputs.infos)
        summary.update({"bag": str(args.bag), "mode": "pair", "method": name})
        report.write_pair_results(args.out, name, rows, summary, outcomes)
        return report.pair_markdown(summary, f"{name} — pair evaluation")
    if args.results:
        outcomes = recorded_scans(args)
        scans = options.scan_source(args)[0]()
        first = next(scans, None)  # the input scans' sensor frame, for the ground-truth lookup
        scans.close()
        frame = first.frame_id if first is not None else (outcomes[0].frame_id if outcomes else "")
    else:
        scans, total = options.scan_source(args)
        runner = RegtrRunner(options.load_registrar(args), config, args.overlap_radius)
        outcomes = run_scans(runner, scans(), total, show)
        frame = outcomes[0].frame_id if outcomes else ""
    valid = np.array([o.pose is not None for o in outcomes], dtype=bool)
    gt = options.odometry_ground_truth(args, frame, np.array([o.stamp_ns for o in outcomes]), valid)
    rows, summary, estimate = score_odometry(outcomes, gt)
    summary.update({"bag": str(args.bag), "mode": "odometry", "method": name})
    report.write_odometry_results(args.out, name, rows, summary, outcomes, estimate, gt)
    return report.odometry_markdown(summary, f"{name} — odometry evaluation")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point: 0 on success, 2 with a one-line error for bad input (missing topics, GT, files)."""
    args = build_parser().parse_args(argv)
    reuse_freed_memory()
    try:
        text = evaluate(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"regtr-eval: error: {exc}", file=sys.stderr)
        return 2
    print(text)
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
