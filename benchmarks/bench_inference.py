#!/usr/bin/env python3
"""Per-stage CPU inference timings of ``Registrar.register`` on the shared demo pairs.

Pairs (conformance README §7): 3DMatch redkitchen 0->5, hotel3 8->15, home_at 38->41 (preset
``3dmatch``) and ModelNet 2_0->2_1, 630_0->630_1 (preset ``modelnet``), with the synthetic
conformance weights (seed 1234; timing does not depend on the values).  Protocol: ``--warmup``
runs, then the median (``--stat min``: the minimum) of ``--runs`` runs per stage (wall clock) and
of the process CPU time of the whole call (all threads; independent of other jobs' load); the
whole measurement is repeated
``--repeat`` times (the machine is shared: compare the passes and the load average).  For the two
pairs with conformance vectors the final pose is checked against ``<case>_canonical.npz``.

A last table gives the arithmetic floor: the floating-point work of one ``register`` call
(``torch.utils.flop_counter``: every mm / bmm / addmm / attention product) divided by this
machine's best float32 GEMM rate at the same thread count (a large square matmul), i.e. the time
the call could not beat even if every product ran at peak and nothing else cost anything.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_inference.py [--threads 2] [--plot out.png]

On a machine shared with other jobs, libgomp's spin-waiting makes 2-thread runs collapse when
the second core is busy; ``OMP_WAIT_POLICY=PASSIVE`` (set before starting Python) avoids that.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from tqdm import tqdm

from regtr_core import Registrar
from regtr_core.pointcloud_io import load_points

SHARED = Path(os.environ.get("REGTR_SHARED", Path(__file__).resolve().parents[1] / ".." / "shared")).resolve()
DATA = SHARED / "conformance" / "data"
STAGES = ("preprocess", "backbone", "transformer", "decode", "pose", "total")
PAIRS = [
    ("3dmatch", "redkitchen 0->5", "indoor/test/7-scenes-redkitchen/cloud_bin_0.pth",
     "indoor/test/7-scenes-redkitchen/cloud_bin_5.pth", "3dmatch_pair0_seed1234"),
    ("3dmatch", "hotel3 8->15", "indoor/test/sun3d-hotel_umd-maryland_hotel3/cloud_bin_8.pth",
     "indoor/test/sun3d-hotel_umd-maryland_hotel3/cloud_bin_15.pth", None),
    ("3dmatch", "home_at 38->41", "indoor/test/sun3d-home_at-home_at_scan1_2013_jan_1/cloud_bin_38.pth",
     "indoor/test/sun3d-home_at-home_at_scan1_2013_jan_1/cloud_bin_41.pth", None),
    ("modelnet", "modelnet 2_0->2_1", "modelnet_demo_data/modelnet_test_2_0.ply",
     "modelnet_demo_data/modelnet_test_2_1.ply", "modelnet_pair0_seed1234"),
    ("modelnet", "modelnet 630_0->630_1", "modelnet_demo_data/modelnet_test_630_0.ply",
     "modelnet_demo_data/modelnet_test_630_1.ply", None),
]


def make_weights(config: str, out_dir: Path, seed: int = 1234) -> Path:
    """Conformance weights of ``seed`` via the shared generator, official layout."""
    out = out_dir / f"{config}_{seed}.pth"
    if not out.is_file():
        subprocess.run([sys.executable, str(SHARED / "conformance" / "make_weights.py"),
                        str(SHARED / "spec" / f"state_dict_{config}.tsv"), str(seed), str(out)],
                       check=True, capture_output=True)
    return out


def pose_error(pose: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(rotation difference in degrees, max translation difference in input units)."""
    frob = np.linalg.norm(pose[:3, :3] - ref[:3, :3].astype(np.float64))
    rot = float(np.degrees(2.0 * np.arcsin(min(1.0, frob / (2.0 * np.sqrt(2.0))))))
    return rot, float(np.abs(pose[:3, 3] - ref[:3, 3]).max())


def measure(registrars: dict[str, Registrar], pairs: list, clouds: list, runs: int, warmup: int,
            stat: str = "median") -> list[dict]:
    """One full pass over the pairs -> list of rows (per-stage ``stat`` in ms, pose check)."""
    reduce = np.median if stat == "median" else np.min
    rows = []
    for (config, label, _, _, case), (src, tgt) in tqdm(list(zip(pairs, clouds)), desc="pairs", leave=False):
        reg = registrars[config]
        for _ in range(warmup):
            reg.register(src, tgt)
        samples, cpu = [], []
        for _ in range(runs):
            t0 = time.process_time()
            samples.append(reg.register(src, tgt))
            cpu.append((time.process_time() - t0) * 1e3)
        row = {"config": config, "pair": label, "points": f"{len(src)} / {len(tgt)}",
               **{k: float(reduce([s.timings_ms[k] for s in samples])) for k in STAGES},
               "cpu": float(reduce(cpu))}
        if case is not None:
            ref = np.load(SHARED / "conformance" / "expected" / f"{case}_canonical.npz")["pose"]
            row["rot_err_deg"], row["trans_err"] = pose_error(samples[-1].pose, ref)
        rows.append(row)
    return rows


