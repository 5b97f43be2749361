"""Generation time of synthetic scenes, scans and training pairs (median over seeds, one thread).

    PYTHONPATH=. python benchmarks/bench_synthetic.py --reps 10 \
        --figure docs/figures/synthetic_examples.png

Prints a table (milliseconds) and optionally renders top views of an indoor pair, an outdoor
pair and a LiDAR sequence (world frame) to a PNG.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path
from typing import Any, Callable

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from regtr_core.training.datasets.synthetic import SyntheticPairs  # noqa: E402
from regtr_core.training.datasets.transforms import apply_pose  # noqa: E402
from regtr_core.training.synthetic.pairs import PairGenerator, make_pair, make_sequence  # noqa: E402
from regtr_core.training.synthetic.scenes import make_indoor_scene, make_outdoor_scene  # noqa: E402
from regtr_core.training.synthetic.trajectories import StreetDrive, room_viewpoint  # noqa: E402

SEED0 = 5_000_000  # benchmark seeds, disjoint from train/val/test and fixtures


def _median_ms(fn: Callable[[int], Any], reps: int, label: str) -> tuple[float, float, float]:
    """(median wall ms, max wall ms, median process-CPU ms) of ``fn(seed)`` over ``reps`` seeds.

    CPU time is reported because the wall time on a shared machine includes waiting for a core.
    """
    wall, cpu = [], []
    for k in tqdm(range(reps), desc=label, leave=False):
        t0, c0 = time.perf_counter(), time.process_time()
        fn(SEED0 + k)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1e3 * float(np.median(wall)), 1e3 * float(np.max(wall)), 1e3 * float(np.median(cpu))


def run_benchmarks(reps: int) -> list[tuple[str, float, float, float]]:
    """(label, median wall ms, max wall ms, median CPU ms) for every generation step."""
    full = PairGenerator()
    train_indoor = SyntheticPairs("test", length=reps, kinds=("indoor",))
    train_outdoor = SyntheticPairs("test", length=reps, kinds=("outdoor",))
    indoor_scene = make_indoor_scene(np.random.default_rng(SEED0))
    outdoor_scene = make_outdoor_scene(np.random.default_rng(SEED0))
    cam_pose = room_viewpoint(indoor_scene.meta, np.random.default_rng(SEED0))
    lidar_pose = StreetDrive.sample(outdoor_scene.meta, np.random.default_rng(SEED0)).poses(np.array([0.0]))[0]
    rng = np.random.default_rng(SEED0)
    cases: list[tuple[str, Callable[[int], Any]]] = [
        ("indoor scene + ray caster", lambda s: make_indoor_scene(np.random.default_rng(s)).caster()),
        ("outdoor scene + ray caster", lambda s: make_outdoor_scene(np.random.default_rng(s)).caster()),
        ("depth fragment (3 x 96x72 rays)", lambda s: full.fragment(indoor_scene, cam_pose, rng)),
        ("LiDAR sweep 64 x 2000 rays", lambda s: full.lidar.scan(outdoor_scene, lidar_pose, rng)),
        ("training pair indoor (dataset)", lambda s: train_indoor[s - SEED0]),
        ("training pair outdoor (dataset, 0.6 deg)", lambda s: train_outdoor[s - SEED0]),
        ("indoor pair, overlap 10-30 %", lambda s: make_pair(s, "indoor", (0.1, 0.3))),
        ("outdoor pair full sweeps, overlap 30-100 %", lambda s: make_pair(s, "outdoor")),
        ("20-scan sequence, full sweeps", lambda s: make_sequence(s, 20)),
    ]
    return [(label, *_median_ms(fn, reps if "sequence" not in label else max(2, reps // 5), label))
            for label, fn in cases]


def render(path: Path) -> None:
    """Top views (world frame) of an indoor pair, an outdoor pair and a sequence, saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(16, 11))
    axes = [fig.add_subplot(2, 2, 1), fig.add_subplot(2, 2, 2), fig.add_subplot(2, 1, 2)]
    for ax, kind, seed in ((axes[0], "indoor", SEED0), (axes[1], "outdoor", SEED0 + 1)):
        pair, scene = make_pair(seed, kind, return_scene=True)
        if kind == "indoor":
            lx, ly, _ = scene.meta["size"]
            ax.plot(np.array([-1, 1, 1, -1, -1]) * lx / 2, np.array([-1, -1, 1, 1, -1]) * ly / 2, "k-", lw=0.8)
        for side, color in (("src", "tab:blue"), ("tgt", "tab:orange")):
            key, pose_key = f"{side}_xyz", f"{side}_sensor_pose"
            world = apply_pose(pair[pose_key], pair[key].astype(np.float64))
            keep = world[:, 2] < (2.0 if kind == "indoor" else 8.0)  # cut the ceiling / roofs
            step = 1 if kind == "indoor" else 2
            ax.scatter(world[keep, 0][::step], world[keep, 1][::step], s=0.3, c=color, alpha=0.5,
                       label=f"{key[:3]} ({pair[key].shape[0]} pts)")
            ax.plot(*pair[pose_key][:2, 3], "k^", ms=8)
        if kind == "outdoor":  # zoom on the source sensor
            x0, y0 = pair["src_sensor_pose"][:2, 3]
            ax.set_xlim(x0 - 40.0, x0 + 40.0)
            ax.set_ylim(y0 - 25.0, y0 + 25.0)
        ax.set_title(f"{kind} pair, seed {seed}, overlap {pair['overlap']:.2f} (z < cut, top view)")
        ax.set_aspect("equal")
        ax.legend(loc="upper right", markerscale=15)
    seq = make_sequence(SEED0 + 2, 20)
    ax = axes[2]
    for k in (0, 10, 19):
        world = apply_pose(seq["poses"][k], seq["scans"][k].astype(np.float64))
        ax.scatter(world[::4, 0], world[::4, 1], s=0.2, c=world[::4, 2], cmap="viridis", alpha=0.6)
    ax.plot(seq["poses"][:, 0, 3], seq["poses"][:, 1, 3], "r.-", label="trajectory (20 scans)")
    ax.set_title(f"LiDAR sequence, seed {SEED0 + 2}: scans 0, 10, 19 (colour = z)")
    ax.set_aspect("equal")
    ax.legend(loc="upper right")
    for ax in axes:
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=10, help="seeds per case")
    parser.add_argument("--figure", type=Path, help="also render example clouds to this PNG")
    args = parser.parse_args()
    rows = run_benchmarks(args.reps)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}, "
          f"ray casting nthreads=1, reps={args.reps}")
    print(f"| {'case':<44} | median wall ms | max wall ms | median CPU ms |")
    print(f"|{'-' * 46}|----------------|-------------|---------------|")
    for label, med, worst, cpu in rows:
        print(f"| {label:<44} | {med:14.1f} | {worst:11.1f} | {cpu:13.1f} |")
    if args.figure:
        render(args.figure)


if __name__ == "__main__":
    main()
