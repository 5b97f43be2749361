"""Evidence for the local-map acceptance rule: the tracker's fitness after correct and after wrong alignments,
on real and synthetic LiDAR data.

    python benchmarks/calibrate_tracking_fitness.py [--pairs-per-sequence 40] [--out docs/figures]

For every consecutive pair (target = the map of one scan, source = the next scan) the tracker of
``regtr_core.inference.tracking`` is run

* from the reference pose (``correct`` when it ends within 0.3 m / 2 deg of it), and
* from guesses off by 2-6 voxels and 5-30 deg of yaw (``wrong`` when it ends more than 0.3 m or 2 deg away
  from the reference: a local minimum the rule must refuse; guesses it pulls back are ``correct`` too).

Sources: the ICP-verified consecutive pairs of the five ``lidar_keyframes`` sequences (Livox and Ouster,
reference = the stored ICP pose), the 49 consecutive KITTI-360 sweep pairs (reference = the tracker's own
sequential pose, which agrees with KISS-ICP's 1 m/sweep), the two kitti00_sample pairs (ground truth) and
the synthetic sequence bag (ground truth). Prints, per threshold, the fraction of correct alignments accepted
and of wrong ones refused, for the calibration set (lidar_keyframes + synthetic: the node's defaults are
chosen from it) and, separately, for the KITTI pairs (issue 14's test data: a held-out check only), and writes
a histogram of the calibration set (``tracking_fitness.png``).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from msg_tools.real_sweeps import kitti00_pairs, kitti360_sweeps, keyframe_sequences, lidar_keyframes  # noqa: E402
from regtr_core.inference.odometry import relative_motion  # noqa: E402
from regtr_core.inference.tracking import LocalMapTracker  # noqa: E402
from regtr_ros.shared_data import SHARED  # noqa: E402

CORRECT_M, CORRECT_DEG = 0.3, 2.0
THRESHOLDS = (0.4, 0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9)
RATIOS = (0.7, 0.75, 0.8, 0.85, 0.9, 0.95)
HELD_OUT = ("kitti00", "kitti360")  # issue 14's test data: reported, never used to choose the defaults
FLOOR = 0.5


def keyframe_pairs(limit: int) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """(sequence, target scan, source scan, T_target_source) of verified lidar_keyframes pairs, evenly spread."""
    out = []
    for name in keyframe_sequences(SHARED):
        scans, verified, poses = lidar_keyframes(SHARED, name)
        ok = np.flatnonzero(verified)
        picked = ok[np.linspace(0, len(ok) - 1, min(limit, len(ok))).astype(int)]
        out += [(name, scans[k], scans[k + 1], poses[k]) for k in picked]
    return out


def synthetic_pairs() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Consecutive scans of bags/synthetic_sequence with their ground truth."""
    from msg_tools.bags import read_messages
    from msg_tools.ground_truth import TransformBuffer
    from msg_tools.pointcloud2 import read_xyz

    bag = REPO / "bags" / "synthetic_sequence"
    scans = [(t, read_xyz(m, skip_nans=True)) for _, t, m in read_messages(bag, ["/points"])]
    tf = TransformBuffer.from_bag(bag)
    poses = [tf.lookup("world", "lidar", t) for t, _ in scans]
    return [("synthetic", scans[k][1], scans[k + 1][1], np.linalg.inv(poses[k]) @ poses[k + 1])
            for k in range(len(scans) - 1)]


def kitti_pairs() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """kitti00_sample pairs (ground truth) and KITTI-360 consecutive sweeps (tracker's sequential pose)."""
    out = [("kitti00", a, b, np.linalg.inv(pa) @ pb) for _, (a, b), (pa, pb) in kitti00_pairs(SHARED)]
    sweeps = kitti360_sweeps(SHARED)
    tracker, pose, prev = LocalMapTracker(), np.eye(4), np.eye(4)
    poses = []
    for k, xyz in enumerate(sweeps):
        scan = tracker.downsample(xyz)
        if k:
            guess = pose @ np.linalg.inv(prev) @ pose if k > 1 else pose
            prev, pose = pose, tracker.align(scan, guess).pose
        tracker.integrate(scan, pose)
        poses.append(pose)
    out += [("kitti360", sweeps[k], sweeps[k + 1], np.linalg.inv(poses[k]) @ poses[k + 1])
            for k in range(len(sweeps) - 1)]
    return out


