"""``regtr-benchmark``: the paper's evaluation protocols on the authors' data layouts (spec §12).

    regtr-benchmark 3dmatch --root DIR --benchmark 3DMatch|3DLoMatch [--scenes ...] [--method M[,M2...]] --out OUT
    regtr-benchmark modelnet --data PATH --partial 0.7|0.5 [--checkpoint CK | --profile P] --out OUT
    regtr-benchmark lidar --data PATH [--sequence NAME] [--min-distance 10] [--max-distance 30] [--random-yaw]
                          [--limit 200] [--seed 0] [--method regtr,fpfh_ransac] --out OUT

3DMatch / 3DLoMatch, two data layouts (``--layout auto`` tells them apart):

* ``predator`` (the authors'): fragments ``[indoor/]test/<scene>/cloud_bin_K.pth``, pair list
  ``test_<benchmark>_info.pkl`` (searched in ``3dmatch_info/``, the root, ``configs/indoor/``), ``gt.log`` /
  ``gt.info`` per scene (searched in ``3dmatch_benchmarks/<benchmark>/``, ``benchmarks/<benchmark>/``,
  ``configs/benchmarks/<benchmark>/``);
* ``3dmatch_real`` (``../shared/data/3dmatch_real``, :mod:`regtr_core.training.datasets.threedmatch_real`): one
  ``<scene>.npz`` of fragments per scene and ``benchmarks/<benchmark>/<scene>/gt.log, gt.info``; the pairs
  are the ``gt.log`` pairs the protocol scores (consecutive fragments and the first stored pair skipped).
  ``--scenes`` takes scene names or ``test`` (default: the two reporting scenes), ``val`` (the held-back
  train scene), ``train``, ``all``.

Writes ``est.log`` per scene and reports registration recall (registered: RMSE over ``gt.info`` below
0.2 m; mean over scenes, and over all pairs), RRE / RTE (mean over scenes of per-scene medians over
registered pairs; all pairs: medians) and the median latency, per scene and overall. With
``--skip-missing`` pairs whose fragments are absent, and with ``--limit`` / ``--pairs-per-scene`` the pairs
not run, are left out of numerator and denominator (labelled "partial").

ModelNet (``--data`` = modelnet40_ply_hdf5_2048 folder, modelnet40_normal_resampled folder or an
``.npz`` like ``shared/data/modelnet_airplane_2048.npz``): deterministic test pairs of the RPM-Net /
REGTR chain with crop ``--partial`` (0.7 ModelNet, 0.5 ModelLoNet), categories = the second half of
ModelNet40 by default; reports isotropic RRE / RTE (mean, RMSE), DCP-style errors and the modified
Chamfer distance.

LiDAR (``--data`` = a ``lidar_keyframes`` sequence ``.npz`` or ``kitti00_sample.npz``, or a folder of them with
``--sequence``; :mod:`regtr_core.evaluation.lidar_sequences`): the KITTI registration protocol on one sequence
with poses (:mod:`regtr_core.evaluation.lidar_pairs`): scan pairs whose sensor positions are ``--min-distance``
(10 m) to ``--max-distance`` (none) apart, the first ``--limit`` (200) of a ``--seed``-ed draw, each label
``inv(poses[tgt]) @ poses[src]`` checked by point-to-plane ICP from it (refused pairs are counted and listed
in ``OUT/labels.csv``; the verified label is the ICP pose), with ``--random-yaw`` the source under a uniform
random yaw; success RRE < 5° and RTE < 2 m, RRE / RTE of the successes, median latency
(:mod:`regtr_core.evaluation.lidar_protocol`). Default methods: ``regtr,fpfh_ransac``.

Outputs in ``--out``: ``pairs.csv``, ``summary.json``, ``summary.md`` (+ ``<scene>/est.log`` for 3DMatch,
``labels.csv`` for LiDAR). Any method of :mod:`regtr_core.evaluation.baselines` can be benchmarked with
``--method``. For 3DMatch and LiDAR several, comma-separated, run interleaved
(:func:`regtr_core.evaluation.protocols.register_interleaved`: every pair registered by each method in turn, so
that all are timed under the same machine conditions), each into ``OUT/<method>/``. ``regtr`` without
``--checkpoint`` is the bundled model of ``--profile`` (auto, lidar, rgbd; :mod:`regtr_core.inference.profiles`).
Torch runs on ``--threads`` (2) CPU threads.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

from regtr_core.allocator import reuse_freed_memory
from regtr_core.evaluation.baselines import PAIR_METHODS, method_list
from regtr_core.evaluation.lidar_pairs import DEFAULT_LIMIT, MIN_DISTANCE_M, build_pairs
from regtr_core.evaluation.lidar_protocol import format_lidar, run_lidar_interleaved, write_labels
from regtr_core.evaluation.lidar_sequences import load_lidar_sequence
from regtr_core.evaluation.protocols import (BENCHMARKS, LAYOUTS, MODELNET_PARTIALS, SCENE_SETS, build_method,
                                             format_3dmatch, format_modelnet, in_sensor_frames, locate_3dmatch,
                                             run_3dmatch_interleaved, run_modelnet, write_reports)
from regtr_core.inference.profiles import add_profile_argument


def add_method_arguments(parser: argparse.ArgumentParser) -> None:
    """--checkpoint / --config / --profile / --device / --voxel-size."""
    parser.add_argument("--checkpoint", help="REGTR checkpoint (default: the bundled weights)")
    parser.add_argument("--config", help="preset name or yaml for official-layout checkpoints (3dmatch, modelnet)")
    add_profile_argument(parser)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--voxel-size", type=float, default=None,
                        help="voxel size passed to the method (default: each method's automatic choice)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="regtr-benchmark", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="dataset", required=True)
    p3 = sub.add_parser("3dmatch", help="3DMatch / 3DLoMatch (Predator protocol)")
    p3.add_argument("--root", required=True, type=Path)
    p3.add_argument("--benchmark", choices=BENCHMARKS, default="3DMatch")
    p3.add_argument("--layout", choices=LAYOUTS, default="auto",
                    help="data layout (auto: 3dmatch_real when ROOT has <scene>.npz + benchmarks/, else predator)")
    p3.add_argument("--info", type=Path, help="explicit info pkl (predator layout)")
    p3.add_argument("--gt-dir", type=Path, help="explicit folder of <scene>/gt.log, gt.info")
    p3.add_argument("--scenes", nargs="*", help="evaluate only these scenes; 3dmatch_real layout: names or "
                    f"{', '.join(SCENE_SETS)} (default: test, the reporting scenes)")
    p3.add_argument("--pairs-per-scene", type=int, help="evaluate only the first N pairs of each scene (partial)")
    p3.add_argument("--skip-missing", action="store_true", help="leave out pairs whose fragments are absent")
    pm = sub.add_parser("modelnet", help="ModelNet40 / ModelLoNet partial-to-partial")
    pm.add_argument("--data", required=True, type=Path)
    pm.add_argument("--partial", type=float, choices=MODELNET_PARTIALS, default=0.7)
    pm.add_argument("--categories", default="half2", help="half2 (default, test categories), half1, all, or a,b,c")
    pl = sub.add_parser("lidar", help="KITTI registration protocol on a LiDAR sequence with poses")
    pl.add_argument("--data", required=True, type=Path,
                    help="a lidar_keyframes or kitti00_sample .npz, or a folder of them (with --sequence)")
    pl.add_argument("--sequence", help="sequence name (the npz's stem) in a --data folder")
    pl.add_argument("--min-distance", type=float, default=MIN_DISTANCE_M,
                    help=f"least distance of a pair's sensor positions, m (default {MIN_DISTANCE_M:g})")
    pl.add_argument("--max-distance", type=float, help="largest distance, m (default: none)")
    pl.add_argument("--random-yaw", action="store_true", help="rotate each source by a uniform random yaw")
    pl.add_argument("--seed", type=int, default=0, help="seed of the pair draw and the yaws (default 0)")
    for p in (p3, pm, pl):
        p.add_argument("--method", default="regtr",
                       help=f"one of {', '.join(sorted(PAIR_METHODS))}; 3dmatch, lidar: several, comma-separated "
                            "(e.g. regtr,fpfh_ransac), run interleaved pair by pair into OUT/<method>/")
        add_method_arguments(p)
        p.add_argument("--limit", type=int, help="evaluate only the first N pairs / shapes (lidar: the first N "
                                                 f"of the seeded draw, checked by ICP; default {DEFAULT_LIMIT})")
        p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
        p.add_argument("--out", required=True, type=Path)
        p.add_argument("--no-progress", action="store_true")
    pl.set_defaults(method="regtr,fpfh_ransac", limit=DEFAULT_LIMIT)
    return parser


def set_threads(n: int) -> None:
    """Use ``n`` torch CPU threads (no-op without torch)."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.set_num_threads(max(1, int(n)))


