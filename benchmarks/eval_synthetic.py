"""Quick check of a REGTR checkpoint (default: the bundled model) on held-out procedural pairs
against Open3D FPFH + RANSAC.

Pairs: ``synthetic_mix`` items with seeds from 2 000 000 (training uses 0.., validation 1 000 000..),
half indoor depth fragments, half outdoor LiDAR sweeps, regimes consecutive / low overlap (10-40 %)
/ general (30-100 %), in metres.

REGTR input: the raw clouds into ``Registrar.register``, which applies the checkpoint's automatic input
scale and training input voxel (``metadata["input_scaling"]``). Latency = register, CPU, 2 threads.
Rows: ``regtr`` = ``register()`` as shipped (Kabsch pose + the checkpoint's ICP refinement),
``regtr_coarse`` = the network's Kabsch pose alone (``refine=False``; same call, so its latency is the
register time without the refine stage).
FPFH + RANSAC: the fast variant ``regtr_core.evaluation.baselines.fpfh_ransac.fast_fpfh_ransac`` (voxel =
auto_voxel_size, normals 2v, FPFH 5v, mutual filter, inlier 1.5v, 100k iterations, confidence 0.999, no ICP:
the settings of the tables in docs/TRAINING.md; ``fpfh_ransac`` itself adds its own ICP); ``fpfh_ransac_fast+icp``
adds the point-to-plane ICP baseline (``regtr_core.evaluation.baselines.icp.PointToPlaneIcp`` defaults) from its pose,
so both pipelines get a local refinement.

Success (registration recall): indoor RRE < 15 deg and RTE < 0.3 m (3DMatch/DGR style);
outdoor RRE < 5 deg and RTE < 2 m (KITTI protocol of Predator / GeoTransformer).

Usage: ``python benchmarks/eval_synthetic.py [--checkpoint PATH] [--pairs 40] [--no-baseline]``
prints a table and writes docs/figures/eval_synthetic_recall.png and eval_synthetic_rre_cdf.png.
"""
from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch
from tqdm import tqdm

from regtr_core.evaluation.metrics import relative_rotation_error, relative_translation_error
from regtr_core.inference.registrar import Registrar
from regtr_core.training.synthetic_mix import SyntheticMix

REPO = Path(__file__).resolve().parents[1]
TEST_SEED_OFFSET = 2_000_000
THRESHOLDS = {"indoor": (15.0, 0.3), "outdoor": (5.0, 2.0)}


def regime_of(name: str) -> str:
    """'consecutive' | 'low' | 'general' from a synthetic_mix item name."""
    if name.endswith("consecutive"):
        return "consecutive"
    return "low" if "(0.1, 0.4)" in name else "general"


def evaluate(checkpoint: Optional[str], n_pairs: int, baseline: bool) -> list[dict]:
    """One row per (pair, method): kind, regime, rre, rte, ms, success."""
    reg = Registrar.from_checkpoint(checkpoint) if checkpoint else Registrar.default(profile="lidar")
    fpfh = icp = None
    if baseline:
        from regtr_core.evaluation.baselines.fpfh_ransac import fast_fpfh_ransac
        from regtr_core.evaluation.baselines.icp import PointToPlaneIcp

        fpfh, icp = fast_fpfh_ransac(), PointToPlaneIcp()
    pairs = SyntheticMix(n_pairs, seed_offset=TEST_SEED_OFFSET)
    rows = []
    for i in tqdm(range(n_pairs), desc="eval_synthetic", dynamic_ncols=True):
        pair = pairs[i]
        kind, regime = pair["kind"], regime_of(pair["name"])
        results = []
        t0 = time.perf_counter()
        res = reg.register(pair["src_xyz"], pair["tgt_xyz"])
        ms = (time.perf_counter() - t0) * 1e3
        results.append(("regtr", res.pose, ms))
        results.append(("regtr_coarse", res.coarse_pose, ms - res.timings_ms.get("refine", 0.0)))
        if fpfh is not None and icp is not None:
            est_f, ms_f = fpfh.register(pair["src_xyz"], pair["tgt_xyz"])
            results.append(("fpfh_ransac_fast", est_f, ms_f))
            est_i, ms_i = icp.register(pair["src_xyz"], pair["tgt_xyz"], init=est_f)
            results.append(("fpfh_ransac_fast+icp", est_i, ms_f + ms_i))
        for method, est, ms in results:
            rre = float(relative_rotation_error(pair["pose"], est))
            rte = float(relative_translation_error(pair["pose"], est))
            max_r, max_t = THRESHOLDS[kind]
            rows.append({"method": method, "kind": kind, "regime": regime, "rre": rre, "rte": rte, "ms": ms,
                         "ok": rre < max_r and rte < max_t, "overlap": float(pair["overlap"])})
    return rows


