"""How well the local map's fitness tells a recovered pose from a wrong one along the street (docs/ODOMETRY.md,
"Jump recovery"): why the recovery's gate is not relaxed for longer jumps, and its ambiguity check.

    .venv/bin/python benchmarks/map_ambiguity.py [STREAM ...]

Per stream (default: kitti360_sweeps and the Ouster new_Riverside02_bag_281 keyframes) the default odometry runs
on the full stream (the reference poses). A local map is built from scans 0-9 at those poses; then the scan 5,
10, 20 and 30 m further on is tracked (wide correspondences) from its reference pose, from seeds 5-25 m along the
sensor's x axis (the street) and 4 m across it, and from the last mapped pose. Per result: its position error
against the reference, the map fitness (the odometry's gate: 0.85 x the median fitness of the mapped steps), how
far tracking moved it from its seed, and the fitness counted only over the scan points with a map point within 2
voxels (covered).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from msg_tools.real_sweeps import kitti360_sweeps, lidar_keyframes  # noqa: E402
from regtr_core.evaluation.jump_streams import full_stream, pose_error, resume_for_jump, run_stream  # noqa: E402
from regtr_core.inference.odometry import relative_motion  # noqa: E402
from regtr_core.inference.pipeline import Pipeline  # noqa: E402
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402
from regtr_core.inference.tracking import LocalMapTracker  # noqa: E402
from regtr_ros.shared_data import SHARED  # noqa: E402

LAST, JUMPS_M, COVER_VOXELS = 9, (5.0, 10.0, 20.0, 30.0), 2.0
ALONG_M, ACROSS_M = (-25.0, -17.0, -10.0, -5.0, 5.0, 10.0, 17.0, 25.0), (-4.0, 4.0)


def seeds(truth: np.ndarray, last: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """(name, T_odom_scan seed (4, 4)): the reference pose, offsets along / across the sensor's x axis, the last
    mapped pose."""
    out = [("reference", truth)]
    for axis, offsets, name in ((0, ALONG_M, "along"), (1, ACROSS_M, "across")):
        for metres in offsets:
            seed = truth.copy()
            seed[:3, 3] += metres * truth[:3, axis]
            out.append((f"{name} {metres:+g} m", seed))
    return out + [("last mapped pose", last)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("streams", nargs="*", default=["kitti360_sweeps", "new_Riverside02_bag_281"])
    args = parser.parse_args()
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(2)
    registrar = Registrar.default(profile="lidar")
    print("| stream | jump | seed | error m | fitness | gate | moved m | covered | fitness of covered |\n"
          "|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for name in args.streams:
        scans = kitti360_sweeps(SHARED) if name == "kitti360_sweeps" else lidar_keyframes(SHARED, name)[0][:40]
        reference = [r.odometry.pose for r in run_stream(Pipeline(registrar, PipelineConfig()).odometry_step,
                                                         full_stream(scans))]
        tracker, fitness = LocalMapTracker(None), []
        for k in range(LAST + 1):
            points = tracker.downsample(scans[k])
            if k:
                fitness.append(tracker.align(points, reference[k]).fitness)
            tracker.integrate(points, reference[k])
        gate, voxel = 0.85 * float(np.median(fitness)), float(tracker.voxel)
        tree = cKDTree(tracker.map.points)
        positions = np.array([pose[:3, 3] for pose in reference])
        for metres in JUMPS_M:
            later = resume_for_jump(positions, LAST, metres)
            if later >= len(scans):
                continue
            points = tracker.downsample(scans[later])
            for label, seed in seeds(reference[later], reference[LAST]):
                tracked = tracker.align(points, seed, wide=True)
                moved = relative_motion(np.linalg.inv(seed) @ tracked.pose)[0]
                moved_points = points.registration_points @ tracked.pose[:3, :3].T + tracked.pose[:3, 3]
                distance, _ = tree.query(moved_points, distance_upper_bound=COVER_VOXELS * voxel)
                covered = np.isfinite(distance)
                covered_fitness = np.count_nonzero(distance < voxel) / max(np.count_nonzero(covered), 1)
                print(f"| {name} | {metres:g} m | {label} | {pose_error(tracked.pose, reference[later])[0]:.2f} | "
                      f"{tracked.fitness:.3f} | {gate:.3f} | {moved:.2f} | {covered.mean():.2f} | "
                      f"{covered_fitness:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