def method_names(value: str, several: bool) -> list[str]:
    """The ``--method`` value as a list of method names (comma-separated when ``several`` are allowed);
    ValueError for an unknown name, a repeated one, or a list where one method is expected."""
    names = method_list(value, sorted(PAIR_METHODS))
    if len(set(names)) != len(names):
        raise ValueError(f"--method names a method twice: {value}")
    if len(names) > 1 and not several:
        raise ValueError("--method takes one method for modelnet")
    return names


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns 0, or 2 with a one-line error for bad data / arguments."""
    args = build_parser().parse_args(argv)
    set_threads(args.threads)
    reuse_freed_memory()
    try:
        names = method_names(args.method, several=args.dataset != "modelnet")
        methods = [build_method(name, args.checkpoint, args.config, args.device, args.voxel_size, args.profile,
                                sensor_frames=in_sensor_frames(args.dataset)) for name in names]
        outs = [args.out] if len(methods) == 1 else [args.out / name for name in names]
        args.out.mkdir(parents=True, exist_ok=True)
        if args.dataset == "3dmatch":
            layout = locate_3dmatch(args.root, args.benchmark, args.info, args.gt_dir, args.layout)
            summaries = run_3dmatch_interleaved(methods, layout, outs, args.benchmark, args.skip_missing, args.limit,
                                                args.scenes, not args.no_progress, args.pairs_per_scene)
            texts = [format_3dmatch(summary) for summary in summaries]
        elif args.dataset == "lidar":
            sequence = load_lidar_sequence(args.data, args.sequence)
            pair_set = build_pairs(sequence, args.min_distance, args.max_distance, args.limit, args.random_yaw,
                                   args.seed, show_progress=not args.no_progress)
            write_labels(args.out, pair_set)
            summaries = run_lidar_interleaved(methods, sequence, pair_set, outs, not args.no_progress)
            texts = [format_lidar(summary) for summary in summaries]
        else:
            summaries = [run_modelnet(methods[0], args.data, args.partial, args.out, args.categories, args.limit,
                                      not args.no_progress)]
            texts = [format_modelnet(summaries[0])]
    except (ValueError, FileNotFoundError) as exc:
        print(f"regtr-benchmark: error: {exc}", file=sys.stderr)
        return 2
    for out, summary, text in zip(outs, summaries, texts):
        write_reports(out, summary, text)
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