def peak_gemm_gflops(size: int = 2048, runs: int = 5) -> float:
    """Best float32 rate of a (size x size) @ (size x size) matmul at the current thread count."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    best = float("inf")
    for _ in range(runs):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2.0 * size ** 3 / best / 1e9


def arithmetic_floor(registrars: dict[str, Registrar], pairs: list, clouds: list, rows: list[dict]) -> None:
    """Print GFLOP per call, the peak GEMM rate and the resulting lower bound next to the timings."""
    from torch.utils.flop_counter import FlopCounterMode

    peak = peak_gemm_gflops()
    print(f"\narithmetic floor: float32 GEMM peak here {peak:.0f} GFLOP/s ({torch.get_num_threads()} threads, "
          "2048^3 matmul, best of 5)")
    print("| config | pair | GFLOP per call | floor at peak [ms] | measured total [ms] | achieved GFLOP/s |")
    print("|---|---|---|---|---|---|")
    for (config, label, *_), (src, tgt), row in zip(pairs, clouds, rows):
        counter = FlopCounterMode(display=False)
        with counter:
            registrars[config].register(src, tgt)
        gflop = counter.get_total_flops() / 1e9
        print(f"| {config} | {label} | {gflop:.1f} | {gflop / peak * 1e3:.0f} | {row['total']:.0f} | "
              f"{gflop / row['total'] * 1e3:.0f} |")


def print_table(rows: list[dict], title: str) -> None:
    print(f"\n{title}")
    head = "| config | pair | points src / tgt | " + " | ".join(f"{k} [ms]" for k in STAGES) + \
        " | process CPU [ms] | pose vs canonical (deg / m) |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for r in rows:
        check = f"{r['rot_err_deg']:.1e} / {r['trans_err']:.1e}" if "rot_err_deg" in r else "-"
        print(f"| {r['config']} | {r['pair']} | {r['points']} | " +
              " | ".join(f"{r[k]:.0f}" for k in STAGES) + f" | {r['cpu']:.0f} | {check} |")


def plot(passes: list[list[dict]], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 4))
    rows = passes[-1]
    bottom = np.zeros(len(rows))
    for stage in STAGES[:-1]:
        vals = np.array([r[stage] for r in rows])
        ax.bar([r["pair"] for r in rows], vals, bottom=bottom, label=stage)
        bottom += vals
    ax.set_ylabel("median time [ms]")
    ax.set_title(f"Registrar.register per stage, {torch.get_num_threads()} threads (last pass)")
    ax.legend()
    fig.autofmt_xdate()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"\nplot written to {path}")


def main(argv: Optional[list[str]] = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=2, help="independent measurement passes")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--weights-dir", type=Path, default=None, help="cache for the generated weights")
    ap.add_argument("--plot", type=Path, default=None, help="write a stacked-bar PNG here")
    ap.add_argument("--stat", choices=("median", "min"), default="median",
                    help="statistic over the runs (min is robust to a noisy host)")
    ap.add_argument("--configs", nargs="+", choices=("3dmatch", "modelnet"), default=["3dmatch", "modelnet"],
                    help="which presets' pairs to time")
    ap.add_argument("--no-flops", action="store_true", help="skip the FLOP count / arithmetic-floor table")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        sys.exit(f"shared data not found at {DATA} (set REGTR_SHARED)")
    torch.set_num_threads(args.threads)
    weights_dir = args.weights_dir or Path(tempfile.mkdtemp(prefix="regtr_bench_"))
    weights_dir.mkdir(parents=True, exist_ok=True)
    registrars = {c: Registrar.from_checkpoint(make_weights(c, weights_dir), config=c, device=args.device)
                  for c in args.configs}
    pairs = [p for p in PAIRS if p[0] in args.configs]
    clouds = [(load_points(DATA / s), load_points(DATA / t)) for _, _, s, t, _ in pairs]
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, device {args.device}, "
          f"cpus {os.cpu_count()}, OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', '(default)')}, "
          f"load average before: {os.getloadavg()[0]:.2f}")
    passes = []
    for i in range(args.repeat):
        rows = measure(registrars, pairs, clouds, args.runs, args.warmup, args.stat)
        passes.append(rows)
        print_table(rows, f"pass {i + 1}/{args.repeat}: {args.stat} of {args.runs} runs after {args.warmup} warm-up "
                          f"(load average now {os.getloadavg()[0]:.2f})")
    if args.plot is not None:
        plot(passes, args.plot)
    if not args.no_flops:
        arithmetic_floor(registrars, pairs, clouds, passes[-1])


if __name__ == "__main__":
    main()
