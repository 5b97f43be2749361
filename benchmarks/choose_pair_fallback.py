"""The classical fallback's settings on the validation scene: what it adds where the network's pose is refused.

    .venv/bin/python benchmarks/choose_pair_fallback.py [--method fpfh_sc2 fpfh_ransac] [--min-overlap 0.3 0.5]
                                                        [--rescale FACTOR] [--turn DEG] [--exhaustive N]
                                                        [--scenes S ...] [--lists 3DMatch 3DLoMatch]
                                                        [--limit N] [--out results.json]

For every 3DMatch and 3DLoMatch pair of the held-back train scene (``threedmatch_real.VAL_SCENES``: no bundled
model was trained on it; the test scenes are never read; ``--scenes`` names train scenes instead) the pair
registration runs as the node runs it (``PairRegistration`` with ``pair_fallback: none`` and no rescaled or turned
registration: network, rule, reverse confirmation); on the pairs it refuses, it runs again with the fallback, once per
``--method`` and ``--min-overlap`` value, with the network's registration at ``--rescale`` times its input voxel first
(``rescale_factor``; default 0: off) and the network's registrations with the source turned by +-``--turn`` and
+-2 ``--turn`` degrees after it (``turn_deg``; default 0: off) and FPFH + RANSAC with ``--exhaustive`` hypotheses last
(``exhaustive_iterations``; default 0: off) (same random subsample, so the same network pose).
Prints, per list, the correct network poses, the accepted ones and, per variant, how many replacement poses the rule
accepted, how many of those are wrong (3DMatch criterion), how many came from the rescaled and the turned
registrations and from the exhaustive step, the median time of the fallback where it ran and the median time of the
exhaustive step where it ran. docs/ACCEPTANCE.md, "When the rule refuses", holds the tables.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from regtr_core import Registrar  # noqa: E402
from regtr_core.evaluation import metrics  # noqa: E402
from regtr_core.evaluation.protocols import RealLayout, markdown_table  # noqa: E402
from regtr_core.inference.pair_registration import (EXHAUSTIVE_SOURCE, RESCALE_SOURCE, TURN_SOURCE,  # noqa: E402
                                                    PairRegistration)
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402
from regtr_core.inference.classical_fallback import CLASSICAL_FALLBACKS, FPFH_SC2  # noqa: E402
from regtr_core.inference.records import ACCEPTED, REJECTED, Cloud  # noqa: E402
from regtr_core.training.datasets.threedmatch_real import TRAIN_SCENES, VAL_SCENES  # noqa: E402
from regtr_ros.shared_data import SHARED  # noqa: E402


#: the counts' names of the retries of refused pairs after the first fallback, by pose_source
RETRIED = {RESCALE_SOURCE: "rescaled", TURN_SOURCE: "turned", EXHAUSTIVE_SOURCE: "exhaustive"}
#: the pair lists of the 3DMatch protocols
BENCHMARK_LISTS = ("3DMatch", "3DLoMatch")
#: the timed stages whose median the counts report
TIMED = {"fallback": "median_ms", "exhaustive": "exhaustive_median_ms"}


def correct(gt: metrics.LogFile, info: metrics.LogFile, pair, pose: np.ndarray) -> bool:
    """The 3DMatch criterion for ``pose`` (4, 4) source -> target of a ``FragmentPair``."""
    k = next(i for i, (a, b) in enumerate(gt.pairs) if (a, b) == (pair.tgt_index, pair.src_index))
    error = metrics.transformation_error_3dmatch(np.linalg.inv(gt.matrices[k]) @ pose, info.matrices[k])
    return bool(error <= metrics.THREEDMATCH_RMSE_THRESHOLD_M ** 2)


def evaluate(bench: str, scenes: list[str], variants_of: list[tuple[str, float]], rescale: float, turn: float,
             exhaustive: int, limit: int | None, registrar) -> dict:
    """Counts for one benchmark list of the validation scene (module docstring)."""
    root = SHARED / "data" / "3dmatch_real"
    layout = RealLayout(root, root / "benchmarks" / bench)
    pairs = layout.pairs(scenes)[:limit]
    network = PairRegistration(registrar, PipelineConfig(pair_fallback="none", rescale_factor=0.0, turn_deg=0.0))
    variants = {variant_name(m, t): PairRegistration(registrar, PipelineConfig(
        pair_fallback=m, fallback_min_overlap=t, rescale_factor=rescale, turn_deg=turn,
        exhaustive_iterations=exhaustive))
        for m, t in variants_of}
    counts = {"pairs": len(pairs), "network_correct": 0, "network_accepted": 0, "network_accepted_wrong": 0,
              "fallback_ran": 0, **{v: {"accepted": 0, "wrong": 0, "confirmed": 0, **{f"times/{k}": [] for k in TIMED},
                                        **{key: 0 for name in RETRIED.values() for key in (name, f"{name}_wrong")}}
                                    for v in variants}}
    for pair in tqdm(pairs, desc=f"{bench} {', '.join(scenes)}"):
        gt, info = (metrics.read_gt_log(layout.gt_dir / pair.scene / "gt.log"),
                    metrics.read_gt_info(layout.gt_dir / pair.scene / "gt.info"))
        source, target = (Cloud(xyz, 0, name) for xyz, name in zip(layout.clouds(pair), ("source", "target")))
        network.reset()
        record = network.register_pair(source, target)
        if record.pose is None:
            continue
        ok = correct(gt, info, pair, record.pose)
        counts["network_correct"] += ok
        counts["network_accepted"] += record.status == ACCEPTED
        counts["network_accepted_wrong"] += record.status == ACCEPTED and not ok
        if record.status != REJECTED:
            continue
        counts["fallback_ran"] += 1
        for name, variant in variants.items():
            variant.reset()  # the same subsample as the network-only run, so the same refused network pose
            trial = variant.register_pair(source, target)
            entry = counts[name]
            for stage in TIMED:  # where the stage ran (not when an earlier step was accepted first)
                if stage in trial.timings_ms:
                    entry[f"times/{stage}"].append(trial.timings_ms[stage])
            if trial.status == ACCEPTED:
                entry["accepted"] += 1
                wrong = not correct(gt, info, pair, trial.pose)
                entry["wrong"] += wrong
                entry["confirmed"] += trial.reverse_confirmed
                if trial.pose_source in RETRIED:
                    entry[RETRIED[trial.pose_source]] += 1
                    entry[f"{RETRIED[trial.pose_source]}_wrong"] += wrong
    for name in variants:
        for stage, key in TIMED.items():
            times = counts[name].pop(f"times/{stage}")
            counts[name][key] = float(np.median(times)) if times else 0.0
    return counts


def variant_name(method: str, min_overlap: float) -> str:
    return f"{method}, overlap >= {min_overlap:g}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--method", nargs="+", default=[FPFH_SC2], choices=CLASSICAL_FALLBACKS)
    parser.add_argument("--min-overlap", type=float, nargs="+", default=[0.3, 0.5])
    parser.add_argument("--rescale", type=float, default=0.0, metavar="FACTOR",
                        help="rescale_factor of every variant (0 = off)")
    parser.add_argument("--turn", type=float, default=0.0, metavar="DEG", help="turn_deg of every variant (0 = off)")
    parser.add_argument("--exhaustive", type=int, default=0, metavar="N",
                        help="exhaustive_iterations of every variant (0 = off)")
    parser.add_argument("--scenes", nargs="+", default=list(VAL_SCENES), choices=TRAIN_SCENES,
                        help="train scenes to run on (default: the validation scene)")
    parser.add_argument("--lists", nargs="+", default=list(BENCHMARK_LISTS), choices=BENCHMARK_LISTS,
                        help="the pair lists to run (default: both)")
    parser.add_argument("--limit", type=int, help="first N pairs of each list only")
    parser.add_argument("--out", type=Path, help="also write the counts as JSON")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(2)
    registrar = Registrar.default()
    variants = [(m, t) for m in args.method for t in args.min_overlap]
    names = [variant_name(m, t) for m, t in variants]
    results = {bench: evaluate(bench, args.scenes, variants, args.rescale, args.turn, args.exhaustive, args.limit,
                               registrar)
               for bench in args.lists}
    rows = [(bench, c["pairs"], c["network_correct"], f"{c['network_accepted']} ({c['network_accepted_wrong']} wrong)",
             c["fallback_ran"], *(f"{c[v]['accepted']} ({c[v]['wrong']} wrong, {c[v]['confirmed']} confirmed, "
                                  f"{c[v]['rescaled']} rescaled ({c[v]['rescaled_wrong']} wrong), "
                                  f"{c[v]['turned']} turned ({c[v]['turned_wrong']} wrong), "
                                  f"{c[v]['exhaustive']} exhaustive ({c[v]['exhaustive_wrong']} wrong); "
                                  f"{c[v]['median_ms']:.0f} ms, exhaustive {c[v]['exhaustive_median_ms']:.0f} ms)"
                                  for v in names))
            for bench, c in results.items()]
    print(markdown_table(["list", "pairs", "correct network poses", "network accepted", "fallback ran",
                          *(f"replaced: {v} (median fallback time)" for v in names)], rows))
    if args.out:
        args.out.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
