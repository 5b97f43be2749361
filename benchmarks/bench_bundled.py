#!/usr/bin/env python3
"""Per-stage CPU timings of the bundled "lidar"-profile model (``Registrar.default(profile="lidar")``, the
general model) on raw held-out synthetic clouds.

Pairs: ``synthetic_mix`` items with seeds from 2 000 000 (never used in training), alternately an
indoor depth fragment (~18k points) and an outdoor 360° LiDAR sweep (~120k points), in metres, fed
raw to ``register()`` (automatic scale search, input voxel grid, pyramid, network, Kabsch, ICP polish).
Protocol: one warm-up call per pair, then the median of ``--runs`` calls per stage and kind.

    .venv/bin/python benchmarks/bench_bundled.py [--pairs 8] [--runs 3] [--threads 2]
"""
from __future__ import annotations

import argparse
import os
from typing import Optional, Sequence

import numpy as np
import torch
from tqdm import tqdm

from regtr_core.inference.registrar import Registrar
from regtr_core.training.synthetic_mix import SyntheticMix

TEST_SEED_OFFSET = 2_000_000
STAGES = ("preprocess", "backbone", "transformer", "decode", "pose", "refine", "total")


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=8, help="held-out pairs (half indoor, half outdoor)")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    reg = Registrar.default(profile="lidar")
    pairs = SyntheticMix(args.pairs, seed_offset=TEST_SEED_OFFSET)
    samples: dict[str, list[dict[str, float]]] = {}
    points: dict[str, list[int]] = {}
    for i in tqdm(range(args.pairs), desc="bench_bundled", dynamic_ncols=True):
        pair = pairs[i]
        reg.register(pair["src_xyz"], pair["tgt_xyz"])
        runs = [reg.register(pair["src_xyz"], pair["tgt_xyz"]).timings_ms for _ in range(args.runs)]
        samples.setdefault(pair["kind"], []).append({k: float(np.median([r.get(k, 0.0) for r in runs]))
                                                    for k in STAGES})
        points.setdefault(pair["kind"], []).append(len(pair["src_xyz"]))
    print(f"torch {torch.__version__}, threads {args.threads}, cpus {os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.2f}")
    print("| kind | pairs | points per cloud | " + " | ".join(f"{k} [ms]" for k in STAGES) + " |")
    print("|" + "---|" * (len(STAGES) + 3))
    for kind, rows in samples.items():
        print(f"| {kind} | {len(rows)} | {int(np.median(points[kind]))} | " +
              " | ".join(f"{np.median([r[k] for r in rows]):.0f}" for k in STAGES) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