def method_order(rows: list[dict]) -> list[str]:
    """Methods in first-seen order (REGTR rows first, as :func:`evaluate` appends them)."""
    return list(dict.fromkeys(r["method"] for r in rows))


def table(rows: list[dict]) -> str:
    """Markdown table: recall / median RRE / median RTE / mean latency per method, kind and regime."""
    lines = ["| method | kind | regime | pairs | recall | median RRE (deg) | median RTE (m) | mean latency (ms) |",
             "|---|---|---|---|---|---|---|---|"]
    for method in method_order(rows):
        for kind in ("indoor", "outdoor", "all"):
            for regime in ("consecutive", "low", "general", "all"):
                sel = [r for r in rows if r["method"] == method and kind in (r["kind"], "all")
                       and regime in (r["regime"], "all")]
                if not sel or (kind == "all" and regime != "all"):
                    continue
                lines.append(f"| {method} | {kind} | {regime} | {len(sel)} | {np.mean([r['ok'] for r in sel]):.2f} | "
                             f"{np.median([r['rre'] for r in sel]):.2f} | {np.median([r['rte'] for r in sel]):.3f} | "
                             f"{np.mean([r['ms'] for r in sel]):.0f} |")
    return "\n".join(lines)


def plot(rows: list[dict], out_dir: Path) -> list[Path]:
    """Recall bars per kind/regime and the RRE CDF per method; returns the PNG paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    methods = method_order(rows)
    groups = [(k, g) for k in ("indoor", "outdoor") for g in ("consecutive", "low", "general")]
    fig, ax = plt.subplots(figsize=(10, 4))
    width = 0.8 / len(methods)
    for m_i, method in enumerate(methods):
        vals = [np.mean([r["ok"] for r in rows if r["method"] == method and r["kind"] == k and r["regime"] == g] or [0])
                for k, g in groups]
        ax.bar(np.arange(len(groups)) + m_i * width, vals, width, label=method)
    ax.set_xticks(np.arange(len(groups)) + width * (len(methods) - 1) / 2, [f"{k}\n{g}" for k, g in groups])
    ax.set_ylim(0, 1)
    ax.set_ylabel("registration recall")
    ax.set_title("held-out synthetic pairs (indoor: RRE<15°, RTE<0.3 m; outdoor: RRE<5°, RTE<2 m)")
    ax.legend()
    fig.tight_layout()
    bars = out_dir / "eval_synthetic_recall.png"
    fig.savefig(bars, dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    for method in methods:
        rre = np.sort([r["rre"] for r in rows if r["method"] == method])
        ax.plot(rre, np.arange(1, len(rre) + 1) / len(rre), label=method)
    ax.set_xscale("log")
    ax.set_xlabel("RRE (deg)")
    ax.set_ylabel("fraction of pairs")
    ax.legend()
    fig.tight_layout()
    cdf = out_dir / "eval_synthetic_rre_cdf.png"
    fig.savefig(cdf, dpi=100)
    plt.close(fig)
    return [bars, cdf]


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", help="checkpoint (default: the bundled lidar profile, regtr_core/weights/lidar.pth)")
    parser.add_argument("--pairs", type=int, default=40, help="number of held-out pairs (even: indoor/outdoor)")
    parser.add_argument("--no-baseline", action="store_true", help="skip FPFH + RANSAC")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--figures", default=str(REPO / "docs" / "figures"))
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    rows = evaluate(args.checkpoint, args.pairs, not args.no_baseline)
    print(f"machine: {platform.processor() or platform.machine()}, torch threads {args.threads}")
    print(table(rows))
    for path in plot(rows, Path(args.figures)):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
