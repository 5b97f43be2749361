"""The default odometry on the real lidar_keyframes sequences (Livox, Ouster), scored on their ICP-verified steps.

    .venv/bin/python benchmarks/eval_lidar_keyframes.py [--scans 120] [SEQUENCE ...]

Each sequence's first ``--scans`` keyframes go through ``Pipeline.odometry_step`` (the node's processing,
bundled weights, default parameters) at 10 Hz stamps. A step k -> k+1 whose pair is ``pair_verified`` counts
as correct when the odometry's relative pose is within 0.3 m / 2 deg of the stored ``pair_icp_pose``. The
scans are keyframes of a SLAM front end (irregular, partly large steps: Riverside02's median step is 6 m),
harder than a sensor-rate stream. The trajectory error is the ATE (RMSE after Umeyama alignment,
``absolute_trajectory_error``) of the odometry's keyframe positions against the sequence's own odometry ``poses``
(FAST-LIO2, locally accurate, not survey ground truth), and the largest position error of a keyframe with both
trajectories anchored at keyframe 0 (what a user of the odometry gets; the alignment of the ATE hides a heading error
taken early): the drift the per-step score does not show. Prints one row per sequence.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from msg_tools.real_sweeps import KEYFRAMES, keyframe_sequences, lidar_keyframes  # noqa: E402
from regtr_core.evaluation.lidar_sequences import load_lidar_sequence  # noqa: E402
from regtr_core.evaluation.metrics import absolute_trajectory_error  # noqa: E402
from regtr_core.inference.odometry import relative_motion  # noqa: E402
from regtr_ros.shared_data import SHARED  # noqa: E402
from regtr_core.inference.pipeline import Pipeline  # noqa: E402
from regtr_core.inference.pipeline_config import PipelineConfig  # noqa: E402
from regtr_core.inference.records import ACCEPTED, Cloud  # noqa: E402

SEC, PERIOD = 1_000_000_000, 100_000_000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sequences", nargs="*", help="sequence names (default: all five)")
    parser.add_argument("--scans", type=int, default=120)
    args = parser.parse_args()
    import torch

    from regtr_core import Registrar

    torch.set_num_threads(2)
    registrar = Registrar.default(profile="lidar")  # odometry: the node's profile
    names = args.sequences or keyframe_sequences(SHARED)
    print("| sequence | scans | accepted | network used | verified steps correct | median step error m | "
          "ATE m | max error from keyframe 0 m | median ms / scan |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in names:
        scans, verified, reference = lidar_keyframes(SHARED, name)
        count = min(len(scans), args.scans)
        pipe = Pipeline(registrar, PipelineConfig())
        poses, times, accepted, network, recovered = [], [], 0, 0, 0
        for k in tqdm(range(count), desc=name, unit="scan"):
            t0 = time.perf_counter()
            record = pipe.odometry_step(Cloud(scans[k], SEC + k * PERIOD, "lidar"))
            times.append((time.perf_counter() - t0) * 1e3)
            poses.append(None if record.odometry is None else record.odometry.pose)
            accepted += record.status == ACCEPTED
            network += record.pose_source.startswith("network")
            recovered += record.accepted and record.pose_source == "global+local_map"
        errors = [relative_motion(np.linalg.inv(reference[k]) @ np.linalg.inv(poses[k]) @ poses[k + 1])
                  for k in range(count - 1) if verified[k] and poses[k] is not None and poses[k + 1] is not None]
        good = sum(t < 0.3 and r < 2.0 for t, r in errors)
        placed = [k for k in range(count) if poses[k] is not None]
        truth = load_lidar_sequence(SHARED / KEYFRAMES, name).poses[placed]
        ours = np.stack([poses[k] for k in placed])
        ate, _, _ = absolute_trajectory_error(truth, ours)
        anchored = [np.linalg.inv(trajectory[0]) @ trajectory for trajectory in (truth, ours)]
        from_start = np.linalg.norm(anchored[0][:, :3, 3] - anchored[1][:, :3, 3], axis=1).max()
        print(f"| {name} | {count} | {accepted} | {network} | {good} / {len(errors)} | "
              f"{np.median([t for t, _ in errors]):.3f} | {ate:.2f} | {from_start:.2f} | {np.median(times):.0f} |")
        print(f"{name}: {recovered} scans placed by the global recovery (docs/ODOMETRY.md, Jump recovery)",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
