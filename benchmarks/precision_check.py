#!/usr/bin/env python3
"""Float32 accuracy of the KPConv backbone's inference path on pairs and weights the conformance
vectors do not cover.

For each ``make_weights.py`` seed (official 3DMatch layout) and shared 3DMatch fragment pair, the
backbone output ``feats_enc`` of ``RegTR.encode`` is computed three ways on the same pyramid:
float32 inference (folded instance norm, buffers), float32 autograd path (the training code), and a
float64 copy of the model.  Prints the max abs differences (conformance README §5 tolerance for
``feats_enc``: 5e-3; float32-vs-float64 noise floor on the conformance pairs: 4e-4).

    .venv/bin/python benchmarks/precision_check.py [--seeds 7 99]
"""
from __future__ import annotations

import argparse
import copy
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch

from regtr_core.pointcloud_io import load_points
from regtr_core.preprocess import build_pyramid
from regtr_core.registrar import Registrar

SHARED = Path(os.environ.get("REGTR_SHARED", Path(__file__).resolve().parents[1] / ".." / "shared")).resolve()
FRAGMENTS = SHARED / "conformance" / "data" / "indoor" / "test"
PAIRS = [("hotel3 8->15", "sun3d-hotel_umd-maryland_hotel3", 8, 15),
         ("home_at 38->41", "sun3d-home_at-home_at_scan1_2013_jan_1", 38, 41)]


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
        weights = out_dir / f"3dmatch_{seed}.pth"
        subprocess.run([sys.executable, str(SHARED / "conformance" / "make_weights.py"),
                        str(SHARED / "spec" / "state_dict_3dmatch.tsv"), str(seed), str(weights)],
                       check=True, capture_output=True)
        reg = Registrar.from_checkpoint(weights, config="3dmatch")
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
