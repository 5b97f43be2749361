#!/usr/bin/env python3
"""Float32 accuracy of the inference path, and why lower-precision GEMMs are not used.

Table 1: for each ``make_weights.py`` seed (official 3DMatch layout) and shared 3DMatch fragment pair,
the backbone output ``feats_enc`` of ``RegTR.encode`` is computed three ways on the same pyramid:
float32 inference (folded instance norm, buffers), float32 autograd path (the training code), and a
float64 copy of the model.  Prints the max abs differences (conformance README §5 tolerance for
``feats_enc``: 5e-3; float32-vs-float64 noise floor on the conformance pairs: 4e-4).

Table 2: one transformer-sized GEMM (1200 x 256 @ 256 x 1024, ModelNet keypoints x FFN width) in
float32, with oneDNN's bf16 inputs and float32 output (``torch.set_float32_matmul_precision("medium")``)
and as an error-compensated bf16 split (hi.hi + hi.lo + lo.hi, one GEMM of 3x the depth): best time of
20 and max error relative to the float64 product.

    .venv/bin/python benchmarks/precision_check.py [--seeds 7 99]
"""
from __future__ import annotations

import argparse
import copy
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np
import torch
from bench_inference import DATA, make_weights  # same folder: the conformance-weights helper

from regtr_core.pointcloud_io import load_points
from regtr_core.inference.preprocess import build_pyramid
from regtr_core.inference.registrar import Registrar

FRAGMENTS = DATA / "indoor" / "test"
PAIRS = [("hotel3 8->15", "sun3d-hotel_umd-maryland_hotel3", 8, 15),
         ("home_at 38->41", "sun3d-home_at-home_at_scan1_2013_jan_1", 38, 41)]


def best_ms(fn: Callable[[], torch.Tensor], runs: int = 20) -> float:
    fn()
    best = float("inf")
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def gemm_precision_table() -> None:
    """Table 2 (module docstring)."""
    gen = torch.Generator().manual_seed(0)
    a, b = torch.randn(1200, 256, generator=gen), torch.randn(256, 1024, generator=gen)
    exact = a.double() @ b.double()

    def split(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        hi = x.bfloat16().float()
        return hi, (x - hi).bfloat16().float()

    (a_hi, a_lo), (b_hi, b_lo) = split(a), split(b)
    b3 = torch.cat([b_hi, b_hi, b_lo])
    modes = [("float32", "highest", lambda: a @ b), ("bf16 inputs, float32 output", "medium", lambda: a @ b),
             ("bf16 split, 3 products", "medium", lambda: torch.cat([a_hi, a_lo, a_hi], 1) @ b3)]
    print("\n| GEMM 1200x256 @ 256x1024 | best ms | max error relative to the largest product entry |")
    print("|---|---|---|")
    for label, precision, fn in modes:
        torch.set_float32_matmul_precision(precision)
        try:
            ms = best_ms(fn)
            err = float((fn().double() - exact).abs().max() / exact.abs().max())
        finally:
            torch.set_float32_matmul_precision("highest")
        print(f"| {label} | {ms:.2f} | {err:.1e} |")


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[7, 99])
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    out_dir = Path(tempfile.mkdtemp(prefix="regtr_precision_"))
    print("| seed | pair | max abs feats_enc | inference vs float64 | autograd path vs float64 |")
    print("|---|---|---|---|---|")
    for seed in args.seeds:
        reg = Registrar.from_checkpoint(make_weights("3dmatch", out_dir, seed), config="3dmatch")
        model64 = copy.deepcopy(reg.model).double()
        for label, scene, i, j in PAIRS:
            src, tgt = (load_points(FRAGMENTS / scene / f"cloud_bin_{k}.pth") for k in (i, j))
            pyramid = build_pyramid(torch.from_numpy(np.concatenate([src, tgt])), [len(src), len(tgt)],
                                    **reg.config.pyramid_kwargs())
            with torch.no_grad():
                fast = reg.model.encode(pyramid).double()
                pyramid64 = copy.copy(pyramid)
                pyramid64.points = [p.double() for p in pyramid.points]
                ref = model64.encode(pyramid64)
            with torch.enable_grad():  # parameters require grad: the training code path
                slow = reg.model.encode(pyramid).detach().double()
            print(f"| {seed} | {label} | {ref.abs().max():.1f} | {(fast - ref).abs().max():.1e} | "
                  f"{(slow - ref).abs().max():.1e} |")
    gemm_precision_table()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
