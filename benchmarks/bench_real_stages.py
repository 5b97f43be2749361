#!/usr/bin/env python3
"""Per-stage CPU timings of the bundled models on real 3DMatch fragment pairs of the validation scene.

Pairs: the scored ``gt.log`` pairs of one protocol (``--benchmark 3DMatch`` or ``3DLoMatch``) of the held-back
train scene of ``../shared/data/3dmatch_real`` (``--scenes val``; never the test scenes, so the timings can be
looked at while tuning), first ``--pairs`` of them. Each pair goes through ``Registrar.default()`` (profile
``auto``) as ``regtr-benchmark 3dmatch`` calls it; the table gives the median per stage of
``RegistrationResult.timings_ms`` and of the whole call (profile choice included).

    .venv/bin/python benchmarks/bench_real_stages.py [--benchmark 3DLoMatch] [--pairs 40] [--threads 2]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch
from tqdm import tqdm

from regtr_core.allocator import reuse_freed_memory
from regtr_core.evaluation.protocols import BENCHMARKS, BenchmarkDataError, locate_3dmatch
from regtr_core.inference.registrar import Registrar

REPO = Path(__file__).resolve().parents[1]
STAGES = ("preprocess", "backbone", "transformer", "decode", "pose", "refine", "total")


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=REPO.parent / "shared")
    parser.add_argument("--benchmark", choices=BENCHMARKS, default="3DLoMatch")
    parser.add_argument("--scenes", nargs="*", default=["val"], help="3dmatch_real scenes (default: val)")
    parser.add_argument("--pairs", type=int, default=40)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    if args.pairs < 1:
        parser.error(f"--pairs must be at least 1, got {args.pairs}")
    torch.set_num_threads(args.threads)
    reuse_freed_memory()
    try:
        layout = locate_3dmatch(args.shared / "data" / "3dmatch_real", args.benchmark)
        pairs = layout.pairs(layout.scene_names(args.scenes))[:args.pairs]
    except BenchmarkDataError as exc:
        parser.exit(2, f"bench_real_stages: {exc}\n")
    registrar = Registrar.default()
    rows: list[dict[str, float]] = []
    for pair in tqdm(pairs, desc="bench_real_stages", dynamic_ncols=True):
        src, tgt = layout.clouds(pair)
        start = time.perf_counter()
        result = registrar.register(src, tgt)
        rows.append({**result.timings_ms, "call": (time.perf_counter() - start) * 1e3})
    columns = [*STAGES, "call"]
    print(f"{args.benchmark}, scenes {' '.join(args.scenes)}, {len(rows)} pairs, {args.threads} threads "
          "(median ms per stage)\n")
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    print("| " + " | ".join(f"{np.median([r.get(c, 0.0) for r in rows]):.1f}" for c in columns) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
