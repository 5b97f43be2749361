"""Command-line options shared by ``regtr-eval`` and ``regtr-compare`` and the objects they build:
input topics, ground truth, the node's parameters (``-p NAME=VALUE`` as in ``regtr-replay``), REGTR model."""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np

from regtr_core.evaluation import metrics
from regtr_core.inference.profiles import add_profile_argument
from regtr_ros.evaluation.inputs import (EvaluationInputError, GroundTruth, GroundTruthSpec, count_messages,
                                         iter_jobs)
from regtr_ros.evaluation.scoring import DEFAULT_THRESHOLDS, parse_thresholds
from regtr_ros import parameters
from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import Cloud

MODES = ("pair", "odometry")


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """BAG, --mode, topics, ground truth, pipeline and model options, --out."""
    parser.add_argument("bag", type=Path, help="rosbag2 folder / file (or a bag recorded from a live node)")
    parser.add_argument("--mode", choices=MODES, default="pair")
    parser.add_argument("--source-topic", default="/source/points", help="pair mode: source clouds")
    parser.add_argument("--target-topic", default="/target/points", help="pair mode: target clouds")
    parser.add_argument("--points-topic", "--topic", dest="topic", default="/points",
                        help="odometry mode: scans (--topic is an alias)")
    gt = parser.add_mutually_exclusive_group()
    gt.add_argument("--gt-tf", action="store_true", help="ground truth from the bag's /tf and /tf_static")
    gt.add_argument("--gt-topic", help="ground truth from a pose topic (pair: target <- source at the source stamp)")
    gt.add_argument("--gt-file", type=Path, help="ground-truth sensor trajectory (TUM, or KITTI in scan order)")
    parser.add_argument("--fixed-frame", help="--gt-tf: world frame (default: root of the tf tree)")
    parser.add_argument("--gt-tolerance", type=float, default=0.0,
                        help="seconds a stamp may lie outside the GT samples (clamped)")
    parser.add_argument("--gt-info", type=Path,
                        help="pair mode: 3DMatch gt.info-format file, one 6x6 block per pair in bag order")
    parser.add_argument("--recall-thresholds", default=",".join(f"{a:g}:{b:g}" for a, b in DEFAULT_THRESHOLDS),
                        help="registration recall thresholds RRE_DEG:RTE_M,...")
    parser.add_argument("--limit", type=int, help="use only the first N pairs / scans")
    parser.add_argument("--scan-stride", type=int, default=1, metavar="K",
                        help="odometry mode: keep every K-th scan (K x the motion per step)")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME=VALUE",
                        help="any node parameter (docs/NODE.md), repeatable: input.max_points, input.voxel_size, "
                             "acceptance.min_confidence, odometry.keyframe_min_translation, ... (input.voxel_size also "
                             "goes to the baselines; the previous release's flat names still work, deprecated)")
    parser.add_argument("--checkpoint", help="REGTR checkpoint (default: the bundled weights)")
    parser.add_argument("--config", help="preset name / yaml for official-layout checkpoints")
    add_profile_argument(parser)
    parser.add_argument("--device", help="torch device (default: the node's 'auto')")
    parser.add_argument("--out", required=True, type=Path, help="output folder (created)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def node_values(args: argparse.Namespace) -> dict[str, Any]:
    """The node's full parameter mapping for this run: defaults, --mode / --checkpoint / --config /
    --profile / --device, then every ``-p`` (validated like the node does)."""
    from regtr_ros.parameters import parse_param

    values = dict(parameters.DEFAULTS, mode=args.mode)
    for key in ("checkpoint", "config", "profile", "device"):
        if getattr(args, key):
            values[key] = getattr(args, key)
    values.update(parse_param(t) for t in args.param)
    return values


def pipeline_config(args: argparse.Namespace) -> PipelineConfig:
    """PipelineConfig of the node parameters (ValueError for bad values)."""
    return parameters.pipeline_config(node_values(args))


def baseline_voxel(args: argparse.Namespace) -> Optional[float]:
    """The ``voxel_size`` parameter for the baselines (None = their automatic choice)."""
    voxel = float(node_values(args)["input.voxel_size"])
    return voxel if voxel > 0 else None


def load_registrar(args: argparse.Namespace) -> Any:
    """The REGTR registrar of the node parameters (bundled weights when no checkpoint)."""
    try:
        return parameters.load_registrar(node_values(args))[0]
    except FileNotFoundError as exc:
        raise EvaluationInputError(f"{exc}; pass --checkpoint") from exc


def ground_truth_spec(args: argparse.Namespace) -> GroundTruthSpec:
    """The ground-truth choice of the options (source None = no ground truth)."""
    source = "tf" if args.gt_tf else "topic" if args.gt_topic else "file" if args.gt_file else None
    return GroundTruthSpec(source, args.gt_topic or "", args.gt_file, args.fixed_frame,
                           int(round(args.gt_tolerance * 1e9)))


@dataclass
class PairInputs:
    """Pair-mode inputs: clouds, GT poses (P, 4, 4) source -> target or None, gt.info (P, 6, 6) or None."""
    pairs: list[tuple[Cloud, Cloud]]
    gt_poses: Optional[np.ndarray]
    infos: Optional[np.ndarray]


def load_pairs(args: argparse.Namespace) -> PairInputs:
    """Read and pair the clouds of the bag, look up their ground truth (EvaluationInputError if missing)."""
    values = node_values(args)
    pairs = list(iter_jobs(args.bag, [args.source_topic, args.target_topic], values))
    if args.limit:
        pairs = pairs[:args.limit]
    if not pairs:
        raise EvaluationInputError(f"{args.bag}: no source/target pair within input.sync_slop {values['input.sync_slop']} s on "
                                   f"{args.source_topic} / {args.target_topic}")
    spec = ground_truth_spec(args)
    gt = GroundTruth(args.bag, spec).pair_poses(pairs) if spec.source else None
    infos = None
    if args.gt_info:
        info = metrics.read_gt_info(args.gt_info)
        if len(info.matrices) != len(pairs):
            raise EvaluationInputError(f"{args.gt_info}: {len(info.matrices)} information matrices for "
                                       f"{len(pairs)} pairs (one per pair, in bag order)")
        infos = info.matrices
    return PairInputs(pairs, gt, infos)


def scan_source(args: argparse.Namespace) -> tuple[Any, int]:
    """(factory of a fresh scan iterator, number of scans) for odometry mode: every ``--scan-stride``-th
    scan, at most ``--limit`` of them."""
    stride = int(getattr(args, "scan_stride", 1))
    if stride < 1:
        raise EvaluationInputError(f"--scan-stride must be >= 1, got {stride}")
    kept = -(-count_messages(args.bag, args.topic) // stride)
    limit = min(kept, args.limit) if args.limit else kept
    values = node_values(args)

    def scans() -> Any:
        for k, (cloud, _) in enumerate(iter_jobs(args.bag, [args.topic], values)):
            if k // stride >= limit:
                return
            if k % stride == 0:
                yield cloud

    return scans, limit


def odometry_ground_truth(args: argparse.Namespace, frame: str, stamps_ns: np.ndarray,
                          valid: np.ndarray) -> Optional[np.ndarray]:
    """GT at the scans with a pose (``valid`` (K,) bool over all K scans, whose stamps are
    ``stamps_ns``), relative to the first of them; None without a GT option."""
    spec = ground_truth_spec(args)
    if spec.source is None or not np.any(valid):
        return None
    traj = GroundTruth(args.bag, spec).trajectory(frame, stamps_ns)[np.asarray(valid, dtype=bool)]
    return metrics.invert_poses(traj[0]) @ traj


def thresholds(args: argparse.Namespace) -> list[tuple[float, float]]:
    """Parsed --recall-thresholds."""
    return parse_thresholds(args.recall_thresholds)