def perturbations(voxel: float, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """``count`` guesses off by 2-6 voxels (random horizontal direction) and 5-30 deg of yaw."""
    from scipy.spatial.transform import Rotation

    out = []
    for _ in range(count):
        delta = np.eye(4)
        angle = rng.uniform(0, 2 * np.pi)
        delta[:2, 3] = rng.uniform(2, 6) * voxel * np.array([np.cos(angle), np.sin(angle)])
        delta[:3, :3] = Rotation.from_euler("z", rng.choice([-1, 1]) * rng.uniform(5, 30), degrees=True).as_matrix()
        out.append(delta)
    return out


def rule_tables(by_source: dict[str, dict[str, list[float]]], title: str
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Print the absolute and relative rule tables of ``by_source``; returns (correct, wrong) fitness and
    their relative values (over the median correct fitness of the same source: in operation the running
    median of the last accepted steps, regtr_core.inference.tracking.FitnessGate)."""
    correct = np.concatenate([s["correct"] for s in by_source.values()])
    wrong = np.concatenate([s["wrong"] for s in by_source.values()])
    rel_c = np.concatenate([np.array(s["correct"]) / np.median(s["correct"]) for s in by_source.values()])
    rel_w = np.concatenate([np.array(s["wrong"]) / np.median(s["correct"]) for s in by_source.values()])
    print(f"\n**{title}**: {len(correct)} correct and {len(wrong)} wrong alignments\n")
    print("| absolute rule: fitness >= | correct accepted | wrong refused |\n|---:|---:|---:|")
    for t in THRESHOLDS:
        print(f"| {t:.2f} | {np.mean(correct >= t) * 100:.1f} % | {np.mean(wrong < t) * 100:.1f} % |")
    print(f"\n| relative rule: fitness >= r x running median and >= {FLOOR} | correct accepted | wrong refused |"
          "\n|---:|---:|---:|")
    for r in RATIOS:
        ok_c, ok_w = (rel_c >= r) & (correct >= FLOOR), (rel_w >= r) & (wrong >= FLOOR)
        print(f"| r = {r:.2f} | {np.mean(ok_c) * 100:.1f} % | {np.mean(~ok_w) * 100:.1f} % |")
    return correct, wrong, rel_c, rel_w


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs-per-sequence", type=int, default=40, help="lidar_keyframes pairs per sequence")
    parser.add_argument("--perturbations", type=int, default=3, help="wrong guesses per pair")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "figures")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    pairs = keyframe_pairs(args.pairs_per_sequence) + kitti_pairs() + synthetic_pairs()
    by_source: dict[str, dict[str, list[float]]] = {}
    for name, target, source, reference in tqdm(pairs, desc="pairs", unit="pair"):
        tracker = LocalMapTracker()
        tracker.integrate(tracker.downsample(target), np.eye(4))
        scan = tracker.downsample(source)
        for guess in [reference] + [reference @ d for d in perturbations(tracker.voxel, rng, args.perturbations)]:
            result = tracker.align(scan, guess)
            trans, rot = relative_motion(np.linalg.inv(reference) @ result.pose)
            kind = "correct" if trans < CORRECT_M and rot < CORRECT_DEG else "wrong"
            by_source.setdefault(name, {"correct": [], "wrong": []})[kind].append(result.fitness)
    print("| source | correct: n, 5th pct / median fitness | wrong: n, median / 95th pct / max fitness |\n|---|---|---|")
    for name, s in by_source.items():
        c, w = np.array(s["correct"]), np.array(s["wrong"])
        cs = f"{len(c)}, {np.percentile(c, 5):.3f} / {np.median(c):.3f}" if len(c) else "0"
        ws = f"{len(w)}, {np.median(w):.3f} / {np.percentile(w, 95):.3f} / {w.max():.3f}" if len(w) else "0"
        print(f"| {name} | {cs} | {ws} |")
    calibration = {n: v for n, v in by_source.items() if n not in HELD_OUT}
    correct, wrong, rel_c, rel_w = rule_tables(calibration, "calibration set: lidar_keyframes + synthetic "
                                                            "(the defaults were chosen here)")
    rule_tables({n: v for n, v in by_source.items() if n in HELD_OUT},
                "held-out check: kitti00_sample + KITTI-360 (test data, not used to choose)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_rel) = plt.subplots(1, 2, figsize=(11, 3.6))
    for axis, (c, w), (line, label), bins in (
            (ax, (correct, wrong), (FLOOR, f"floor min_tracking_fitness {FLOOR}"), np.linspace(0, 1, 41)),
            (ax_rel, (rel_c, rel_w), (0.85, "tracking_fitness_ratio 0.85"), np.linspace(0, 1.3, 53))):
        axis.hist(c, bins, alpha=0.6, label=f"correct ({len(c)})")
        axis.hist(w, bins, alpha=0.6, label=f"wrong ({len(w)})")
        axis.axvline(line, color="k", ls="--", lw=1, label=label)
        axis.set_ylabel("alignments")
        axis.legend(fontsize=8)
    ax.set_xlabel("local-map fitness (fraction of registration points within one voxel)")
    ax_rel.set_xlabel("fitness / median fitness of correct steps of the same stream")
    fig.suptitle("Tracker fitness on the calibration pairs (real Livox / Ouster keyframes, synthetic)")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "tracking_fitness.png", dpi=110)
    print(f"\nwrote {args.out / 'tracking_fitness.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
